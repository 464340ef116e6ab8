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


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Slow tests without their own `@pytest.mark.timeout` get `SLOW_TIMEOUT`."""
    for item in items:
        if item.get_closest_marker("slow") and not item.get_closest_marker("timeout"):
            item.add_marker(pytest.mark.timeout(SLOW_TIMEOUT))
