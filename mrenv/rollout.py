"""Policy protocol, `rollout()`, episode metrics and recordings.

A policy is any object with `reset(seed)` and `act(observation) -> action`; it sees only its own
robot's observation. `rollout` drives one episode with one policy per agent and returns an
`EpisodeResult` whose metrics every comparison in this project uses.

Punctuality (the waypoints' timestamps are the task): a waypoint is *on time* when it is reached
no later than its stamp + `ON_TIME_TOLERANCE` (early counts as on time; never reached counts as
not on time); `punctuality` turns a lateness array into the rate and the lateness statistics.

Recordings (`EpisodeResult.save` / `load`, `save_recording` / `load_recording`) are data-only:
one .npz of numpy arrays plus a JSON entry, versioned (`RECORDING_VERSION`), read with
`allow_pickle=False`; pickles are refused (`convert_legacy_recording(path, trusted=True)`).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import pickle
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from mrenv.team import base_env

ON_TIME_TOLERANCE = 0.5
"""Default slack (s): a waypoint reached no later than its stamp + this counts as on time."""

_ON_TIME_EPS = 1e-9  # env time is rounded to 1e-12 s: keep float noise off the boundary


def punctuality(lateness: ArrayLike,
                on_time_tolerance: float = ON_TIME_TOLERANCE) -> dict[str, float]:
    """Punctuality of a set of waypoints from their lateness (arrival - stamp, s; nan = never
    reached), e.g. `arrival - stamp` of one robot's whole route or of a whole team.

    Returns
    - `on_time_rate`: fraction of *all* the waypoints reached no later than
      stamp + `on_time_tolerance` (early is on time; a waypoint never reached is not on time);
    - `mean_abs_lateness` (s): mean of |arrival - stamp| over the reached waypoints, so arriving
      early counts as much as arriving late by the same amount (early is off the schedule too);
    - `mean_lateness` (s): mean signed lateness over the reached waypoints (negative: early);
    - `p95_lateness` (s): 95th percentile (numpy's linear interpolation) of the signed lateness
      over the reached waypoints.

    Rates are nan for an empty input, the lateness statistics nan when nothing was reached. The
    comparison with the tolerance allows 1e-9 s of float noise (env time is rounded to 1e-12 s).
    """
    late = np.asarray(lateness, dtype=float).ravel()
    reached = late[np.isfinite(late)]
    nan = float("nan")
    on_time = reached <= on_time_tolerance + _ON_TIME_EPS
    return {
        "on_time_rate": float(on_time.sum() / late.size) if late.size else nan,
        "mean_abs_lateness": float(np.mean(np.abs(reached))) if reached.size else nan,
        "mean_lateness": float(np.mean(reached)) if reached.size else nan,
        "p95_lateness": float(np.percentile(reached, 95)) if reached.size else nan,
    }


@runtime_checkable
class Policy(Protocol):
    """What `rollout` drives: one instance per robot."""

    def reset(self, seed: int | None = None) -> None: ...

    def act(self, observation: np.ndarray) -> np.ndarray: ...


class RandomPolicy:
    """Uniform random actions in [-1, 1]^2 (a floor for comparisons)."""

    def __init__(self) -> None:
        self.rng = np.random.default_rng()

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, observation: np.ndarray) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, size=2).astype(np.float32)


@dataclass
class RobotMetrics:
    """Outcome of one robot in one episode (times in s, lengths in m).

    `lateness` holds arrival - stamp for each waypoint of the robot's route, goal included (nan
    where not reached). `on_time_rate`, `mean_abs_lateness` and `mean_lateness` are
    `punctuality(lateness, on_time_tolerance)` with the tolerance `rollout` was given (see
    `punctuality`; `punctuality_at` recomputes them at another tolerance). A recording pickled
    before these fields existed gets them from `lateness` at `ON_TIME_TOLERANCE` when converted
    (`convert_legacy_recording`).
    """

    agent: str
    success: bool
    arrived: bool
    outcome: str
    robot_collisions: int
    static_collisions: int
    min_separation: float
    time_to_goal: float
    lateness: list[float]
    path_length: float
    straight_line: float
    rms_jerk: float
    timeout: bool
    on_time_rate: float = float("nan")
    mean_abs_lateness: float = float("nan")
    mean_lateness: float = float("nan")

    PUNCTUALITY_FIELDS: ClassVar[tuple[str, ...]] = (
        "on_time_rate", "mean_abs_lateness", "mean_lateness")

    def punctuality_at(self, on_time_tolerance: float = ON_TIME_TOLERANCE) -> dict[str, float]:
        """`punctuality` of this robot's route (its p95 too, though a route has few waypoints)."""
        return punctuality(self.lateness, on_time_tolerance)

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Unpickle; fill the punctuality fields of an older recording from `lateness`."""
        self.__dict__.update(state)
        if any(k not in state for k in self.PUNCTUALITY_FIELDS):
            p = self.punctuality_at(ON_TIME_TOLERANCE)
            for k in self.PUNCTUALITY_FIELDS:
                self.__dict__.setdefault(k, p[k])


@dataclass
class EpisodeResult:
    """Per-robot metrics, episode aggregates and, when recorded, the frames of the episode.

    `on_time_tolerance` (s) is the slack `rollout` scored the robots' punctuality with, and the
    default of `summary`.
    """

    scenario: str
    seed: int | None
    num_robots: int
    steps: int
    duration: float
    robots: list[RobotMetrics]
    decision_time_s: float
    wall_time_s: float
    frames: list[Any] = field(default_factory=list, repr=False)
    on_time_tolerance: float = ON_TIME_TOLERANCE

    @property
    def success_rate(self) -> float:
        return float(np.mean([r.success for r in self.robots]))

    @property
    def robot_collisions(self) -> int:
        """Robot-robot contacts (each contact counted once, not once per robot)."""
        return sum(r.robot_collisions for r in self.robots) // 2

    @property
    def static_collisions(self) -> int:
        return sum(r.static_collisions for r in self.robots)

    @property
    def min_separation(self) -> float:
        return float(min(r.min_separation for r in self.robots))

    def summary(self, on_time_tolerance: float | None = None) -> dict[str, float]:
        """Scalar aggregates of the episode (what comparisons tabulate).

        Punctuality pools every waypoint of every robot (each robot's whole route, goal
        included; see `punctuality`): `on_time_rate` is the fraction of all of them reached no
        later than stamp + `on_time_tolerance` (default: the result's own, `ON_TIME_TOLERANCE`
        unless `rollout` was given another; never reached = not on time); `mean_abs_lateness`
        (s) the mean |arrival - stamp| over the reached ones (early counts as |early|);
        `mean_lateness` and `p95_lateness` (s) the mean and 95th percentile of the signed
        lateness over the reached ones (negative: early).
        """
        tol = self.on_time_tolerance if on_time_tolerance is None else on_time_tolerance
        punct = punctuality([x for r in self.robots for x in r.lateness], tol)
        ratio = [r.path_length / r.straight_line for r in self.robots
                 if r.arrived and r.straight_line > 1e-6]
        return {
            "success_rate": self.success_rate,
            "robot_collisions": float(self.robot_collisions),
            "static_collisions": float(self.static_collisions),
            "timeout_rate": float(np.mean([r.timeout for r in self.robots])),
            "on_time_rate": punct["on_time_rate"],
            "mean_abs_lateness": punct["mean_abs_lateness"],
            "mean_lateness": punct["mean_lateness"],
            "p95_lateness": punct["p95_lateness"],
            "path_ratio": float(np.mean(ratio)) if ratio else float("nan"),
            "rms_jerk": float(np.mean([r.rms_jerk for r in self.robots])),
            "min_separation": self.min_separation,
            "decision_time_ms": 1e3 * self.decision_time_s,
            "steps": float(self.steps),
        }

    def to_dict(self) -> dict[str, Any]:
        """Everything but the frames as plain data, with `summary()` under "summary"."""
        d = asdict(self)
        d.pop("frames")
        d["summary"] = self.summary()
        return d

    def save(self, path: str | Path) -> Path:
        """Write the result with its frames as a data-only recording (see `save_recording`)."""
        return save_recording(self, path)

    @staticmethod
    def load(path: str | Path) -> EpisodeResult:
        """Read a recording written by `save` (see `load_recording`; pickles are refused)."""
        return load_recording(path)


def _pairwise_gap(pos: np.ndarray, radius: np.ndarray, active: np.ndarray) -> np.ndarray:
    """Per robot, the smallest surface gap to any other active robot (inf when alone)."""
    d = np.hypot(pos[:, None, 0] - pos[None, :, 0], pos[:, None, 1] - pos[None, :, 1])
    gap = d - radius[:, None] - radius[None, :]
    mask = active[:, None] & active[None, :]
    np.fill_diagonal(mask, False)
    return np.where(mask, gap, np.inf).min(axis=1)


def rollout(
    env: Any,
    policies: Mapping[str, Policy] | Policy | Callable[[str], Policy],
    seed: int | None = None,
    record: bool = False,
    max_steps: int | None = None,
    on_time_tolerance: float = ON_TIME_TOLERANCE,
) -> EpisodeResult:
    """Run one episode of `env` (a `MultiRobotEnv`, or a PettingZoo parallel wrapper of one) and
    measure it.

    The episode is driven through `env` (so wrappers see every reset and step and the policies
    get the observations they return); the metrics come from the base env's `team_state()`.
    `policies` is a dict agent -> Policy, a single Policy shared by every robot (stateless ones
    only), or a factory agent -> Policy. Each policy is reset with `seed + robot index`. A policy
    that has `overlay()` gets it drawn when the env renders. `record=True` keeps a snapshot of
    every step in `result.frames` for re-rendering. `on_time_tolerance` (s) is the slack after a
    waypoint's stamp within which reaching it counts as on time (see `punctuality`).
    """
    if math.isnan(on_time_tolerance):
        raise ValueError("rollout: on_time_tolerance is nan; allowed: a number of seconds")
    from mrenv.render import snapshot

    base = base_env(env)
    obs, _ = env.reset(seed=seed)
    agents = list(base.possible_agents)
    if isinstance(policies, Mapping):
        missing = [a for a in agents if a not in policies]
        if missing:
            raise ValueError(f"rollout: no policy for agents {missing}")
        pol = dict(policies)
    elif callable(policies) and not hasattr(policies, "act"):
        pol = {a: policies(a) for a in agents}
    else:
        pol = dict.fromkeys(agents, policies)
    for i, a in enumerate(agents):
        pol[a].reset(None if seed is None else seed + i)

    team = base.team_state()
    n = team.num_robots
    radius = team.radius
    min_sep = np.full(n, np.inf)
    path = np.zeros(n)
    start = team.positions
    acc_hist: list[np.ndarray] = []
    active_hist: list[np.ndarray] = []
    frames = [snapshot(base)] if record else []
    decide = 0.0
    decisions = 0
    steps = 0
    t_wall = time.perf_counter()
    limit = max_steps if max_steps is not None else base.config.max_cycles
    while env.agents and steps < limit:
        actions = {}
        t0 = time.perf_counter()
        for a in env.agents:
            actions[a] = pol[a].act(obs[a])
        decide += time.perf_counter() - t0
        decisions += len(actions)
        if base.render_mode is not None:  # overlays only matter to a renderer
            overlays = {a: pol[a].overlay() for a in env.agents if hasattr(pol[a], "overlay")}
            if overlays:
                base.set_overlays(overlays)
        was_active = team.active
        prev = team.positions
        obs, _, _, _, _ = env.step(actions)
        steps += 1
        team = base.team_state()
        path += np.where(was_active, np.hypot(*(team.positions - prev).T), 0.0)
        min_sep = np.minimum(min_sep, np.where(was_active, _pairwise_gap(
            team.positions, radius, was_active), np.inf))
        acc_hist.append(team.accelerations)
        active_hist.append(was_active)
        if record:
            frames.append(snapshot(base))
    wall = time.perf_counter() - t_wall

    robots = []
    acc = np.array(acc_hist) if acc_hist else np.zeros((0, n, 2))
    act = np.array(active_hist) if active_hist else np.zeros((0, n), dtype=bool)
    arrived_all = team.arrived
    for i, a in enumerate(agents):
        wps = team.route(i)
        arrived = bool(arrived_all[i])
        collisions = int(team.robot_contacts[i] + team.static_contacts[i])
        lateness = [float(x) for x in team.route_lateness(i)]
        punct = punctuality(lateness, on_time_tolerance)
        steps_i = act[:, i]
        if steps_i.sum() >= 3:
            jerk = np.diff(acc[steps_i, i], axis=0) / base.config.dt
            rms_jerk = float(np.sqrt(np.mean(np.sum(jerk**2, axis=1))))
        else:
            rms_jerk = 0.0
        pts = np.vstack((start[i], wps[:, :2]))
        robots.append(RobotMetrics(
            agent=a,
            success=arrived and collisions == 0,
            arrived=arrived,
            outcome=team.outcomes[i],
            robot_collisions=int(team.robot_contacts[i]),
            static_collisions=int(team.static_contacts[i]),
            min_separation=float(min_sep[i]),
            time_to_goal=float(team.arrival[i, team.waypoint_count[i] - 1]),
            lateness=lateness,
            path_length=float(path[i]),
            straight_line=float(np.sum(np.hypot(*np.diff(pts, axis=0).T))),
            rms_jerk=rms_jerk,
            timeout=not arrived and team.outcomes[i] in ("timeout", "running"),
            **{k: punct[k] for k in RobotMetrics.PUNCTUALITY_FIELDS},
        ))
    return EpisodeResult(
        scenario=base.scenario_name, seed=seed, num_robots=n, steps=steps, duration=team.time,
        robots=robots, decision_time_s=decide / max(decisions, 1), wall_time_s=wall,
        frames=frames, on_time_tolerance=float(on_time_tolerance),
    )


def render_recording(result: EpisodeResult | str | Path, path: str | Path | None = None,
                     every: int = 1, fps: int = 25) -> list[np.ndarray]:
    """Re-render a recorded episode to frames, and to a GIF/MP4 when `path` is given."""
    from mrenv.render import Renderer, write_video

    if not isinstance(result, EpisodeResult):
        result = EpisodeResult.load(result)
    if not result.frames:
        raise ValueError("render_recording: the result holds no frames; rollout(record=True)")
    renderer = Renderer(mode="rgb_array")
    frames = [renderer.draw(s) for s in result.frames[::every]]
    if path is not None:
        write_video(frames, path, fps=max(1, fps // every))
    return frames


# --- recordings: one data-only .npz (numpy arrays + a JSON entry), never a pickle -------------

RECORDING_FORMAT = "mrenv-recording"
RECORDING_VERSION = 1
"""Version of the recording layout that `save_recording` writes and `load_recording` reads."""

_ZIP_MAGIC = b"PK\x03\x04"
_CONVERT_HINT = (
    "recordings are data-only now (an .npz of numpy arrays and JSON, read without unpickling); "
    "an old pickled recording that you trust (unpickling runs whatever code the file names) "
    "converts with mrenv.rollout.convert_legacy_recording(path, trusted=True)")


class RecordingError(ValueError):
    """A file that `load_recording` will not read: not a recording, damaged, a version this
    mrenv does not know, or (`LegacyRecordingError`) an old pickle."""


class LegacyRecordingError(RecordingError):
    """An old pickled recording: refused (see `convert_legacy_recording`)."""


class _Writer:
    """Encodes plain data as JSON with the numpy arrays set aside (equal arrays stored once)."""

    def __init__(self) -> None:
        self.arrays: dict[str, np.ndarray] = {}
        self._by_content: dict[tuple, str] = {}

    def array(self, a: np.ndarray, where: str) -> str:
        if a.dtype.hasobject:
            raise RecordingError(f"save: {where} is an object array ({a.dtype}); recordings "
                                 "hold plain data only")
        raw = a.tobytes()
        key = (a.dtype.str, a.shape, hashlib.sha256(raw).digest())
        name = self._by_content.get(key)
        if name is None or self.arrays[name].tobytes() != raw:
            name = f"a{len(self.arrays)}"
            self.arrays[name] = a
            self._by_content[key] = name
        return name

    def enc(self, v: Any, where: str) -> Any:
        from mrenv.render import Snapshot

        if isinstance(v, np.ndarray):
            return {"t": "array", "a": self.array(v, where)}
        if isinstance(v, np.generic):  # before float: np.float64 is a float
            return {"t": "scalar", "a": self.array(np.asarray(v), where)}
        if v is None or type(v) in (bool, int, float, str):
            return v
        if type(v) is list:
            return [self.enc(x, f"{where}[{i}]") for i, x in enumerate(v)]
        if type(v) is tuple:
            return {"t": "tuple", "v": [self.enc(x, f"{where}[{i}]") for i, x in enumerate(v)]}
        if type(v) is dict:
            bad = [k for k in v if type(k) is not str]
            if bad:
                raise RecordingError(f"save: {where} has keys {bad[:3]} that are not strings; "
                                     "recordings hold plain data only")
            return {"t": "dict", "v": {k: self.enc(x, f"{where}[{k!r}]") for k, x in v.items()}}
        if type(v) is Snapshot:
            return {"t": "Snapshot",
                    "v": {f.name: self.enc(getattr(v, f.name), f"{where}.{f.name}")
                          for f in fields(Snapshot)}}
        raise RecordingError(
            f"save: {where} is a {type(v).__module__}.{type(v).__qualname__}; recordings hold "
            "plain data only (None, bool, int, float, str, list, tuple, dict with str keys, "
            "numpy arrays and scalars, mrenv.render.Snapshot)")

    def column(self, values: list[Any], where: str) -> dict[str, Any]:
        """One Snapshot field over all frames: stored once when it never changes, stacked when
        it is an array of one shape and dtype, else frame by frame."""
        first = values[0]
        if all(type(v) is np.ndarray and v.dtype == first.dtype and v.shape == first.shape
               and not v.dtype.hasobject for v in values):
            raw = first.tobytes()
            if all(v is first or v.tobytes() == raw for v in values):
                return {"const": self.enc(first, where)}
            return {"stack": self.array(np.stack(values), where)}
        encoded = [self.enc(v, where) for v in values]
        text = json.dumps(encoded[0])
        if all(json.dumps(e) == text for e in encoded[1:]):
            return {"const": encoded[0]}
        return {"each": encoded}

    def frames(self, frames: list[Any]) -> dict[str, Any]:
        from mrenv.render import Snapshot

        if frames and all(type(f) is Snapshot for f in frames):
            return {"t": "snapshots", "count": len(frames),
                    "columns": {f.name: self.column([getattr(s, f.name) for s in frames],
                                                    f"frames[].{f.name}")
                                for f in fields(Snapshot)}}
        return {"t": "list", "v": [self.enc(x, f"frames[{i}]") for i, x in enumerate(frames)]}


class _Reader:
    """Decodes what `_Writer` wrote, from an open `np.load(..., allow_pickle=False)`."""

    def __init__(self, data: Any) -> None:
        self.data = data
        self._cache: dict[str, np.ndarray] = {}

    def array(self, name: str) -> np.ndarray:
        if name not in self._cache:
            if type(name) is not str or not name.startswith("a") or name not in self.data.files:
                raise RecordingError(f"no array {name!r} in the file")
            self._cache[name] = self.data[name]
        return self._cache[name]

    def dec(self, x: Any) -> Any:
        from mrenv.render import Snapshot

        if x is None or type(x) in (bool, int, float, str):
            return x
        if type(x) is list:
            return [self.dec(v) for v in x]
        if type(x) is not dict:
            raise RecordingError(f"unexpected {type(x).__name__} in the JSON")
        tag = x.get("t")
        if tag == "array":
            return self.array(x["a"])
        if tag == "scalar":
            return self.array(x["a"])[()]
        if tag == "tuple":
            return tuple(self.dec(v) for v in x["v"])
        if tag == "dict":
            return {str(k): self.dec(v) for k, v in x["v"].items()}
        if tag == "Snapshot":
            return Snapshot(**{k: self.dec(v) for k, v in x["v"].items()})
        raise RecordingError(f"unknown entry type {tag!r} in the JSON")

    def frames(self, x: dict[str, Any]) -> list[Any]:
        from mrenv.render import Snapshot

        if x["t"] == "list":
            return [self.dec(v) for v in x["v"]]
        if x["t"] != "snapshots":
            raise RecordingError(f"unknown frames layout {x['t']!r}")
        n = int(x["count"])
        cols: dict[str, list[Any]] = {}
        for name, col in x["columns"].items():
            if "const" in col:
                v = self.dec(col["const"])
                cols[name] = [v] * n
            elif "stack" in col:
                arr = self.array(col["stack"])
                if arr.shape[:1] != (n,):
                    raise RecordingError(f"frames column {name!r} holds {arr.shape[:1]} rows, "
                                         f"not {n}")
                cols[name] = [arr[i, ...] for i in range(n)]
            else:
                cols[name] = [self.dec(v) for v in col["each"]]
                if len(cols[name]) != n:
                    raise RecordingError(f"frames column {name!r} holds {len(cols[name])} "
                                         f"values, not {n}")
        return [Snapshot(**{k: v[i] for k, v in cols.items()}) for i in range(n)]


def save_recording(result: EpisodeResult, path: str | Path) -> Path:
    """Write `result` (every field, its robots' metrics and its frames) to `path` as one
    data-only file: an .npz (zip of .npy arrays, compressed) with a JSON entry `meta` (format,
    version, the scalars, the robots, the frames' layout) and the arrays it refers to. Nothing in
    it is pickled; `load_recording` reads it with `allow_pickle=False`. The file is written next
    to `path` and moved into place, so a reader never sees half of it. `.npz` is the natural
    suffix; the path is used as given."""
    path = Path(path)
    w = _Writer()
    meta = {
        "format": RECORDING_FORMAT,
        "version": RECORDING_VERSION,
        "result": {f.name: w.enc(getattr(result, f.name), f.name)
                   for f in fields(EpisodeResult) if f.name not in ("robots", "frames")},
        "robots": [{f.name: w.enc(getattr(r, f.name), f"robots[{i}].{f.name}")
                    for f in fields(RobotMetrics)} for i, r in enumerate(result.robots)],
        "frames": w.frames(list(result.frames)),
    }
    text = json.dumps(meta, allow_nan=True)
    arrays = {"meta": np.frombuffer(text.encode("utf-8"), dtype=np.uint8), **w.arrays}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def load_recording(path: str | Path) -> EpisodeResult:
    """Read a recording written by `save_recording` (with `allow_pickle=False`: nothing in the
    file can run code). Raises `LegacyRecordingError` for an old pickled recording (it is never
    unpickled; see `convert_legacy_recording`) and `RecordingError` for anything else that is
    not a recording this mrenv reads: a damaged or truncated file, another format, or a format
    version other than `RECORDING_VERSION`."""
    path = Path(path)
    with open(path, "rb") as fh:
        head = fh.read(8)
    if head[:4] != _ZIP_MAGIC:
        if head[:1] == b"\x80" or path.suffix.lower() in (".pkl", ".pickle"):
            raise LegacyRecordingError(f"{path}: a pickle, refused (not unpickled); "
                                       + _CONVERT_HINT)
        what = "empty" if not head else f"first bytes {head!r}"
        raise RecordingError(f"{path}: not an mrenv recording ({what}; a recording is an .npz "
                             "written by EpisodeResult.save): truncated, garbage or another "
                             "format")
    try:
        with np.load(path, allow_pickle=False) as data:
            if "meta" not in data.files:
                raise RecordingError("no 'meta' entry: not written by EpisodeResult.save")
            raw = data["meta"]
            if raw.dtype != np.uint8 or raw.ndim != 1:
                raise RecordingError(f"'meta' is {raw.dtype} {raw.shape}, not JSON bytes")
            meta = json.loads(raw.tobytes().decode("utf-8"))
            if type(meta) is not dict or meta.get("format") != RECORDING_FORMAT:
                fmt = meta.get("format") if type(meta) is dict else None
                raise RecordingError(f"format {fmt!r}, not {RECORDING_FORMAT!r}")
            version = meta.get("version")
            if version != RECORDING_VERSION:
                newer = type(version) is int and version > RECORDING_VERSION
                raise RecordingError(
                    f"recording format version {version!r}"
                    + (", newer than this mrenv" if newer else ", unknown")
                    + f"; this mrenv reads version {RECORDING_VERSION}"
                    + ("; upgrade mrenv to read it" if newer else ""))
            r = _Reader(data)
            scalars = {k: r.dec(v) for k, v in meta["result"].items()}
            robots = [RobotMetrics(**{k: r.dec(v) for k, v in rm.items()})
                      for rm in meta["robots"]]
            return EpisodeResult(**scalars, robots=robots, frames=r.frames(meta["frames"]))
    except RecordingError as exc:
        raise type(exc)(f"{path}: {exc}") from None
    except Exception as exc:  # noqa: BLE001 - any failure to parse the file is this one error
        if "allow_pickle" in str(exc):
            raise LegacyRecordingError(f"{path}: holds pickled object arrays, refused (not "
                                       "unpickled); " + _CONVERT_HINT) from exc
        raise RecordingError(f"{path}: not a readable mrenv recording, damaged or truncated "
                             f"({type(exc).__name__}: {exc})") from exc


def convert_legacy_recording(path: str | Path, out: str | Path | None = None, *,
                             trusted: bool = False) -> Path:
    """Rewrite an old pickled recording (`EpisodeResult.save` before the data-only format) as a
    data-only one at `out` (default: `path` with the suffix `.npz`); returns `out`.

    Unpickling runs whatever code the file names, so this needs `trusted=True`: only for a file
    you made yourself or otherwise trust. Recordings from before the punctuality fields get
    them from `lateness` at `ON_TIME_TOLERANCE` (and that tolerance)."""
    path = Path(path)
    if trusted is not True:
        raise ValueError(f"convert_legacy_recording({str(path)!r}): unpickling runs whatever "
                         "code the file names; pass trusted=True if you trust this file")
    with open(path, "rb") as fh:
        obj = pickle.load(fh)  # noqa: S301 - trusted=True was given
    if not isinstance(obj, EpisodeResult):
        raise RecordingError(f"{path}: holds a {type(obj).__name__}, not an EpisodeResult")
    return save_recording(obj, path.with_suffix(".npz") if out is None else out)
