"""The benchmarks' results writer (benchmarks/common.py: write_table -> docs/results/<name>.md)."""

from __future__ import annotations

import argparse
import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def common():
    spec = importlib.util.spec_from_file_location("bench_common", ROOT / "benchmarks" / "common.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_header_fields_and_table(common, tmp_path):
    path = common.write_table("demo", ["variant", "N", "success"],
                              [["best", 4, "100.0%"], ["a | b", 8, 0.5]],
                              command="python benchmarks/x.py --seeds 1", notes="Some notes.",
                              results_dir=tmp_path, align=["l", "r", "r"])
    assert path == tmp_path / "demo.md"
    text = path.read_text()
    lines = text.splitlines()
    assert lines[0] == "# demo"
    assert "- command: `python benchmarks/x.py --seeds 1`" in lines
    commit = next(x for x in lines if x.startswith("- commit: "))
    assert re.fullmatch(r"- commit: `([0-9a-f]{4,40}(\+dirty)?|\?)`", commit)
    cpu = next(x for x in lines if x.startswith("- CPU: "))
    assert cpu.endswith("cores") and len(cpu) > len("- CPU: , 1 cores")
    assert re.search(r"^- date: \d{4}-\d{2}-\d{2} \d{2}:\d{2} UTC$", text, re.M)
    assert "Some notes." in lines
    table = [x for x in lines if x.startswith("|")]
    assert table == ["| variant | N | success |",
                     "|---|---:|---:|",
                     "| best | 4 | 100.0% |",
                     "| a \\| b | 8 | 0.5 |"]


def test_several_tables_and_errors(common, tmp_path):
    path = common.write_tables("two", [("first", ["a"], [[1], [2]]), ("", ["b", "c"], [])],
                               command="cmd", results_dir=tmp_path)
    text = path.read_text()
    assert "## first" in text
    assert text.index("| a |") < text.index("| 2 |") < text.index("| b | c |")
    with pytest.raises(ValueError, match="2 cells for 1 columns"):
        common.write_table("bad", ["a"], [[1, 2]], command="cmd", results_dir=tmp_path)


def test_benchmark_cli_bits(common, tmp_path, monkeypatch, capsys):
    ap = argparse.ArgumentParser()
    common.add_results_args(ap)
    monkeypatch.setattr(sys, "argv", [str(ROOT / "benchmarks" / "tracking.py"), "--seeds", "1"])
    assert common.command_line() == ".venv/bin/python benchmarks/tracking.py --seeds 1"
    args = ap.parse_args(["--results-dir", str(tmp_path)])
    common.save_results(args, "bench", [("", ["x"], [["1"]])])
    assert (tmp_path / "bench.md").exists()
    assert "wrote" in capsys.readouterr().out
    args = ap.parse_args(["--results-dir", str(tmp_path / "none"), "--no-results"])
    common.save_results(args, "bench", [("", ["x"], [["1"]])])
    assert not (tmp_path / "none").exists()
    assert ap.parse_args([]).results_dir == ROOT / "docs" / "results"
