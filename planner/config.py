"""PlannerConfig: every setting of the QP planner, in one section per component.

    PlannerConfig()                          # = PlannerConfig.preset("best")
    PlannerConfig.paper()                    # = PlannerConfig.preset("paper"), the paper's method
    cfg.replace(solver={"row_selection": False}, deadlock=DeadlockConfig(rule="none"))
    PlannerConfig.from_dict({"regions": {"mode": "supporting"}}).to_dict()

Each section is a frozen dataclass that validates itself; `QPPlanner` resolves each into one
component when it is built (a region builder, a waypoint term, a solver, a fallback ladder, a
deadlock rule, a tracker), so `act` does not re-check options. Times in s, distances in m.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any, Literal, get_args, get_type_hints

from mrenv.config import check, check_non_negative, check_positive, from_dict
from mrenv.errors import ConfigError

Basis = Literal["polynomial", "bezier"]
InitialAcceleration = Literal["measured", "plan", "free"]
LimitNorm = Literal["box", "octagon"]
WaypointMode = Literal["equality", "soft"]
WaypointTarget = Literal["beyond_horizon", "timed_path"]
RegionMode = Literal["supporting", "buffered"]
ObstacleNormals = Literal["position", "path"]
PieceShape = Literal["circle", "capsule"]
Prediction = Literal["constant_acceleration", "constant_velocity", "paper"]
Backend = Literal["proxsuite", "daqp"]
DeadlockRule = Literal["none", "right_hand"]
DiffDriveTracker = Literal["mpc", "offset"]
GuidanceMode = Literal["none", "grid"]
Slide = Literal["none", "predicted", "priority"]


def _check_choices(section: Any) -> None:
    """Every `Literal`-typed field of a section holds one of its allowed values."""
    hints = get_type_hints(type(section))
    for f in fields(section):
        allowed = get_args(hints[f.name]) if getattr(hints[f.name], "__origin__", None) \
            is Literal else ()
        value = getattr(section, f.name)
        if allowed and value not in allowed:
            raise ConfigError(f"{type(section).__name__}.{f.name} = {value!r}; "
                              f"allowed: {list(allowed)}")


def _check_numbers(section: Any, positive: tuple[str, ...] = (),
                   non_negative: tuple[str, ...] = ()) -> None:
    where = type(section).__name__
    for key in positive:
        check_positive(where, key, getattr(section, key))
    for key in non_negative:
        check_non_negative(where, key, getattr(section, key))


@dataclass(frozen=True)
class TrajectoryConfig:
    """The plan's parametrisation and sampling (eq. 10-11, 19-21).

    One polynomial of degree 2n-1 per axis over `horizon`, or with `basis='bezier'`
    `bezier_segments` Bezier pieces whose control points carry the safety constraints (safe
    between samples too, the paper's future work). Samples every `tau` for the peer prediction,
    the safe regions (eq. 20) and the derivative limits (eq. 21); `limit_norm` 'box' bounds each
    axis (the paper), 'octagon' approximates the norm bound. `initial_acceleration`: the initial
    state pins the measured acceleration ('measured', the paper's x = [p v a]), the previous
    plan's ('plan') or none ('free'); `diff_drive_initial_acceleration` the same for a
    differential drive, whose rate-limited wheels cannot jump the acceleration.
    """

    n: int = 3
    horizon: float = 3.0
    tau: float = 0.1
    basis: Basis = "polynomial"
    bezier_segments: int = 3
    initial_acceleration: InitialAcceleration = "free"
    diff_drive_initial_acceleration: InitialAcceleration = "plan"
    limit_norm: LimitNorm = "octagon"

    def __post_init__(self) -> None:
        _check_choices(self)
        if not (isinstance(self.n, int) and self.n >= 2):
            raise ConfigError(f"TrajectoryConfig.n = {self.n!r}; allowed: an int >= 2 "
                              "(degree 2n-1 >= 3 to pin position, velocity and acceleration)")
        _check_numbers(self, positive=("horizon", "tau"))
        if self.tau > self.horizon:
            raise ConfigError(f"TrajectoryConfig.tau = {self.tau} exceeds "
                              f"horizon = {self.horizon}")
        check(isinstance(self.bezier_segments, int) and self.bezier_segments >= 1,
              "TrajectoryConfig", "bezier_segments", self.bezier_segments, "an int >= 1")

    @property
    def degree(self) -> int:
        return 2 * self.n - 1

    @property
    def num_samples(self) -> int:
        return int(round(self.horizon / self.tau))


@dataclass(frozen=True)
class CostConfig:
    """Weights of the objective (eq. 12-18): `q_nm1` and `q_n` the integrated squared (n-1)th
    and nth derivatives, `q_final` the terminal position toward the target (`q_final_vel` the
    terminal velocity when the target is the goal), `q_obs`, `k_p` and `obstacle_threshold` the
    obstacle potential. `q_acc_continuity` (ours, 0 = off) weighs the plan's initial
    acceleration's departure from the previous plan's, where the initial state leaves it free:
    smoother plans for some punctuality (docs/decisions.md)."""

    q_nm1: float = 1.0
    q_n: float = 0.1
    q_final: float = 20.0
    q_final_vel: float = 5.0
    q_obs: float = 1.0
    k_p: float = 4.0
    obstacle_threshold: float = 0.75
    q_acc_continuity: float = 0.0

    def __post_init__(self) -> None:
        _check_numbers(self, positive=("k_p",),
                       non_negative=("q_nm1", "q_n", "q_final", "q_final_vel", "q_obs",
                                     "obstacle_threshold", "q_acc_continuity"))


@dataclass(frozen=True)
class WaypointConfig:
    """How the time-stamped waypoints drive the plan.

    `target='beyond_horizon'` (the paper's reading): the terminal target is the first waypoint
    stamped beyond the horizon; an overdue waypoint becomes the target itself. 'timed_path'
    (ours): the waypoints get arrival times no earlier than `lead` s before their stamps and no
    earlier than reachable at `catch_up` times the top speed along the path from the robot,
    and the target is where that timed path is at the horizon's end (so a late robot hurries
    and an early one holds its schedule). Measured: a 2 s lead bought slack at the crowded
    intersection but broke the doorway's one-at-a-time schedule (4 % against 67 % success).
    Waypoints timed inside the horizon are pinned as equalities (eq. 19, `mode='equality'`) or
    pulled toward with weight `q_waypoint` (`mode='soft'`). `keep_right` (ours,
    `planner.lanes`): in a corridor the aim and those waypoints move to the right of the way by
    the robot's radius + the regions' safety margin + `lane_gap`, less where a lidar circle is
    nearer on that side, so robots meeting head-on pass side by side (True in best, with
    capsule walls, `PerceptionConfig.piece_shape`: the sparse maze from 27 to 70 % on 30 seeds,
    0 contacts; False, the paper: the scenario's points, where two robots swapping the ends of
    a 1 m corridor stood nose to nose; docs/decisions.md)."""

    mode: WaypointMode = "soft"
    q_waypoint: float = 50.0
    target: WaypointTarget = "timed_path"
    catch_up: float = 0.8
    lead: float = 0.5
    keep_right: bool = True
    lane_gap: float = 0.05

    def __post_init__(self) -> None:
        _check_choices(self)
        _check_numbers(self, positive=("catch_up",), non_negative=("q_waypoint", "lane_gap"))
        check(isinstance(self.keep_right, bool), "WaypointConfig", "keep_right",
              self.keep_right, "True or False")
        check_non_negative("WaypointConfig", "lead", self.lead, finite=False)
        check(self.catch_up <= 1.0, "WaypointConfig", "catch_up", self.catch_up,
              "a fraction of the top speed in (0, 1]")


@dataclass(frozen=True)
class RegionConfig:
    """Safe regions (section V). `mode='supporting'` (the paper): per sample time, separating
    hyperplanes between the ego's reference and each predicted peer (`prediction`, eq. 2).
    'buffered': reciprocal buffered Voronoi cells from both robots' positions now, the same
    polytope at every sample. Sizes grow by `safety_margin`; `obstacle_hyperplanes` adds one
    face per lidar circle, its normal toward the circle from the robot's position
    (`obstacle_normals='position'`) or from the nearest point of its previous plan ('path':
    planes along a wall instead of across the way); `reach` bounds the region with a box.
    A plane that would cut off the robot (after an overlap of the inflated sizes) is moved to
    pass `overlap_margin` beyond it: with a margin, two robots standing inside each other's
    margins may close in by that much every cycle (measured: 1e-3 m let two still robots creep
    into contact over 20 s); with 0 they may only part. `slide` (buffered regions on the
    sample rows only): the plane of a pair follows both robots' constant-velocity predictions
    over the horizon instead of holding today's midpoint — 'predicted' for every pair whose
    predictions pass clear, 'priority' (best) also giving
    right of way at a crossing to the robot nearer it (`planner.regions.BufferedRegions`)."""

    mode: RegionMode = "buffered"
    prediction: Prediction = "constant_acceleration"
    reach: float = 8.0
    safety_margin: float = 0.05
    obstacle_hyperplanes: bool = True
    obstacle_normals: ObstacleNormals = "path"
    overlap_margin: float = 0.0
    slide: Slide = "priority"

    def __post_init__(self) -> None:
        _check_choices(self)
        _check_numbers(self, positive=("reach",), non_negative=("safety_margin",
                                                                  "overlap_margin"))


@dataclass(frozen=True)
class PerceptionConfig:
    """Lidar to obstacle circles (section IV): clusters split at range jumps over `split_jump`
    and into pieces no longer than `max_cluster_length` (0: no limit), the nearest
    `max_circles` kept. `memory` > 0 keeps circles of the scans of the last `memory` s that
    the current scan no longer shows (a wall seen edge-on from a doorway returns no ray).
    `bridge_rays`: a cluster goes on across up to that many no-returns between two returns
    within `split_jump` (rays a lidar dropped from a wall; 0: the paper's runs).
    `lost_peers` (ours, `planner.lost_peers`): a peer that stops being heard is followed by
    lidar and still planned against as a peer, its velocity from the centres of the last
    `lost_peer_window` s, until it is heard again or `lost_peer_coast` s pass without a
    cluster to continue it. `wall_end_memory` > 0 (ours, `planner.wall_ends`): the ends of
    walls the scan showed are kept as small circles for up to that many s, at most
    `max_wall_ends` of them, until a ray shows them gone (a jamb seen edge-on).
    `piece_shape`: what a piece's obstacle faces support: its cover circle (the paper), or
    `'capsule'` (ours, best), the segment between its end points grown to cover its
    returns, flat along a wall where the circle of a piece of length L stands 0.21 L in front
    of it (the circle still serves the cost, the guidance grid and the nearest-first cut).
    `split_corners` > 0 (ours; 0, off, in both presets): a piece is split again at its return
    farthest from its chord while that one is farther than this and behind the chord (a
    corner seen from inside). A capsule across a corner's chord, grown to reach the corner,
    bulged 0.11 m into the dense maze's 0.5 m corridors and held a lone robot at a turn for
    60 s; split at 0.03 m it arrives, but the 30-seed sweep lost (docs/decisions.md)."""

    max_circles: int = 12
    split_jump: float = 0.3
    max_cluster_length: float = 0.6
    memory: float = 0.3
    bridge_rays: int = 2
    lost_peers: bool = True
    lost_peer_window: float = 0.3
    lost_peer_coast: float = 0.5
    wall_end_memory: float = 60.0
    max_wall_ends: int = 16
    piece_shape: PieceShape = "capsule"
    split_corners: float = 0.0

    def __post_init__(self) -> None:
        _check_choices(self)
        _check_numbers(self, non_negative=("split_jump", "max_cluster_length", "memory",
                                           "lost_peer_coast", "wall_end_memory",
                                           "split_corners"),
                       positive=("lost_peer_window",))
        check(isinstance(self.lost_peers, bool), "PerceptionConfig", "lost_peers",
              self.lost_peers, "True or False")
        for name in ("max_circles", "bridge_rays", "max_wall_ends"):
            value = getattr(self, name)
            check(isinstance(value, int) and not isinstance(value, bool) and value >= 0,
                  "PerceptionConfig", name, value, "an int >= 0")


@dataclass(frozen=True)
class SolverConfig:
    """The QP backend and row selection (`planner.row_selection`, exact): a one-sided row starts
    in the working set when its slack at the previous plan is below `row_keep_distance`, a
    two-sided one when it uses more than half its range."""

    backend: Backend = "daqp"
    row_selection: bool = True
    row_keep_distance: float = 0.3

    def __post_init__(self) -> None:
        _check_choices(self)
        _check_numbers(self, non_negative=("row_keep_distance",))


@dataclass(frozen=True)
class FallbackConfig:
    """The ladder when the QP fails: follow the previous plan for at most `hold_time` (with
    `check_previous` only while it still lies in the current regions), then re-solve with the
    derivative limits relaxed by `relax_factor` (the paper's two steps), then brake (ours)."""

    hold_time: float = 0.4
    check_previous: bool = True
    relax_factor: float = 1.5

    def __post_init__(self) -> None:
        _check_numbers(self, positive=("relax_factor",), non_negative=("hold_time",))


@dataclass(frozen=True)
class DeadlockConfig:
    """`rule='right_hand'` (ours): a robot nearly still for `time` while its target is over a
    metre away aims `angle` rad to the right of its target for `time`; with `wall_aware` to the
    left when a lidar circle comes within `wall_clearance` of the right-hand aim 1 m ahead and
    the left is clearer. The waypoint terms are dropped while it escapes unless
    `waypoints_while_escaping` (they pull the plan back into the block: a swap of 6 stood
    still with them). An angle past a right angle (1.6 rad) also opens the gaps a ring of
    robots needs to turn (at 0.8 rad the ring only pressed inward). A robot is waiting, not
    stuck, while it could still reach its next waypoint by the stamp at `waiting_speed` times
    its top speed (0: never): a robot queued behind one that holds its own schedule then waits
    for it instead of swerving out of the lane (docs/decisions.md).

    `give_way` > 0 (ours, `planner.give_way`): a robot steps aside, off its way, for a peer
    within `give_way` m (between their outlines) ahead of it that stands in a passage too narrow
    to let it by and is not moving away; it waits there until the peer is out of the passage,
    for at most `give_way_patience` s at a time. In best at 1 m: the doorway with 8 robots 40.0 ->
    52.5 % on 30 seeds, no contacts (docs/decisions.md, "Giving way at a door")."""

    rule: DeadlockRule = "right_hand"
    time: float = 0.5
    angle: float = 1.6
    wall_aware: bool = True
    wall_clearance: float = 0.5
    waypoints_while_escaping: bool = False
    waiting_speed: float = 0.5
    give_way: float = 1.0
    give_way_patience: float = 4.0

    def __post_init__(self) -> None:
        _check_choices(self)
        _check_numbers(self, positive=("time", "give_way_patience"),
                       non_negative=("angle", "wall_clearance", "waiting_speed", "give_way"))


@dataclass(frozen=True)
class TrackingConfig:
    """Plan to action. Holonomic: PD (`kp`, `kd`) plus the plan's acceleration. Differential
    drive: `diff_drive='mpc'` (the paper's unicycle MPC over `mpc_horizon` at steps of
    `mpc_step`, on the solver's backend; the offset-point law when its QP fails) or 'offset'
    (the offset-point law alone, offset `lookahead`, gain `kp / 3`)."""

    kp: float = 6.0
    kd: float = 4.0
    diff_drive: DiffDriveTracker = "mpc"
    mpc_horizon: float = 2.0
    mpc_step: float = 0.1
    lookahead: float = 0.1

    def __post_init__(self) -> None:
        _check_choices(self)
        _check_numbers(self, positive=("mpc_horizon", "mpc_step", "lookahead"),
                       non_negative=("kp", "kd"))
        if self.mpc_step > self.mpc_horizon:
            raise ConfigError(f"TrackingConfig.mpc_step = {self.mpc_step} exceeds "
                              f"mpc_horizon = {self.mpc_horizon}")


@dataclass(frozen=True)
class GuidanceConfig:
    """The aim around obstacles (ours, `planner.guidance`): with `mode='grid'`, when the
    straight segment to the target crosses a lidar return inflated by the robot's radius +
    `clearance`, the aim moves to the farthest point in sight along a shortest path through a
    grid of `cell` m reaching `window` m around the robot (cells within `margin` more of a return
    cost up to `margin_cost` extra; returns remembered for `memory` s; the path searched again
    every `period` s). With the next waypoint beyond the grid the path ends at the border cell,
    within `goal_cone` rad of the waypoint's direction (pi: any), that minimises path cost plus
    straight distance to the waypoint."""

    mode: GuidanceMode = "grid"
    cell: float = 0.1
    window: float = 4.0
    period: float = 0.2
    clearance: float = 0.15
    margin: float = 0.3
    margin_cost: float = 4.0
    goal_cone: float = 2.0 * math.pi / 3.0
    memory: float = 5.0

    def __post_init__(self) -> None:
        _check_choices(self)
        _check_numbers(self, positive=("cell", "window"),
                       non_negative=("clearance", "margin", "margin_cost", "memory", "period"))
        check(0.0 < self.goal_cone <= math.pi, "GuidanceConfig", "goal_cone", self.goal_cone,
              "an angle in (0, pi] rad")


@dataclass(frozen=True)
class DeadlineConfig:
    """The hard time bound of one decision (ours; see `planner.deadline`): `act` returns within
    `budget` s of wall time (inf: no bound, and plans that do not depend on the clock). The
    backends get what is left minus `tracker_reserve` as their limit (daqp's time limit;
    proxsuite, which has none, an iteration cap from its measured time per iteration); the
    relaxed re-solve is skipped when it no longer fits; the MPC tracker gives way to the
    offset-point law when less than `tracker_reserve` is left. Over budget means the fallback
    ladder, never a late action."""

    budget: float = 0.020
    tracker_reserve: float = 0.002

    def __post_init__(self) -> None:
        check_non_negative("DeadlineConfig", "budget", self.budget, finite=False)
        check(self.budget > 0, "DeadlineConfig", "budget", self.budget,
              "a number of seconds > 0, or inf for no bound")
        _check_numbers(self, non_negative=("tracker_reserve",))


SECTIONS: dict[str, type] = {
    "trajectory": TrajectoryConfig,
    "costs": CostConfig,
    "waypoints": WaypointConfig,
    "regions": RegionConfig,
    "perception": PerceptionConfig,
    "solver": SolverConfig,
    "fallback": FallbackConfig,
    "deadlock": DeadlockConfig,
    "tracking": TrackingConfig,
    "guidance": GuidanceConfig,
    "deadline": DeadlineConfig,
}

# The paper's method and numbers, as section changes from the defaults (which are `best`).
_PAPER: dict[str, dict[str, Any]] = {
    "trajectory": {"initial_acceleration": "measured",
                   "diff_drive_initial_acceleration": "measured", "limit_norm": "box"},
    "waypoints": {"mode": "equality", "target": "beyond_horizon", "keep_right": False},
    "regions": {"mode": "supporting", "obstacle_hyperplanes": False,
                "obstacle_normals": "position", "overlap_margin": 1e-3},
    "perception": {"split_jump": 1e9, "max_cluster_length": 0.0, "memory": 0.0,
                   "bridge_rays": 0, "lost_peers": False, "wall_end_memory": 0.0,
                   "piece_shape": "circle"},
    "solver": {"backend": "proxsuite", "row_selection": False},
    "fallback": {"check_previous": False},
    "deadlock": {"rule": "none", "give_way": 0.0},
    "guidance": {"mode": "none"},
}
# `regions.slide` only acts on buffered regions; the paper's supporting ones ignore it.
PRESETS = ("best", "paper")


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of `QPPlanner`, one section per component (see each section's docstring).

    `PlannerConfig()` is the `best` preset; `paper()` the paper's method. Sections take their
    own dataclass or, in `replace` and `from_dict`, a mapping of the fields to change.
    """

    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    costs: CostConfig = field(default_factory=CostConfig)
    waypoints: WaypointConfig = field(default_factory=WaypointConfig)
    regions: RegionConfig = field(default_factory=RegionConfig)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    fallback: FallbackConfig = field(default_factory=FallbackConfig)
    deadlock: DeadlockConfig = field(default_factory=DeadlockConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)
    deadline: DeadlineConfig = field(default_factory=DeadlineConfig)

    _nested = SECTIONS

    def __post_init__(self) -> None:
        for name, cls in SECTIONS.items():
            value = getattr(self, name)
            if isinstance(value, Mapping):
                object.__setattr__(self, name, from_dict(cls, value,
                                                         where=f"PlannerConfig.{name}"))
            elif not isinstance(value, cls):
                raise ConfigError(f"PlannerConfig.{name} = {value!r}; allowed: a {cls.__name__}"
                                  " or a mapping of its fields")
        if self.tracking.mpc_horizon > self.trajectory.horizon:
            raise ConfigError(f"TrackingConfig.mpc_horizon = {self.tracking.mpc_horizon} "
                              f"exceeds the plan's horizon = {self.trajectory.horizon}")

    @classmethod
    def preset(cls, name: str) -> PlannerConfig:
        """'best' (our options beyond the paper: reciprocal buffered regions, lidar clusters
        split at range jumps and into short pieces, wall ends remembered, obstacles also as
        hyperplanes, the octagon speed limit, soft waypoints, the previous plan followed only
        while still safe, the right-hand rule against deadlocks, no initial acceleration pinned
        (a differential drive's from the previous plan), daqp with row selection, walls as
        capsules, lanes right of the way in corridors) or 'paper' (see `paper`)."""
        if name == "best":
            return cls()
        if name == "paper":
            return cls().replace(**_PAPER)
        raise ConfigError(f"PlannerConfig.preset({name!r}); allowed: {list(PRESETS)}")

    @classmethod
    def paper(cls) -> PlannerConfig:
        """The paper's method and numbers: t_h = 3 s, tau = 0.1 s, obstacle threshold 0.75 m,
        degree 2n-1 polynomial, supporting hyperplanes, per-axis derivative limits, waypoints as
        equalities, obstacles as a soft cost only, one cluster = one circle, proxsuite, fallback:
        previous solution then relaxed limits.

        The forward model is constant-acceleration kinematics p + v t + a t^2 / 2: the paper
        prints a t^2 (eq. 2), which doubles the acceleration's effect;
        `regions={'prediction': 'paper'}` reproduces it as printed.
        """
        return cls.preset("paper")

    @classmethod
    def best(cls) -> PlannerConfig:
        """Our best options (`preset('best')`, the same as `PlannerConfig()`)."""
        return cls.preset("best")

    def replace(self, **sections: Any) -> PlannerConfig:
        """A copy with sections replaced: a section dataclass replaces it whole, a mapping
        changes only the fields it names."""
        unknown = sorted(set(sections) - set(SECTIONS))
        if unknown:
            raise ConfigError(f"PlannerConfig.replace: unknown section(s) {unknown}; "
                              f"allowed: {list(SECTIONS)}")
        changes = {}
        for name, value in sections.items():
            if isinstance(value, Mapping):
                current = dataclasses.asdict(getattr(self, name))
                bad = sorted(set(value) - set(current))
                if bad:
                    raise ConfigError(f"PlannerConfig.{name}: unknown key(s) {bad}; allowed "
                                      f"keys are {sorted(current)}")
                value = from_dict(SECTIONS[name], {**current, **value},
                                  where=f"PlannerConfig.{name}")
            changes[name] = value
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Plain nested dict; `from_dict(cfg.to_dict()) == cfg`."""
        return {name: dataclasses.asdict(getattr(self, name)) for name in SECTIONS}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> PlannerConfig:
        """Build from a nested mapping (sections as mappings); unknown keys raise, and a key
        that belongs inside a section says which one."""
        if isinstance(data, Mapping):
            for key in data:
                if key not in SECTIONS:
                    owner = [s for s, c in SECTIONS.items()
                             if key in {f.name for f in fields(c)}]
                    hint = f" (it belongs in section {owner[0]!r})" if owner else ""
                    raise ConfigError(f"PlannerConfig: unknown key {key!r}{hint}; allowed "
                                      f"sections are {list(SECTIONS)}")
        return from_dict(cls, data)
