"""Exceptions raised for misuse of mrenv. Each message names the bad value and what is allowed."""

from __future__ import annotations


class MrenvError(Exception):
    """Base class of every error mrenv raises on purpose."""


class ConfigError(MrenvError, ValueError):
    """An unknown config key or an invalid config value."""


class ScenarioError(MrenvError, ValueError):
    """A scenario that cannot be built (too many robots for the space, overlapping spawns)."""


class ActionError(MrenvError, ValueError):
    """An action with a wrong shape, a NaN/inf entry, or for an unknown agent."""
