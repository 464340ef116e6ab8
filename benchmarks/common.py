"""What the benchmark scripts share: the ground intersection, a recording Policy wrapper, the
per-episode outcome numbers and the results writer (`write_table`: docs/results/<name>.md)."""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import shlex
import subprocess
import sys
from collections.abc import Callable, Iterable, Sequence
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

ROOT = Path(__file__).resolve().parents[1]
RESULTS_DIR = ROOT / "docs" / "results"

# the Turtlebots' intersection: 2 m wide, 2.5 m long arms (the default one is for Fireflies)
GROUND_GEOMETRY = {"arm_width": 2.0, "arm_length": 2.5}


class Observed:
    """A Policy that runs `policy` and then calls `after(policy, observation)` on each act."""

    def __init__(self, policy: Any, after: Callable[[Any, np.ndarray], None]) -> None:
        self.policy, self.after = policy, after

    def reset(self, seed: int | None = None) -> None:
        self.policy.reset(seed)

    def act(self, observation: np.ndarray) -> np.ndarray:
        action = self.policy.act(observation)
        self.after(self.policy, observation)
        return action


def run_episodes(episode: Callable[[Any], dict], tasks: Sequence[Any], workers: int, *,
                 maxtasksperchild: int | None = 10, **progress: Any) -> list[dict]:
    """`episode(task)` for every task, in `workers` forked processes (in this one for 1), with
    a progress bar; rows in completion order."""
    bar: dict[str, Any] = {"total": len(tasks), "unit": "ep", **progress}
    if workers <= 1:
        return [episode(t) for t in tqdm(tasks, **bar)]
    with get_context("fork").Pool(workers, maxtasksperchild=maxtasksperchild) as pool:
        rows: Iterable[dict] = pool.imap_unordered(episode, tasks)
        return list(tqdm(rows, **bar))


def outcome(res: Any) -> dict[str, Any]:
    """Success count, contacts, episode length and the lateness of every reached waypoint of
    one `mrenv.EpisodeResult`."""
    return {"success": sum(r.success for r in res.robots),
            "robot_collisions": res.robot_collisions, "static_collisions": res.static_collisions,
            "late": [x for r in res.robots for x in r.lateness if np.isfinite(x)],
            "steps": res.steps}


# --- results tables --------------------------------------------------------------------------


def add_results_args(ap: argparse.ArgumentParser) -> None:
    """`--results-dir` (where `write_table` puts <name>.md) and `--no-results`."""
    ap.add_argument("--results-dir", type=Path, default=RESULTS_DIR,
                    help="folder for the markdown results table (default docs/results)")
    ap.add_argument("--no-results", action="store_true", help="print only, write no table")


def command_line(argv: Sequence[str] | None = None) -> str:
    """The command that ran this script, as one would type it from the repository root."""
    argv = list(sys.argv if argv is None else argv)
    script = Path(argv[0]) if argv else Path("?")
    try:
        script = script.resolve().relative_to(ROOT)
    except ValueError:
        pass
    return shlex.join([".venv/bin/python", str(script), *argv[1:]])


def git_commit(cwd: Path = ROOT) -> str:
    """Short hash of HEAD, with '+dirty' when tracked files differ from it (docs/results, which
    the benchmarks themselves rewrite, left out); '?' without git."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=cwd, check=True,
                              capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--",
                                ".", ":(exclude)docs/results"],
                               cwd=cwd, check=True, capture_output=True, text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "?"
    return head + ("+dirty" if dirty else "")


def cpu_model() -> str:
    """The CPU's model name (from /proc/cpuinfo where there is one) and the core count."""
    name = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                name = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    name = name or platform.processor() or platform.machine() or "unknown CPU"
    return f"{name}, {os.cpu_count()} cores"


def _cell(value: Any) -> str:
    return str(value).replace("|", "\\|").replace("\n", " ")


def markdown_table(headers: Sequence[Any], rows: Sequence[Sequence[Any]],
                   align: Sequence[str] | None = None) -> str:
    """A markdown table; `align` per column: 'l' (default) or 'r'."""
    align = list(align or ["l"] * len(headers))
    if len(align) != len(headers):
        raise ValueError(f"{len(align)} alignments for {len(headers)} columns")
    lines = ["| " + " | ".join(_cell(h) for h in headers) + " |",
             "|" + "".join("---:|" if a == "r" else "---|" for a in align)]
    for row in rows:
        if len(row) != len(headers):
            raise ValueError(f"row {list(row)!r} has {len(row)} cells for {len(headers)} columns")
        lines.append("| " + " | ".join(_cell(c) for c in row) + " |")
    return "\n".join(lines)


def write_tables(name: str, tables: Sequence[tuple[str, Sequence[Any], Sequence[Sequence[Any]]]],
                 *, command: str, notes: str = "", results_dir: Path | None = None,
                 align: Sequence[Sequence[str] | None] | None = None) -> Path:
    """Write `<results_dir>/<name>.md`: the command line, git commit, CPU, UTC date, `notes`,
    then each `(heading, headers, rows)` as a markdown table (heading '' for none)."""
    out = Path(RESULTS_DIR if results_dir is None else results_dir) / f"{name}.md"
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    parts = [f"# {name}", "",
             f"- command: `{command}`",
             f"- commit: `{git_commit()}`",
             f"- CPU: {cpu_model()}",
             f"- date: {date}", ""]
    if notes:
        parts += [notes.strip(), ""]
    aligns = list(align or [None] * len(tables))
    for (heading, headers, rows), al in zip(tables, aligns, strict=True):
        if heading:
            parts += [f"## {heading}", ""]
        parts += [markdown_table(headers, rows, al), ""]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(parts))
    return out


def write_table(name: str, headers: Sequence[Any], rows: Sequence[Sequence[Any]], *,
                command: str, notes: str = "", results_dir: Path | None = None,
                align: Sequence[str] | None = None) -> Path:
    """One table in `<results_dir>/<name>.md` (default docs/results); see `write_tables`."""
    return write_tables(name, [("", headers, rows)], command=command, notes=notes,
                        results_dir=results_dir, align=[align])


def save_results(args: argparse.Namespace, name: str,
                 tables: Sequence[tuple[str, Sequence[Any], Sequence[Sequence[Any]]]],
                 notes: str = "", align: Sequence[Sequence[str] | None] | None = None) -> None:
    """`write_tables` for a benchmark's `main` (honours `--results-dir` / `--no-results`)."""
    if getattr(args, "no_results", False):
        return
    path = write_tables(name, tables, command=command_line(), notes=notes,
                        results_dir=getattr(args, "results_dir", None), align=align)
    print(f"wrote {path}")
