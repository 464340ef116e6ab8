"""Shared pytest setup: pygame runs headless (no window, no audio device); tests marked slow get
a longer pytest-timeout limit than pyproject.toml's `timeout`."""

import os

import pytest

os.environ["SDL_VIDEODRIVER"] = "dummy"
os.environ["SDL_AUDIODRIVER"] = "dummy"
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

SLOW_TIMEOUT = 1800
"""pytest-timeout's limit (s) for tests marked slow (training, closed loops, notebooks); the
others get pyproject.toml's `timeout`. Generous: the suite runs on shared 2-core machines."""


SLOW_BY_DURATION: tuple[str, ...] = (
    "tests/baselines/test_classical.py::test_orca_two_robot_swap",
    "tests/baselines/test_classical.py::test_goal_seeking_reaches_goal_alone",
    "tests/baselines/test_mappo.py::test_loading_imports_no_torch",
    "tests/mrenv/test_vector_env.py::test_two_workers_bit_identical",
    "tests/mrenv/test_vector_env.py::test_without_autoreset_finished_worlds_wait_for_a_masked_reset",
    "tests/mrenv/test_vector_env.py::test_workers_report_errors_and_close",
    "tests/planner/test_row_selection.py::test_planner_plans_agree_with_and_without_selection",
    "tests/planner/test_policy.py::test_a_lone_robot_keeps_its_schedule",
    "tests/mrenv/test_vector_env.py::test_bit_identical_to_separate_parallel_envs",
    "tests/integrations/test_torchrl.py::test_rollout_with_robots_leaving_runs_and_resets",
    "tests/integrations/test_torchrl_vector.py::"
    "test_rollout_with_partial_resets_matches_separate_envs",
)
"""Tests (node ids without parameters) that `pytest --durations=50` found among the slowest and
that carry no slow marker in their own file: marked slow here, so that `make test-fast` stays
short. Move the marker into the file when editing it, and drop the line here."""


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark `SLOW_BY_DURATION` slow; slow tests without their own `@pytest.mark.timeout` get
    `SLOW_TIMEOUT`."""
    for item in items:
        if item.nodeid.split("[", 1)[0] in SLOW_BY_DURATION:
            item.add_marker(pytest.mark.slow)
        if item.get_closest_marker("slow") and not item.get_closest_marker("timeout"):
            item.add_marker(pytest.mark.timeout(SLOW_TIMEOUT))
