"""The comparison harness on a tiny run: every metric for every policy, every output file."""

from __future__ import annotations

import json
import math

import pytest

from baselines.compare import METRICS, Job, aggregate, compare, markdown_table, run_job, run_jobs

TINY = {"max_cycles": 40}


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
    for name in ("results.csv", "summary.json", "table.md", "success_collisions.png",
                 "trajectories.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    gifs = sorted(p.name for p in tmp_path.glob("*.gif"))
    assert len(gifs) == len(policies)
    meta = json.loads((tmp_path / "summary.json").read_text())["meta"]
    assert meta["robots"] == [4] and meta["env_options"] == TINY
    rows = (tmp_path / "results.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + len(policies)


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
