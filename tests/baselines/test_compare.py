"""The comparison harness on a tiny run: every metric for every policy, every output file."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import matplotlib.pyplot as plt
import pytest

from baselines.compare import (
    METRICS,
    SUMMARY_PANELS,
    TABLE_COLUMNS,
    Job,
    aggregate,
    compare,
    markdown_table,
    parse_args,
    run_job,
    run_jobs,
    summary_figure,
)
from mrenv.rollout import ON_TIME_TOLERANCE

TINY = {"max_cycles": 40}
ON_TIME_TITLE = "waypoints on time (%)"


@pytest.mark.slow
def test_compare_tiny_run_writes_every_output(tmp_path):
    policies = ["qp", "qp_paper", "orca", "goal_seeking", "random"]
    summary = compare(policies, ["intersection"], [4], seeds=1, out=tmp_path, workers=2,
                      env_options=TINY, progress=False)
    assert {s["policy"] for s in summary} == set(policies)
    for s in summary:
        for m in METRICS:
            assert m in s
        assert 0.0 <= s["success_rate"] <= 1.0
        assert s["decision_time_ms"] > 0.0
        assert math.isfinite(s["rms_jerk"])
        assert 0.0 <= s["on_time_rate"] <= 1.0
    for name in ("results.csv", "summary.json", "table.md", "success_collisions.png",
                 "trajectories.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    gifs = sorted(p.name for p in tmp_path.glob("*.gif"))
    assert len(gifs) == len(policies)
    meta = json.loads((tmp_path / "summary.json").read_text())["meta"]
    assert meta["robots"] == [4] and meta["env_options"] == TINY
    assert meta["on_time_tolerance"] == ON_TIME_TOLERANCE
    rows = (tmp_path / "results.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + len(policies)
    assert {"on_time_rate", "mean_abs_lateness"} <= set(rows[0].split(","))
    assert "| on time | abs. lateness mean s |" in (tmp_path / "table.md").read_text()
    # the summary plot has the on-time panel: its figure, and the PNG is that wide
    fig = summary_figure(summary)
    try:
        assert [ax.get_title() for ax in fig.axes][-1] == ON_TIME_TITLE
        width = round(fig.get_figwidth() * 110)
    finally:
        plt.close(fig)
    assert plt.imread(tmp_path / "success_collisions.png").shape[1] == width


def test_same_job_same_numbers():
    job = Job("goal_seeking", "circle_swap", 2, seed=3, env_options={"max_cycles": 200})
    a, b = run_job(job), run_job(job)
    a.pop("wall_time_s"), b.pop("wall_time_s")
    a.pop("decision_time_ms"), b.pop("decision_time_ms")
    assert a.keys() == b.keys()
    for k in a:
        same = a[k] == b[k] or (isinstance(a[k], float) and math.isnan(a[k]) and math.isnan(b[k]))
        assert same, k


def test_aggregate_and_table():
    rows = run_jobs([Job("random", "circle_swap", 2, s, TINY) for s in range(2)], workers=1,
                    progress=False)
    (agg,) = aggregate(rows)
    assert agg["episodes"] == 2
    assert agg["success_rate"] == pytest.approx(sum(r["success_rate"] for r in rows) / 2)
    assert agg["min_separation"] == min(r["min_separation"] for r in rows)
    table = markdown_table([agg])
    assert table.count("\n") == 2 and "random" in table
    assert agg["on_time_rate"] == pytest.approx(sum(r["on_time_rate"] for r in rows) / 2)


def _cell(**kw):
    """An aggregated summary row with every table key."""
    row = {"policy": "orca", "scenario": "intersection", "robots": 4, "episodes": 3}
    row.update({m: 0.0 for m in (*METRICS, "robot_collision_rate", "static_collision_rate")})
    row.update(kw)
    return row


def test_table_has_the_punctuality_columns():
    header, rule, row = markdown_table([_cell(success_rate=1.0, on_time_rate=2 / 3,
                                              mean_abs_lateness=0.4, mean_lateness=-0.25,
                                              p95_lateness=math.nan)]).splitlines()
    heads = [h.strip() for h in header.strip("|").split("|")]
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert len(heads) == len(cells) == len(TABLE_COLUMNS) == rule.count("---")
    col = dict(zip(heads, cells))
    assert col["on time"] == "67 %" and col["abs. lateness mean s"] == "0.40"
    assert col["lateness mean s"] == "-0.25" and col["lateness p95 s"] == "-"
    assert col["success"] == "100 %" and col["policy"] == "ORCA (RVO2)"
    assert heads.index("on time") == heads.index("timeout") + 1


def test_summary_figure_has_an_on_time_panel():
    summary = [_cell(robots=2, success_rate=1.0, on_time_rate=0.75),
               _cell(robots=4, success_rate=0.5, on_time_rate=0.25)]
    fig = summary_figure(summary)
    try:
        titles = [ax.get_title() for ax in fig.axes]
        assert titles == [t for _, _, t in SUMMARY_PANELS] and ON_TIME_TITLE in titles
        (line,) = fig.axes[titles.index(ON_TIME_TITLE)].get_lines()
        assert list(line.get_xdata()) == [2, 4] and list(line.get_ydata()) == [75.0, 25.0]
    finally:
        plt.close(fig)


def test_on_time_tolerance_reaches_the_episodes():
    job = Job("goal_seeking", "intersection", 2, seed=3, env_options={"max_cycles": 200})
    default, strict, lax = (run_job(replace(job, on_time_tolerance=t))
                            for t in (ON_TIME_TOLERANCE, -60.0, 60.0))
    # -60 s: nothing is on time; +60 s: every waypoint reached is (some are, in 8 s)
    assert strict["on_time_rate"] == 0.0 < default["on_time_rate"] <= lax["on_time_rate"]
    assert strict["mean_abs_lateness"] == lax["mean_abs_lateness"] > 0  # tolerance-free
    assert parse_args([]).on_time_tolerance == ON_TIME_TOLERANCE
    assert parse_args(["--on-time-tolerance", "1.5"]).on_time_tolerance == 1.5


def test_unknown_policy_and_backend_are_named(tmp_path):
    with pytest.raises(ValueError, match="magic"):
        compare(["magic"], ["intersection"], [2], 1, tmp_path)
    with pytest.raises(ValueError, match="carrier-pigeon"):
        run_jobs([Job("random", "circle_swap", 2, 0, TINY)], backend="carrier-pigeon")


@pytest.mark.slow
def test_ray_backend_matches_processes():
    pytest.importorskip("ray")
    import ray

    jobs = [Job("goal_seeking", "circle_swap", 2, s, {"max_cycles": 200}) for s in range(2)]
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        by_ray = run_jobs(jobs, backend="ray", progress=False)
    finally:
        ray.shutdown()
    by_proc = run_jobs(jobs, workers=2, progress=False)
    for a, b in zip(by_ray, by_proc):
        assert a["success_rate"] == b["success_rate"]
        assert a["path_ratio"] == pytest.approx(b["path_ratio"], nan_ok=True)
