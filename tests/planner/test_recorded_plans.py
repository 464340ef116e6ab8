"""The planner's plans equal recorded runs (`data/record_plans.py`, recorded before the planner
became a pipeline of stages).

Each case drives a different set of components (bases, region builders, waypoint terms, solvers,
fallbacks, trackers, the deadlock rule). Cases on daqp must match to 1e-6 in plans and actions
and exactly in statuses, fallbacks and trackers: on the CPU they were recorded on (Intel Xeon)
they match bit for bit, on an AMD EPYC the last bits differ (the compiled loops and OpenBLAS take
other vector paths), by up to 1e-11 in plans and 5e-7 in `paper_holonomic_daqp`, which walks
the whole fallback ladder (measured 2026-12-24). proxsuite is reproducible only to its tolerance
(see the recorder; measured up to 6e-7 between processes), so its cases must match to 1e-5 in
plans and actions and exactly in fallbacks and trackers; a failed QP may be reported as
infeasible in one run and as hitting the iteration limit in the other.

The daqp cases' coefficients were replayed again on their recorded observations when parts of
the cycle became compiled loops (`planner.kernels`), each time with their actions and stats
bit for bit as recorded: the safe regions (one plane offset moved by 1 ulp, as the numpy code's
2-vector matmul went through OpenBLAS's fused multiply-add; plans by up to 4e-12) and the
obstacle cost (sums in another order; plans by up to 3e-7).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "data"))
from record_plans import CASES, OUT, replay  # noqa: E402

pytestmark = pytest.mark.slow

FAILED = {"infeasible", "max_iter"}


def on_proxsuite(name: str) -> bool:
    return CASES[name][0]().solver.backend == "proxsuite"


@pytest.fixture(scope="module")
def recording() -> dict[str, np.ndarray]:
    with np.load(OUT) as f:
        return {k: f[k] for k in f.files}


@pytest.mark.parametrize("name", list(CASES))
def test_plans_match_the_recording(name: str, recording: dict[str, np.ndarray]) -> None:
    got = replay(name, recording)
    want = {k: recording[f"{name}/{k}"] for k in ("coeffs", "actions", "stats")}
    got = {k: got[f"{name}/{k}"] for k in want}
    if not on_proxsuite(name):  # NaN where a robot had left
        for key in ("coeffs", "actions"):
            np.testing.assert_allclose(got[key], want[key], rtol=0, atol=1e-6, err_msg=key)
        np.testing.assert_array_equal(got["stats"], want["stats"])
        return
    np.testing.assert_allclose(got["coeffs"], want["coeffs"], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(got["actions"], want["actions"], rtol=0, atol=1e-5)
    for g, w in zip(got["stats"].ravel(), want["stats"].ravel()):
        (gs, *g_rest), (ws, *w_rest) = g.split("|"), w.split("|")
        assert g_rest == w_rest and (gs == ws or {gs, ws} <= FAILED), (g, w)


def test_recording_exercises_the_components(recording: dict[str, np.ndarray]) -> None:
    stats = np.concatenate([recording[f"{n}/stats"].ravel() for n in CASES])
    parts = [s.split("|") for s in stats if s]
    assert {"none", "previous", "relaxed", "brake"} <= {p[1] for p in parts}
    assert {"pd", "mpc", "offset", "brake"} <= {p[2] for p in parts}
    assert {False, True} == {on_proxsuite(n) for n in CASES}
    daqp = [recording[f"{n}/stats"].ravel() for n in CASES if not on_proxsuite(n)]
    assert {"none", "previous", "relaxed", "brake"} <= {s.split("|")[1] for s in
                                                          np.concatenate(daqp) if s}
