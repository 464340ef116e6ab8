"""Property tests: fuzzed configs, teams, sensors, link faults, actions and seeds pass every check
of `mrenv.testing.run_case` (observations finite and inside their spaces, no robot through a
wall, bad actions refused with ActionError and without effect, the planner's actions finite and
inside the action space). The sampler is the one `benchmarks/fuzz.py` runs 10,000 times.

Hypothesis runs derandomized (the examples follow from the test's source alone): a CI run is
reproducible and cannot fail on a draw that the previous run did not make; new draws are the
long benchmark's job (`benchmarks/fuzz.py`, seeded per run). The two hypothesis tests are marked
slow (about 17 s together): `make test` and CI run them, `make test-fast` leaves them out."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, TypeVar

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mrenv
import planner
from mrenv.errors import ActionError
from mrenv.testing import (
    BAD_ACTIONS,
    FuzzCase,
    FuzzFailure,
    RngChooser,
    bad_action,
    crossings,
    inside_obstacles,
    run_case,
    sample_case,
)

T = TypeVar("T")

FUZZ = settings(max_examples=250, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
"""Random-action episodes: 250 examples (about 0.02 s each)."""
FUZZ_PLANNER = settings(FUZZ, max_examples=30)
"""Planner episodes: 30 examples of up to 8 steps."""


class DataChooser:
    """A `mrenv.testing.Chooser` drawing from hypothesis, so that a failure shrinks toward the
    first option, the lower bound and flags off."""

    def __init__(self, data: st.DataObject) -> None:
        self.data = data

    def integer(self, lo: int, hi: int) -> int:
        return self.data.draw(st.integers(lo, hi))

    def real(self, lo: float, hi: float) -> float:
        return self.data.draw(st.floats(lo, hi, allow_nan=False, allow_infinity=False))

    def choice(self, options: Sequence[T]) -> T:
        return self.data.draw(st.sampled_from(options))

    def flag(self, p: float = 0.5) -> bool:
        return self.data.draw(st.integers(0, 99)) >= 100 - round(100 * p)


@pytest.mark.slow
@FUZZ
@given(st.data())
def test_fuzzed_episodes_pass_every_check(data: st.DataObject) -> None:
    case = sample_case(DataChooser(data), planner_rate=0.0)
    run_case(case)


@pytest.mark.slow
@FUZZ_PLANNER
@given(st.data())
def test_fuzzed_planner_episodes_act_finite_and_inside_the_action_space(
        data: st.DataObject) -> None:
    case = sample_case(DataChooser(data), planner_rate=1.0)
    assert case.planner
    report = run_case(case, planner.make_policies)
    assert report.refused or report.planner_actions > 0


def test_the_numpy_driver_reproduces_a_case_from_its_seed() -> None:
    def case(seed: int) -> FuzzCase:
        return sample_case(RngChooser(np.random.default_rng(seed)))

    assert case(3) == case(3) and case(3) != case(4)


# --- the checks have teeth -----------------------------------------------------------------------


def test_crossings_and_obstacles() -> None:
    wall = np.array([[0.0, -1.0, 0.0, 1.0]])
    p0 = np.array([[-0.1, 0.0], [-0.1, 0.0], [-0.1, 2.0], [0.0, 0.0], [-0.5, 0.0]])
    p1 = np.array([[0.1, 0.0], [0.0, 0.5], [0.1, 2.0], [0.3, 0.0], [-0.2, 0.0]])
    np.testing.assert_array_equal(crossings(p0, p1, wall), [True, True, False, False, False])
    square = np.array([[1.0, 1.0], [2.0, 1.0], [2.0, 2.0], [1.0, 2.0]])
    pts = np.array([[1.5, 1.5], [2.5, 1.5], [0.0, 3.0], [3.1, 0.0]])
    np.testing.assert_array_equal(
        inside_obstacles(pts, np.array([[0.0, 3.0, 0.5]]), [square]), [True, False, True, False])


def test_every_bad_action_kind_raises_action_error() -> None:
    env = mrenv.parallel_env("intersection")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for kind in BAD_ACTIONS:
        with pytest.raises(ActionError):
            env.step(bad_action(kind, list(env.agents), rng))


def _case(**over: Any) -> FuzzCase:
    base: dict[str, Any] = dict(scenario="intersection", config={"num_robots": 4}, seed=0,
                                steps=5, actions="uniform", action_seed=0)
    return FuzzCase(**{**base, **over})


def test_a_robot_through_a_wall_is_caught(monkeypatch: pytest.MonkeyPatch) -> None:
    from mrenv.world import World

    step = World.step

    def teleport(self: World, *args: Any) -> None:  # robot 0 jumps 100 m east
        step(self, *args)
        self.bodies[0].position = (self.bodies[0].position.x + 100.0, self.bodies[0].position.y)

    monkeypatch.setattr(World, "step", teleport)
    with pytest.raises(FuzzFailure, match="crossed a wall"):
        run_case(_case())


def test_an_observation_outside_its_space_is_caught(monkeypatch: pytest.MonkeyPatch) -> None:
    observe = mrenv.MultiRobotEnv._observe

    def broken(self: mrenv.MultiRobotEnv, idx: np.ndarray) -> dict[str, np.ndarray]:
        out = observe(self, idx)
        if self.cycle == 2:
            out[next(iter(out))][0] = np.nan
        return out

    monkeypatch.setattr(mrenv.MultiRobotEnv, "_observe", broken)
    with pytest.raises(FuzzFailure, match="not finite"):
        run_case(_case())


def test_an_accepted_nan_action_is_caught(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(mrenv.MultiRobotEnv, "_check_actions",
                        lambda self, actions: np.zeros((self.n, 2)))
    with pytest.raises(FuzzFailure, match="accepted"):
        run_case(_case(bad_rate=1.0))


@pytest.mark.parametrize("dt", [0.04, 0.1])
def test_a_fast_diff_drive_robot_stays_behind_the_walls(dt: float) -> None:
    """Found by the fuzz run: a diff-drive body's velocity was set outright at every substep
    (contact impulses discarded) and pymunk's 0.1 m slop let it sink, so a fast one (2 m/s,
    radius 0.1 m) drove through walls. The velocity change per substep is now capped and the
    slop is 0.03 m (docs/decisions.md, 'Fuzzing')."""
    robot = {"model": "diff_drive", "shape": "circle", "radius": 0.1, "max_speed": 2.0,
             "max_accel": 8.0, "max_omega": 3.0}
    env = mrenv.parallel_env("intersection", num_robots=1, robot=robot, max_cycles=200, dt=dt,
                             substeps=round(dt / 0.01))
    env.reset(seed=0)
    walls = env.scenario_spec.walls
    while env.agents:
        before = env.team_state().positions.copy()
        env.step({"robot_0": np.array([1.0, 0.3])})  # full speed, turning slowly: sweeps walls
        assert not crossings(before, env.team_state().positions, walls).any()
