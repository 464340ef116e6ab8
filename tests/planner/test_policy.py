"""QPPlanner as a Policy: observation only, the last plan, the fallback ladder, the config."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mrenv
from mrenv.errors import ConfigError
from mrenv.observation import ObservationLayout
from mrenv.render import Overlay
from planner import Plan, PlannerConfig, QPPlanner, make_policies
from planner.observation import decode
from planner.qp import QPResult, QPStatus
from planner.targets import RightHandRule, Target, TimedPath, make_deadlock_rule, on_schedule

NUM_RAYS = 64
RANGE = 6.0
FIREFLY_BODY = (0.66, 0.66, 0.0, 0.33)
FIREFLY_LIMITS = (0.0, 2.0, 3.0, 2.0)  # holonomic, 2 m/s, 3 m/s^2, 2 rad/s


def standalone_layout(max_peers: int = 7) -> ObservationLayout:
    """A layout built without any env (the planner must need nothing else)."""
    angles = tuple(np.linspace(-math.pi, math.pi, NUM_RAYS, endpoint=False).tolist())
    return ObservationLayout(num_waypoints=3, num_rays=NUM_RAYS, max_peers=max_peers,
                             ray_angles=angles, lidar_range=RANGE)


def make_obs(layout: ObservationLayout, *, time: float = 0.0, pos=(0.0, 0.0), vel=(0.0, 0.0),
             acc=(0.0, 0.0), heading: float = 0.0, goal=(6.0, 0.0), goal_time: float = 6.0,
             peers=(), lidar: np.ndarray | None = None) -> np.ndarray:
    """One robot (a Firefly) with only its goal as waypoint; `peers` rows are (x, y, vx, vy)."""
    rows = np.zeros((layout.max_peers, 11))
    for i, (x, y, vx, vy) in enumerate(peers):
        rows[i] = (1.0, x, y, vx, vy, 0.0, 0.0, 0.66, 0.66, 0.0, 0.0)
    wps = np.zeros((layout.num_waypoints, 4))
    wps[0] = (goal[0], goal[1], goal_time, 1.0)
    return layout.pack({
        "time": [time], "position": pos, "velocity": vel, "acceleration": acc,
        "heading": [math.cos(heading), math.sin(heading)], "omega": [0.0],
        "body": FIREFLY_BODY, "limits": FIREFLY_LIMITS, "waypoints": wps,
        "lidar": np.full(layout.num_rays, RANGE) if lidar is None else lidar,
        "lidar_age": [0.0], "peers": rows,
    })


def in_regions(plan: Plan, tol: float = 1e-5) -> bool:
    A, b = plan.polytopes
    pts = plan.positions[1:]  # positions[0] is t = 0, the polytopes start at t = tau
    return bool(np.all(np.einsum("sfa,sa->sf", A, pts) <= b + tol))


def infeasible() -> QPResult:
    inf = math.inf
    return QPResult(None, QPStatus.INFEASIBLE, 1, 1e-5, inf, inf, inf)


class ScriptedSolve:
    """Replaces a backend's solve: answers from `script` in turn ('infeasible' or 'real')."""

    def __init__(self, real, script):
        self.real = real
        self.script = list(script)
        self.calls = 0

    def __call__(self, *args, **kwargs):
        what = self.script[min(self.calls, len(self.script) - 1)]
        self.calls += 1
        return infeasible() if what == "infeasible" else self.real(*args, **kwargs)


# --- observation only -------------------------------------------------------------------------


def test_planner_needs_only_the_layout_and_observations() -> None:
    env = mrenv.parallel_env("intersection", num_robots=3)
    obs, _ = env.reset(seed=1)
    agent = env.possible_agents[0]
    snapshot = (env.pos.copy(), env.vel.copy(), env.time)
    o = obs[agent].copy()
    # a layout equal to the env's but built from plain numbers: nothing of the env travels
    L = env.layout
    layout = ObservationLayout(num_waypoints=L.num_waypoints, num_rays=L.num_rays,
                               max_peers=L.max_peers, ray_angles=tuple(L.ray_angles),
                               lidar_range=L.lidar_range)
    planner = QPPlanner(agent, layout, PlannerConfig.best(), dt=env.config.dt)
    reference = QPPlanner(agent, env.layout, PlannerConfig.best(), dt=env.config.dt)
    for p in (planner, reference):
        p.reset(0)
    a1 = planner.act(o)
    a2 = reference.act(obs[agent])
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(o, obs[agent])  # the observation is not modified
    assert np.array_equal(env.pos, snapshot[0]) and np.array_equal(env.vel, snapshot[1])
    assert env.time == snapshot[2]
    # and with no env at all
    lone = QPPlanner("robot_0", standalone_layout(), PlannerConfig.paper())
    action = lone.act(make_obs(lone.layout))
    assert action.shape == (2,) and action.dtype == np.float32
    # goal straight ahead (+x), at rest with the measured acceleration 0 pinned: a gentle push
    assert action[0] > 0.0 and abs(action[1]) < 1e-3 * action[0]


def test_make_policies_one_planner_per_agent() -> None:
    env = mrenv.parallel_env("intersection", num_robots=3)
    pols = make_policies(env, PlannerConfig.paper())
    assert sorted(pols) == sorted(env.possible_agents)
    assert all(isinstance(p, QPPlanner) and p.dt == env.config.dt for p in pols.values())
    assert len({id(p) for p in pols.values()}) == 3


# --- last plan --------------------------------------------------------------------------------


@pytest.mark.parametrize("cfg_name", ["paper", "best"])
def test_last_plan_contents(cfg_name: str) -> None:
    cfg = getattr(PlannerConfig, cfg_name)()
    layout = standalone_layout()
    planner = QPPlanner("robot_0", layout, cfg)
    assert planner.last_plan is None
    pos = np.array([0.5, -0.3])
    # a peer ahead-left and an obstacle wall 2 m ahead on the lidar
    angles = np.asarray(layout.ray_angles)
    lidar = np.full(NUM_RAYS, RANGE)
    front = np.abs(angles) < 0.4
    lidar[front] = 2.0 / np.cos(angles[front])
    obs = make_obs(layout, pos=pos, vel=(0.5, 0.0), goal=(-6.0, 3.0), peers=[(2.0, 2.0, 0, 0)],
                   lidar=lidar)
    planner.act(obs)
    plan = planner.last_plan
    S = cfg.trajectory.num_samples
    assert plan is not None
    assert plan.times.shape == (S + 1,) and plan.times[0] == 0.0
    np.testing.assert_allclose(np.diff(plan.times), cfg.trajectory.tau)
    assert plan.positions.shape == (S + 1, 2)
    np.testing.assert_allclose(plan.positions[0], pos, atol=1e-6)
    A, b = plan.polytopes
    obstacle_faces = cfg.perception.max_circles if cfg.regions.obstacle_hyperplanes else 0
    F = layout.max_peers + obstacle_faces + 4
    assert A.shape == (S, F, 2) and b.shape == (S, F)
    # circles (x, y, r), with `piece_shape='capsule'` also their capsules (ax, ay, bx, by, t)
    columns = 8 if cfg.perception.piece_shape == "capsule" else 3
    assert plan.circles.ndim == 2 and plan.circles.shape[1] == columns
    assert len(plan.circles) >= 1
    assert np.all(plan.circles[:, 0] > pos[0] + 1.0)  # the wall is ahead
    st = plan.stats
    assert st.status == "solved" and st.fallback == "none"
    assert st.iterations >= 0 and st.solve_time_s > 0.0
    assert st.total_time_s >= st.solve_time_s
    assert st.num_peers == 1 and st.num_circles == len(plan.circles)
    assert np.isfinite(st.primal_residual)
    assert in_regions(plan)


def test_trajectory_respects_a_peer_in_the_way() -> None:
    """A peer sitting on the straight line to the goal: every sample stays on our side of it."""
    layout = standalone_layout()
    planner = QPPlanner("robot_0", layout, PlannerConfig.paper())
    obs = make_obs(layout, vel=(1.5, 0.0), goal=(6.0, 0.0), peers=[(2.0, 0.05, 0, 0)])
    planner.act(obs)
    plan = planner.last_plan
    assert plan.stats.status == "solved"
    assert in_regions(plan)
    gap = np.hypot(*(plan.positions[1:] - [2.0, 0.05]).T)
    assert gap.min() >= 0.66 - 1e-4  # both radii (0.33 each); margin subtracted in the plane


def test_overlay_is_an_mrenv_overlay() -> None:
    planner = QPPlanner("robot_0", standalone_layout(), PlannerConfig.best())
    assert isinstance(planner.overlay(), Overlay)  # before any plan: empty
    planner.act(make_obs(planner.layout, peers=[(2.0, 1.0, 0, 0)]))
    ov = planner.overlay()
    assert isinstance(ov, Overlay)
    np.testing.assert_array_equal(ov.trajectory, planner.last_plan.positions)
    assert len(ov.polygons) == 1 and ov.polygons[0].shape[1] == 2
    assert ov.label == "none"


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # overflow on purpose
@pytest.mark.parametrize("seed", range(6))
def test_act_is_finite_on_garbage(seed: int) -> None:
    """Finite but meaningless observations (huge, negative, zero limits): never NaN."""
    layout = standalone_layout()
    rng = np.random.default_rng(seed)
    for cfg in (PlannerConfig.paper(), PlannerConfig.best()):
        planner = QPPlanner("robot_0", layout, cfg)
        for k in range(4):
            obs = (rng.normal(size=layout.size) * 10.0 ** rng.integers(-2, 4)).astype(np.float32)
            f = layout.unpack(obs)
            if k == 1:
                f["limits"][:] = 0.0  # zero speed and acceleration limits
            if k == 2:
                f["peers"][:, 0] = 1.0
                f["peers"][:, 1:3] = f["position"]  # every peer on top of us
            if k == 3:
                f["lidar"][:] = 0.0
            action = planner.act(obs)
            assert action.shape == (2,)
            assert np.isfinite(action).all()
            assert np.all(np.abs(action) <= 1.0 + 1e-6)


# --- fallback ladder ----------------------------------------------------------------------------


def test_fallback_previous_then_brake(monkeypatch: pytest.MonkeyPatch) -> None:
    """QP infeasible: the previous plan while within hold_time, then (relaxed failing too) brake."""
    cfg = PlannerConfig.paper()
    layout = standalone_layout()
    planner = QPPlanner("robot_0", layout, cfg)
    v = np.array([1.0, 0.5])
    planner.act(make_obs(layout, vel=v))
    assert planner.last_plan.stats.fallback == "none"
    first = planner.last_plan
    fake = ScriptedSolve(planner.solver.backend.solve, ["infeasible"])
    monkeypatch.setattr(planner.solver.backend, "solve", fake)
    # observation times are float32: keep clear of the hold_time boundary itself
    for k in range(1, int(round(cfg.fallback.hold_time / 0.04))):
        t = 0.04 * k
        p = first.positions[0] + v * t
        planner.act(make_obs(layout, time=t, pos=p, vel=v))
        st = planner.last_plan.stats
        assert (st.status, st.fallback) == ("infeasible", "previous")
        # following the previous plan: the reference is that plan, shifted to now
        np.testing.assert_allclose(
            planner.last_plan.positions[0], planner.basis.evaluate(first.coeffs, [t])[0],
            atol=1e-6)
    calls = fake.calls
    action = planner.act(make_obs(layout, time=cfg.fallback.hold_time + 0.05, pos=(0.5, 0.25),
                                  vel=v))
    st = planner.last_plan.stats
    assert st.fallback == "brake"
    assert fake.calls == calls + 2  # the QP and the relaxed QP
    assert np.isfinite(action).all() and float(action @ v) < 0.0
    np.testing.assert_allclose(action / np.linalg.norm(action), -v / np.linalg.norm(v), atol=1e-6)


def test_fallback_relaxed_when_only_the_relaxed_qp_solves(
        monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = PlannerConfig.paper()
    layout = standalone_layout()
    planner = QPPlanner("robot_0", layout, cfg)
    seen = []
    real = planner.solver.backend.solve

    def solve(H, g, C, l, u, *rest, **limits):
        seen.append((u - l) / 2)  # limit rows: l = -bound - offset, u = bound - offset
        if len(seen) % 2 == 1:
            return infeasible()
        return real(H, g, C, l, u, *rest, **limits)

    monkeypatch.setattr(planner.solver.backend, "solve", solve)
    planner.act(make_obs(layout, vel=(1.0, 0.0)))  # no previous plan yet: straight to relaxed
    st = planner.last_plan.stats
    assert (st.status, st.fallback) == ("solved", "relaxed")
    # the relaxed QP has the derivative limits scaled by relax_factor, the rest unchanged
    lim = planner.builder.limits.num_rows
    np.testing.assert_allclose(seen[1][-lim:], cfg.fallback.relax_factor * seen[0][-lim:])
    np.testing.assert_array_equal(seen[1][:-lim], seen[0][:-lim])  # regions: inf, unchanged
    relaxed = planner.last_plan
    # a relaxed solution counts as a solve: the next failure falls back to it first
    monkeypatch.setattr(planner.solver.backend, "solve", lambda *a, **k: infeasible())
    planner.act(make_obs(layout, time=0.04, pos=(0.04, 0.0), vel=(1.0, 0.0)))
    assert planner.last_plan.stats.fallback == "previous"
    np.testing.assert_allclose(planner.last_plan.positions[0],
                               planner.basis.evaluate(relaxed.coeffs, [0.04])[0], atol=1e-6)


@pytest.mark.parametrize("check_previous", [False, True])
def test_check_previous_only_while_inside_regions(
        monkeypatch: pytest.MonkeyPatch, check_previous: bool) -> None:
    """A peer appears on the previous plan: with check_previous that plan is no fallback.

    Buffered regions (best()): they are built around the current position, so the previous
    plan can leave them (supporting regions are built around the previous plan itself)."""
    cfg = PlannerConfig.best().replace(fallback={"check_previous": check_previous})
    layout = standalone_layout()
    planner = QPPlanner("robot_0", layout, cfg)
    planner.act(make_obs(layout, vel=(1.0, 0.0)))
    monkeypatch.setattr(planner.solver.backend, "solve",
                        ScriptedSolve(planner.solver.backend.solve, ["infeasible"]))
    # no peer: the previous plan is inside the regions either way
    planner.act(make_obs(layout, time=0.04, pos=(0.04, 0.0), vel=(1.0, 0.0)))
    assert planner.last_plan.stats.fallback == "previous"
    # a peer right on the previous plan, 1.2 m ahead
    planner.act(make_obs(layout, time=0.08, pos=(0.08, 0.0), vel=(1.0, 0.0),
                         peers=[(1.3, 0.0, 0.0, 0.0)]))
    t_last, last = planner.last_accepted
    prev = planner.basis.shift(last, 0.08 - t_last)
    assert not planner.ladder.inside(prev, planner.regions.build(
        decode(make_obs(layout, time=0.08, pos=(0.08, 0.0), vel=(1.0, 0.0),
                        peers=[(1.3, 0.0, 0.0, 0.0)]), layout), np.zeros((0, 3)), prev))
    expected = "brake" if check_previous else "previous"
    assert planner.last_plan.stats.fallback == expected


def test_diff_drive_brake_commands_zero() -> None:
    layout = standalone_layout()
    planner = QPPlanner("robot_0", layout, PlannerConfig.paper())
    planner.solver.backend.solve = lambda *a, **k: infeasible()
    obs = make_obs(layout, vel=(0.2, 0.0))
    layout.unpack(obs)["limits"][:] = (1.0, 0.22, 2.5, 2.84)
    action = planner.act(obs)
    assert planner.last_plan.stats.fallback == "brake"
    np.testing.assert_array_equal(action, [0.0, 0.0])


# --- backends and bases -------------------------------------------------------------------------


@pytest.mark.parametrize("backend", ["proxsuite", "daqp"])
@pytest.mark.parametrize("basis", ["polynomial", "bezier"])
def test_backends_and_bases_plan_feasibly(backend: str, basis: str) -> None:
    # no deadline: every cycle must solve, also on a loaded machine
    cfg = PlannerConfig.paper().replace(solver={"backend": backend},
                                        trajectory={"basis": basis},
                                        deadline={"budget": math.inf})
    layout = standalone_layout()
    planner = QPPlanner("robot_0", layout, cfg)
    assert planner.solver.backend.name == backend
    p = np.array([0.0, 0.0])
    v = np.array([0.5, 0.0])
    for k in range(5):  # a few cycles: warm starts and shifted previous plans
        planner.act(make_obs(layout, time=0.04 * k, pos=p, vel=v, goal=(5.0, 1.0),
                             peers=[(2.5, -0.2, -0.3, 0.0)]))
        plan = planner.last_plan
        assert (plan.stats.status, plan.stats.fallback) == ("solved", "none"), (k, plan.stats)
        np.testing.assert_allclose(plan.positions[0], p, atol=1e-6)
        assert in_regions(plan)
        speed = np.hypot(*planner.basis.evaluate(plan.coeffs, planner.ts, 1).T)
        assert speed.max() <= math.sqrt(2) * FIREFLY_LIMITS[1] + 1e-5  # box limit
        p = planner.basis.evaluate(plan.coeffs, [0.04])[0]
        v = planner.basis.evaluate(plan.coeffs, [0.04], 1)[0]
    assert plan.positions[-1, 0] > 1.0  # it heads for the goal


@pytest.mark.parametrize("mode", ["supporting", "buffered"])
def test_bezier_plans_stay_in_their_regions_between_samples(mode: str) -> None:
    """Safety on the control points: the plan evaluated every 5 ms stays inside the polytope
    of its segment (a sampled polynomial may leave it between samples)."""
    cfg = PlannerConfig.best().replace(trajectory={"basis": "bezier"}, regions={"mode": mode})
    layout = standalone_layout()
    planner = QPPlanner("robot_0", layout, cfg)
    planner.act(make_obs(layout, vel=(0.5, 0.0), goal=(6.0, 0.0),
                         peers=[(3.0, 0.4, -0.5, 0.0), (2.0, -1.5, 0.0, 0.4)]))
    plan = planner.last_plan
    assert plan.stats.fallback == "none"
    A, b = plan.polytopes
    fine = np.arange(0.005, cfg.trajectory.horizon, 0.005)
    seg = np.minimum(np.searchsorted(planner.ts, fine - 1e-9), len(planner.ts) - 1)
    pts = planner.basis.evaluate(plan.coeffs, fine)
    assert np.all(np.einsum("sfa,sa->sf", A[seg], pts) <= b[seg] + 1e-6)
    # one polytope per segment, the same at each of its samples
    segment = np.minimum((planner.ts - 1e-9) // planner.basis.segment_duration,
                         cfg.trajectory.bezier_segments - 1)
    for j in range(cfg.trajectory.bezier_segments):
        same = segment == j
        assert np.all(A[same] == A[same][0]) and np.all(b[same] == b[same][0])


def test_backends_agree() -> None:
    layout = standalone_layout()
    obs = make_obs(layout, vel=(0.5, 0.2), goal=(5.0, 1.0), peers=[(2.5, -0.2, -0.3, 0.0)])
    plans = []
    for backend in ("proxsuite", "daqp"):
        cfg = PlannerConfig.paper().replace(solver={"backend": backend})
        planner = QPPlanner("robot_0", layout, cfg)
        planner.act(obs)
        plans.append(planner.last_plan.positions)
    np.testing.assert_allclose(plans[0], plans[1], atol=1e-3)


# --- config -------------------------------------------------------------------------------------


def test_config_from_dict_rejects_unknown_keys_and_bad_values() -> None:
    cfg = PlannerConfig.from_dict({"trajectory": {"horizon": 2.0}, "solver": {"backend": "daqp"}})
    assert cfg.trajectory.horizon == 2.0 and cfg.solver.backend == "daqp"
    with pytest.raises(ConfigError, match="horizn"):
        PlannerConfig.from_dict({"trajectory": {"horizn": 2.0}})
    with pytest.raises(ConfigError, match="'horizon'.*section 'trajectory'"):
        PlannerConfig.from_dict({"horizon": 2.0})  # a flat key names its section
    bad = [
        ("trajectory", {"horizon": 0.0}), ("trajectory", {"horizon": math.inf}),
        ("trajectory", {"tau": -0.1}), ("trajectory", {"tau": 5.0}),
        ("trajectory", {"n": 1}), ("trajectory", {"n": 2.5}),
        ("trajectory", {"basis": "spline"}), ("solver", {"backend": "osqp"}),
        ("regions", {"mode": "voronoi"}), ("trajectory", {"limit_norm": "ball"}),
        ("waypoints", {"mode": "hard"}), ("regions", {"prediction": "kalman"}),
        ("trajectory", {"initial_acceleration": "zero"}), ("costs", {"q_final": -1.0}),
        ("trajectory", {"diff_drive_initial_acceleration": "pinned"}),
        ("fallback", {"hold_time": math.nan}), ("perception", {"max_circles": -1}),
        ("trajectory", {"bezier_segments": 0}), ("fallback", {"relax_factor": 0.0}),
        ("tracking", {"kp": -1.0}), ("deadlock", {"rule": "left_hand"}),
        ("tracking", {"diff_drive": "pure_pursuit"}),
        ("perception", {"wall_end_memory": -1.0}), ("perception", {"max_wall_ends": 2.5}),
    ]
    for section, data in bad:
        key = next(iter(data))
        with pytest.raises(ConfigError, match=key):
            PlannerConfig.from_dict({section: data})
        with pytest.raises(ConfigError, match=key):
            PlannerConfig().replace(**{section: data})
    with pytest.raises(ConfigError, match="unknown section"):
        PlannerConfig().replace(trajectroy={"n": 3})
    with pytest.raises(ConfigError, match="mpc_horizon"):  # a check across sections
        PlannerConfig().replace(trajectory={"horizon": 1.0})


def test_config_round_trips_and_presets() -> None:
    for name in ("best", "paper"):
        cfg = PlannerConfig.preset(name)
        assert PlannerConfig.from_dict(cfg.to_dict()) == cfg
    assert PlannerConfig() == PlannerConfig.best() == PlannerConfig.preset("best")
    assert PlannerConfig.paper() == PlannerConfig.preset("paper")
    with pytest.raises(ConfigError, match="'fast'.*allowed"):
        PlannerConfig.preset("fast")
    cfg = PlannerConfig().replace(solver={"row_selection": False})
    assert not cfg.solver.row_selection and cfg.solver.backend == "daqp"  # merged, not reset
    assert cfg.regions == PlannerConfig().regions


def test_paper_and_best_differ_in_the_documented_fields() -> None:
    paper, best = PlannerConfig.paper().to_dict(), PlannerConfig.best().to_dict()
    diff = {(s, k) for s in paper for k in paper[s] if paper[s][k] != best[s][k]}
    assert diff == {("regions", "mode"), ("perception", "split_jump"),
                    ("perception", "max_cluster_length"), ("regions", "obstacle_hyperplanes"),
                    ("trajectory", "limit_norm"), ("waypoints", "mode"),
                    ("fallback", "check_previous"), ("deadlock", "rule"),
                    ("trajectory", "initial_acceleration"),
                    ("trajectory", "diff_drive_initial_acceleration"), ("solver", "backend"),
                    ("solver", "row_selection"), ("waypoints", "target"),
                    ("regions", "obstacle_normals"), ("regions", "overlap_margin"),
                    ("perception", "memory"), ("perception", "bridge_rays"),
                    ("perception", "lost_peers"), ("perception", "wall_end_memory"),
                    ("guidance", "mode"), ("waypoints", "keep_right"),
                    ("perception", "piece_shape"), ("deadlock", "give_way")}
    paper_cfg = PlannerConfig.paper()
    # the paper's numbers and method (paper() docstring)
    traj = paper_cfg.trajectory
    assert (traj.horizon, traj.tau, paper_cfg.costs.obstacle_threshold) == (3.0, 0.1, 0.75)
    assert traj.basis == "polynomial" and paper["regions"]["mode"] == "supporting"
    assert traj.limit_norm == "box" and paper["waypoints"]["mode"] == "equality"
    assert paper["perception"]["split_jump"] >= 1e6 and paper["deadlock"]["rule"] == "none"
    assert traj.degree == 5 and traj.num_samples == 30
    # ours (best() docstring)
    assert best["regions"] == {**paper["regions"], "mode": "buffered",
                               "obstacle_hyperplanes": True, "obstacle_normals": "path",
                               "overlap_margin": 0.0}
    assert paper["waypoints"]["target"] == "beyond_horizon"
    assert best["waypoints"]["target"] == "timed_path"
    assert best["solver"]["backend"] == "daqp" and best["solver"]["row_selection"]
    assert best["perception"]["split_jump"] == 0.3
    assert best["perception"]["max_cluster_length"] == 0.6


def ray_circle_ranges(angles: np.ndarray, origin, center, radius: float) -> np.ndarray:
    """Exact lidar ranges from `origin` (heading 0) to one circle; RANGE where a ray misses."""
    d = np.column_stack((np.cos(angles), np.sin(angles)))
    oc = np.asarray(origin, float) - center
    bq = d @ oc
    disc = bq**2 - (oc @ oc - radius**2)
    t = -bq - np.sqrt(np.maximum(disc, 0.0))
    return np.where((disc > 0) & (t > 0) & (t < RANGE), t, RANGE)


def test_an_old_scan_is_placed_from_the_pose_at_scan_time() -> None:
    """Lidar slower than planning: the circles come from where the robot was at scan time
    (back-extrapolated over `lidar_age` with its velocity and yaw rate), so they match a fresh
    scan planned from that pose and not the ones placed from the current pose."""
    layout = standalone_layout()
    angles = np.asarray(layout.ray_angles)
    center, radius = np.array([2.5, 0.8]), 0.4
    lidar = ray_circle_ranges(angles, np.zeros(2), center, radius)
    vel, omega, age = np.array([1.5, 0.0]), 0.5, 0.2

    def circles(pos, heading, lidar_age):
        obs = make_obs(layout, pos=pos, vel=vel, heading=heading, lidar=lidar)
        o = layout.unpack(obs)
        o["lidar_age"][:] = lidar_age
        o["omega"][:] = omega
        planner = QPPlanner("robot_0", layout, PlannerConfig.best())
        planner.act(layout.pack(o))
        return planner.last_plan.circles

    fresh = circles(np.zeros(2), 0.0, 0.0)
    old = circles(vel * age, omega * age, age)
    assert len(fresh) >= 1
    np.testing.assert_allclose(old, fresh, atol=1e-5)  # float32 observation
    naive = circles(vel * age, omega * age, 0.0)  # the same scan placed from the pose now
    assert np.abs(naive[:, :2] - fresh[:, :2]).max() > 0.2


def stuck(layout: ObservationLayout, now: float, vel=(0.0, 0.0)):
    return decode(make_obs(layout, time=now, vel=vel), layout)


def test_right_hand_rule_after_deadlock_time() -> None:
    """A robot standing still for `deadlock.time` with its target far aims `deadlock.angle` to
    the right of it for `deadlock.time`, then straight again; a moving one never turns."""
    cfg = PlannerConfig.best().deadlock
    layout = standalone_layout()
    rule, target, none = RightHandRule(cfg), Target(np.array([4.0, 0.0]), False, ()), \
        np.zeros((0, 3))
    aims = {k: rule.aim(stuck(layout, 0.04 * k), target, none).point for k in range(60)}
    start = int(np.ceil(cfg.time / 0.04 - 1e-9))
    for k in range(start):
        np.testing.assert_allclose(aims[k], target.point)
    a = -cfg.angle  # clockwise = to the right
    right = 4.0 * np.array([math.cos(a), math.sin(a)])
    np.testing.assert_allclose(aims[start], right, atol=1e-6)  # float32 observation
    np.testing.assert_allclose(aims[start + 20], right, atol=1e-6)  # held for deadlock.time
    fresh = RightHandRule(cfg)
    for k in range(100):
        aim = fresh.aim(stuck(layout, 0.04 * k, vel=(1.0, 0.0)), target, none)
        np.testing.assert_allclose(aim.point, target.point)
    off = make_deadlock_rule(PlannerConfig.paper().deadlock)
    assert off.aim(stuck(layout, 100.0), target, none) is target


def test_on_schedule_reads_the_next_waypoints_distance_and_time_left() -> None:
    """Reachable by its stamp at the given speed: 2 m with 5 s left needs 0.4 m/s."""
    layout = standalone_layout()

    def wps(goal_time: float, goal=(2.0, 0.0)):
        return decode(make_obs(layout, goal=goal, goal_time=goal_time), layout).waypoints

    assert on_schedule(wps(5.0), np.zeros(2), 0.5)
    assert not on_schedule(wps(5.0), np.zeros(2), 0.4)  # exactly 0.4 m/s needed: not below
    assert not on_schedule(wps(1.0), np.zeros(2), 1.0)  # needs 2 m/s
    assert not on_schedule(wps(-1.0), np.zeros(2), 100.0)  # overdue
    assert on_schedule(wps(1.0), np.array([1.9, 0.0]), 1.0)  # 0.1 m from it
    none = wps(5.0)
    none = type(none)(none.points, none.time_left, np.zeros_like(none.valid))
    assert not on_schedule(none, np.zeros(2), 100.0)


def test_a_robot_on_schedule_waits_instead_of_escaping() -> None:
    """Still, its target far, but able to reach its next waypoint by the stamp at
    `waiting_speed` times its top speed: it waits (a queue), and escapes `deadlock.time` after
    that is no longer so; with `waiting_speed=0` it escapes after `deadlock.time` as before."""
    cfg = PlannerConfig.best().deadlock
    layout = standalone_layout()  # a Firefly: 2 m/s, so 1 m/s at waiting_speed 0.5
    target, none = Target(np.array([4.0, 0.0]), False, ()), np.zeros((0, 3))
    dt, due = 0.04, 10.0  # the goal 6 m away is due at 10 s: 1 m/s is needed from 4 s on
    wait = int(np.ceil(cfg.time / dt - 1e-9))

    def first_escape(config) -> int:
        rule = RightHandRule(config)
        for k in range(300):
            ego = decode(make_obs(layout, time=k * dt, goal_time=due - k * dt), layout)
            if not np.allclose(rule.aim(ego, target, none).point, target.point):
                return k
        return -1

    assert abs(first_escape(cfg) - (round(4.0 / dt) + wait)) <= 1  # float32 stamps
    eager = PlannerConfig.best().replace(deadlock={"waiting_speed": 0.0}).deadlock
    assert first_escape(eager) == wait


@pytest.mark.parametrize("wall_aware", [True, False])
def test_right_hand_rule_turns_left_when_a_wall_is_on_the_right(wall_aware: bool) -> None:
    """A lidar circle next to the right-turned aim (1 m ahead) makes the stuck robot turn
    left instead, unless `wall_aware` is off; a circle on the left changes nothing."""
    cfg = PlannerConfig.best().replace(deadlock={"wall_aware": wall_aware}).deadlock
    layout = standalone_layout()
    target = Target(np.array([4.0, 0.0]), False, ())
    a = cfg.angle
    right_pt = np.array([math.cos(-a), math.sin(-a)])  # 1 m along the right-turned aim
    for circle, side in ((np.array([[*(1.3 * right_pt), 0.2]]), 1.0 if wall_aware else -1.0),
                         (np.array([[1.3 * right_pt[0], -1.3 * right_pt[1], 0.2]]), -1.0)):
        rule = RightHandRule(cfg)
        k = int(np.ceil(cfg.time / 0.04 - 1e-9))
        for i in range(k + 1):
            aim = rule.aim(stuck(layout, 0.04 * i), target, circle).point
        expect = 4.0 * np.array([math.cos(side * a), math.sin(side * a)])
        np.testing.assert_allclose(aim, expect, atol=1e-6)


def test_the_rule_advances_once_per_cycle() -> None:
    """The deadlock state moves only in `act` (building the QP again must not change it)."""
    layout = standalone_layout()
    planner = QPPlanner("robot_0", layout, PlannerConfig.best().replace(deadlock={"time": 0.2}))
    for k in range(8):  # the goal due in 1 s: late, so stuck rather than waiting
        planner.act(make_obs(layout, time=0.04 * k, goal=(4.0, 0.0), goal_time=1.0))
    assert planner.deadlock.escaping
    until = planner.deadlock.escape_until
    ego = decode(make_obs(layout, time=0.32, goal=(4.0, 0.0), goal_time=1.0), layout)
    planner.builder.build(ego, Target(np.array([4.0, 0.0]), False, ()), np.zeros((0, 3)),
                          planner.regions.build(ego, np.zeros((0, 3)), None), None, None)
    assert planner.deadlock.escape_until == until


# --- the initial state -------------------------------------------------------------------------


def test_best_pins_no_initial_acceleration_for_a_holonomic_robot() -> None:
    """At rest with its goal 6 m ahead, a holonomic robot's first plan starts accelerating at
    once (no acceleration pinned, `initial_acceleration='free'`); with `'plan'` it starts from
    the measured 0 (no previous plan yet) and its next plan from that plan's acceleration."""
    layout = standalone_layout()
    free = QPPlanner("robot_0", layout)
    free.act(make_obs(layout, goal_time=3.0))
    a0 = free.basis.evaluate(free.last_plan.coeffs, [0.0], 2)[0]
    assert a0[0] > 0.5 and abs(a0[1]) < 1e-6
    pinned = QPPlanner("robot_0", layout, PlannerConfig().replace(
        trajectory={"initial_acceleration": "plan"}))
    pinned.act(make_obs(layout, goal_time=3.0))
    first = pinned.last_plan.coeffs
    np.testing.assert_allclose(pinned.basis.evaluate(first, [0.0], 2)[0], 0.0, atol=1e-9)
    pinned.act(make_obs(layout, time=0.04, goal_time=3.0))
    np.testing.assert_allclose(pinned.basis.evaluate(pinned.last_plan.coeffs, [0.0], 2)[0],
                               pinned.basis.evaluate(first, [0.04], 2)[0], atol=1e-9)


def test_a_differential_drive_plans_with_its_own_initial_state() -> None:
    """A differential drive's QP pins the previous plan's acceleration (`best`'s
    `diff_drive_initial_acceleration='plan'`): 6 equality rows against the holonomic QP's 4
    (position and velocity); with the same setting for both, one QP serves both."""
    layout = standalone_layout()
    planner = QPPlanner("robot_0", layout)
    assert [planner.stacks[k].builder.A_eq.shape[0] for k in (False, True)] == [4, 6]
    same = QPPlanner("robot_0", layout, PlannerConfig().replace(
        trajectory={"diff_drive_initial_acceleration": "free"}))
    assert same.stacks[True] is same.stacks[False]
    obs = layout.unpack(make_obs(layout, goal_time=3.0))
    obs["limits"][:] = (1.0, 0.22, 2.5, 2.84)  # a Turtlebot3 Burger
    planner.act(layout.pack(obs))
    np.testing.assert_allclose(planner.basis.evaluate(planner.last_plan.coeffs, [0.0], 2)[0],
                               0.0, atol=1e-9)


def test_the_continuity_weight_pulls_the_initial_acceleration_to_the_previous_plans() -> None:
    """`costs.q_acc_continuity` on a free initial acceleration: the goal turns from +x to +y
    between two cycles. Unweighted, the second plan's acceleration jumps toward +y; weighted
    heavily it starts where the first plan's was (as if pinned); on a pinned acceleration the
    weight changes nothing."""
    layout = standalone_layout()

    def two_cycles(cfg: PlannerConfig) -> tuple[np.ndarray, np.ndarray]:
        pol = QPPlanner("robot_0", layout, cfg)
        pol.act(make_obs(layout, goal_time=3.0))
        first = pol.last_plan.coeffs
        pol.act(make_obs(layout, time=0.04, goal=(0.0, 6.0), goal_time=3.0))
        return (pol.basis.evaluate(pol.last_plan.coeffs, [0.0], 2)[0],
                pol.basis.evaluate(first, [0.04], 2)[0])

    a0, before = two_cycles(PlannerConfig())
    assert np.linalg.norm(a0 - before) > 0.5 and a0[1] > 0.5
    a0, before = two_cycles(PlannerConfig().replace(costs={"q_acc_continuity": 1e4}))
    np.testing.assert_allclose(a0, before, atol=0.05)
    pinned = PlannerConfig().replace(trajectory={"initial_acceleration": "plan"})
    np.testing.assert_array_equal(
        two_cycles(pinned)[0],
        two_cycles(pinned.replace(costs={"q_acc_continuity": 10.0}))[0])
    with pytest.raises(ConfigError, match="q_acc_continuity"):
        PlannerConfig().replace(costs={"q_acc_continuity": -1.0})


# --- the timed path ------------------------------------------------------------------------------


def ego_with_waypoints(layout: ObservationLayout, rows, pos=(0.0, 0.0)):
    """Decoded observation of a robot at `pos` (top speed 2 m/s) with waypoint rows
    (x, y, time_left)."""
    o = layout.unpack(make_obs(layout, pos=pos))
    o["waypoints"][:] = 0.0
    for i, (x, y, t) in enumerate(rows):
        o["waypoints"][i] = (x, y, t, 1.0)
    return decode(layout.pack(o), layout)


def test_timed_path_keeps_the_schedule_and_catches_up() -> None:
    """catch_up 0.5 of 2 m/s = 1 m/s. On time: the waypoints keep their stamps and the target is
    where the path is at the horizon's end (3 s). Late: each waypoint as soon as reachable."""
    layout = standalone_layout()
    rule = TimedPath(horizon=3.0, catch_up=0.5)
    on_time = rule(ego_with_waypoints(layout, [(1.0, 0.0, 2.0), (1.0, 2.0, 4.0)]))
    assert [t for _, t in on_time.inside] == [2.0]
    np.testing.assert_allclose(on_time.point, [1.0, 1.0], atol=1e-6)  # halfway, at t = 3 s
    assert not on_time.stop
    late = rule(ego_with_waypoints(layout, [(1.0, 0.0, -5.0), (1.0, 1.0, -3.0),
                                            (3.0, 1.0, -1.0)]))
    np.testing.assert_allclose([t for _, t in late.inside], [1.0, 2.0], atol=1e-6)
    np.testing.assert_allclose(late.point, [2.0, 1.0], atol=1e-6)  # 1 m/s along the path
    goal = rule(ego_with_waypoints(layout, [(1.0, 0.0, 0.5)]))  # the goal (the rest invalid)
    assert goal.stop and len(goal.inside) == 1
    np.testing.assert_allclose(goal.inside[0][1], 1.0, atol=1e-6)  # 1 m at 1 m/s


def test_timed_path_stops_where_it_turns_back() -> None:
    """A waypoint passed by: the path back to it and on turns around, so the target is that
    waypoint and the plan comes to rest there (aiming beyond pulls both ways)."""
    layout = standalone_layout()
    t = TimedPath(horizon=3.0, catch_up=0.8)(
        ego_with_waypoints(layout, [(0.0, 1.0, -2.0), (0.0, 3.0, 1.0)], pos=(0.0, 1.6)))
    np.testing.assert_allclose(t.point, [0.0, 1.0], atol=1e-6)
    assert t.stop and len(t.inside) == 1


def test_a_lone_robot_keeps_its_schedule() -> None:
    """Known answer: alone at the intersection (waypoints stamped at half its top speed, lanes
    beside the walls) the best preset reaches every waypoint on time (the old target rule and
    robot-centred wall planes made it seconds late: docs/decisions.md)."""
    for seed in (0, 1, 2):
        env = mrenv.parallel_env("intersection", num_robots=1)
        result = mrenv.rollout(env, make_policies(env), seed=seed)
        late = env.team_state().route_lateness(0)
        assert result.success_rate == 1.0 and np.all(late <= 0.5), (seed, late)


@pytest.mark.parametrize("margin", [0.0, 1e-3])
def test_overlapping_margins_let_the_robots_only_part(margin: float) -> None:
    """Two Fireflies 0.70 m apart, inside each other's safety margins (0.33 + 0.05 each): the
    buffered plane is moved back to the robot itself plus `overlap_margin`; with 0 it may not
    close in at all (a margin lets it creep that much closer every cycle)."""
    layout = standalone_layout()
    cfg = PlannerConfig().replace(regions={"overlap_margin": margin})
    planner = QPPlanner("robot_0", layout, cfg)
    ego = decode(make_obs(layout, peers=[(0.7, 0.0, 0.0, 0.0)]), layout)
    regions = planner.regions.build(ego, np.zeros((0, 3)), None)
    np.testing.assert_allclose(regions.A[0, 0], [1.0, 0.0])
    np.testing.assert_allclose(regions.b[:, 0], margin, atol=1e-12)


def test_obstacle_memory_keeps_what_the_scan_no_longer_shows() -> None:
    """A circle seen at t = 0 and missing from the next scans is kept for `memory` s, then
    dropped; a circle a peer now stands on is dropped at once."""
    layout = standalone_layout()
    angles = np.asarray(layout.ray_angles)
    seen = ray_circle_ranges(angles, np.zeros(2), np.array([1.0, 0.0]), 0.3)
    obstacles = QPPlanner("robot_0", layout, PlannerConfig()).obstacles
    assert obstacles.cfg.memory == 0.3

    def circles(time, lidar=None, peers=()):
        return obstacles(decode(make_obs(layout, time=time, lidar=lidar, peers=peers),
                                layout))[1]

    first = circles(0.0, seen)
    assert len(first) >= 1 and np.all(np.hypot(*(first[:, :2] - [1.0, 0.0]).T) < 0.3)
    np.testing.assert_allclose(circles(0.2), first)  # not seen, remembered
    assert len(circles(0.4)) == 0  # older than memory
    circles(1.0, seen)
    assert len(circles(1.04, peers=[(1.0, 0.0, 0.0, 0.0)])) == 0  # a peer is there now


def test_obstacle_memory_drops_a_circle_the_scan_sees_again() -> None:
    """A wall piece remembered from the last scan is dropped when a current return lies in it
    (the wall is seen again, cut into other pieces: rays dropped at random), and kept when no
    ray returns from it (a wall edge-on)."""
    layout = standalone_layout()
    angles = np.asarray(layout.ray_angles)
    obstacles = QPPlanner("robot_0", layout, PlannerConfig()).obstacles
    wall = ray_circle_ranges(angles, np.zeros(2), np.array([1.2, 0.0]), 0.5)  # a broad arc
    first = obstacles(decode(make_obs(layout, time=0.0, lidar=wall), layout))[1]
    assert len(first) >= 2
    # the next scan drops every other return: other pieces, each remembered one has a return
    dropped = wall.copy()
    hits = np.flatnonzero(wall < RANGE)
    dropped[hits[1::2]] = RANGE
    again = obstacles(decode(make_obs(layout, time=0.04, lidar=dropped), layout))[1]
    scan_only = QPPlanner("robot_0", layout, PlannerConfig().replace(
        perception={"memory": 0.0})).obstacles
    current = scan_only(decode(make_obs(layout, time=0.04, lidar=dropped), layout))[1]
    np.testing.assert_allclose(again, current[np.argsort(np.hypot(*current[:, :2].T)
                                                         - current[:, 2], kind="stable")])
    # a scan with no return from the wall keeps what was remembered
    obstacles.reset()
    obstacles(decode(make_obs(layout, time=0.0, lidar=wall), layout))
    kept = obstacles(decode(make_obs(layout, time=0.04), layout))[1]
    assert len(kept) == len(first)


@pytest.mark.parametrize("cfg_name", ["best", "paper", "bezier", "no_memory"])
def test_a_planner_leaves_no_reference_cycles(cfg_name: str) -> None:
    """Planners freed by reference counting alone: a user's loop that makes new ones per
    episode would otherwise grow until a late full collection (components hold no bound
    methods of their owners)."""
    import gc

    cfg = {"best": PlannerConfig(), "paper": PlannerConfig.paper(),
           "bezier": PlannerConfig().replace(trajectory={"basis": "bezier"}),
           "no_memory": PlannerConfig().replace(perception={"memory": 0.0})}[cfg_name]
    layout = standalone_layout()
    gc.collect()
    gc.disable()
    try:
        planner = QPPlanner("robot_0", layout, cfg)
        for k in range(3):
            planner.act(make_obs(layout, time=0.04 * k, peers=[(2.0, 0.5, 0.0, 0.0)]))
        burger = make_obs(layout)
        layout.unpack(burger)["limits"][:] = (1.0, 0.22, 2.5, 2.84)  # the diff-drive tracker
        planner.act(burger)
        del planner
        assert gc.collect() == 0
    finally:
        gc.enable()


def _peer_face(vel_ego, vel_peer, slide: str, pos_ego=(0.0, 0.0),
               pos_peer=(1.5, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Face 0 of the ego's regions with one peer (1.5 m ahead, +x, by default), as
    (A (S, 2), b (S,))."""
    layout = standalone_layout()
    planner = QPPlanner("robot_0", layout, PlannerConfig().replace(regions={"slide": slide}))
    ego = decode(make_obs(layout, pos=pos_ego, vel=vel_ego, peers=[(*pos_peer, *vel_peer)]),
                 layout)
    regions = planner.regions.build(ego, np.zeros((0, 3)), None)
    return regions.A[:, 0], regions.b[:, 0]


R_SUM = 0.33 + 0.33 + PlannerConfig().regions.safety_margin  # two Fireflies, inflated


def test_sliding_planes_follow_a_pair_that_moves_apart_and_stay_reciprocal() -> None:
    """A robot 1.5 m behind another that drives away (1 m/s against 1.2 m/s): the static cell
    stops it at today's midpoint; the sliding plane moves with the pair's mean speed, and the
    leader (seeing the follower behind it) builds the mirror plane with the same gap."""
    A0, b0 = _peer_face((1.0, 0.0), (1.2, 0.0), "none")
    A1, b1 = _peer_face((1.0, 0.0), (1.2, 0.0), "predicted")
    np.testing.assert_allclose(A0, [[1.0, 0.0]] * len(A0))
    np.testing.assert_allclose(b0, b0[0])  # static: one plane for every sample
    ts = QPPlanner("r", standalone_layout()).ts
    np.testing.assert_allclose(b1, b0[0] + 1.1 * ts, atol=1e-6)  # the midpoint moves at 1.1
    # the leader's own face, computed from its side: the mirror plane, the same gap r_sum
    layout = standalone_layout()
    leader = QPPlanner("robot_1", layout, PlannerConfig().replace(regions={"slide": "predicted"}))
    ego = decode(make_obs(layout, pos=(1.5, 0.0), vel=(1.2, 0.0),
                          peers=[(0.0, 0.0, 1.0, 0.0)]), layout)
    lead = leader.regions.build(ego, np.zeros((0, 3)), None)
    Al, bl = lead.A[:, 0], lead.b[:, 0]
    np.testing.assert_allclose(Al, -A1, atol=1e-9)
    np.testing.assert_allclose(-bl - b1, R_SUM, atol=1e-6)


@pytest.mark.parametrize("slide", ["predicted", "priority"])
def test_a_closing_pair_keeps_the_static_cell(slide: str) -> None:
    """Head-on at 1.5 m, closing at 1.5 m/s: the predictions would touch, so no plane slides."""
    A0, b0 = _peer_face((1.0, 0.0), (-0.5, 0.0), "none")
    A1, b1 = _peer_face((1.0, 0.0), (-0.5, 0.0), slide)
    np.testing.assert_array_equal(A0, A1)
    np.testing.assert_array_equal(b0, b1)


@pytest.mark.parametrize("slide", ["predicted", "priority"])
def test_predicted_planes_let_a_column_follow_at_its_speed(slide: str) -> None:
    """Two robots 1.5 m apart in a lane at 1 m/s (they do not part): the predicted plane moves
    with both, 1 m per second of the horizon."""
    A0, b0 = _peer_face((1.0, 0.0), (1.0, 0.0), "none")
    A1, b1 = _peer_face((1.0, 0.0), (1.0, 0.0), slide)
    ts = QPPlanner("r", standalone_layout()).ts
    np.testing.assert_allclose(A1, A0, atol=1e-12)
    np.testing.assert_allclose(b1, b0[0] + 1.0 * ts, atol=1e-6)


def test_planes_slide_less_as_the_peer_message_ages() -> None:
    """A column at 1 m/s: a fresh message slides the plane fully, one half SLIDE_MAX_AGE old
    half as far (from the peer extrapolated to now), one SLIDE_MAX_AGE old not at all: the two
    robots' predictions of each other then differ too much for the planes to stay reciprocal
    (measured: contacts under 0.5 s link latency, none with static cells)."""
    from planner.regions import BufferedRegions

    layout = standalone_layout()
    planner = QPPlanner("robot_0", layout, PlannerConfig())
    ts = planner.ts
    for fraction, slid in ((0.0, 1.0), (0.5, 0.5), (1.0, 0.0)):
        obs = make_obs(layout, vel=(1.0, 0.0), peers=[(1.5, 0.0, 1.0, 0.0)])
        layout.unpack(obs)["peers"][0, -1] = fraction * BufferedRegions.SLIDE_MAX_AGE
        ego = decode(obs, layout)
        regions = planner.regions.build(ego, np.zeros((0, 3)), None)
        b = regions.b[:, 0]
        static = b if regions.static is None else regions.static.b[:, 0]
        np.testing.assert_allclose(b, static[0] + slid * ts, atol=1e-6)


def test_predicted_planes_ramp_with_the_closest_predicted_gap() -> None:
    """A still ego and a peer that will pass it with a free gap `clear`: the peer's prediction
    slides the plane by w = clear / SLIDE_RAMP of its way (between the static plane, 0, and the
    full slide, 1)."""
    from planner.regions import BufferedRegions

    ramp = BufferedRegions.SLIDE_RAMP
    for clear in (0.25 * ramp, 0.75 * ramp):  # closest free gap of the two predictions
        d = R_SUM + clear  # the peer passes along x = d
        A0, b0 = _peer_face((0.0, 0.0), (0.0, 0.5), "none", pos_peer=(d, -1.0))
        A1, b1 = _peer_face((0.0, 0.0), (0.0, 0.5), "predicted", pos_peer=(d, -1.0))
        w = clear / ramp
        ts = QPPlanner("r", standalone_layout()).ts
        other = np.array([d, -1.0]) + (w * ts)[:, None] * np.array([0.0, 0.5])
        n = other / np.linalg.norm(other, axis=1)[:, None]
        np.testing.assert_allclose(A1, n, atol=1e-6)
        np.testing.assert_allclose(b1, 0.5 * np.einsum("sa,sa->s", n, other) - 0.5 * R_SUM,
                                   atol=1e-6)
        assert not np.allclose(b1, b0)


def test_priority_gives_way_to_the_robot_nearer_the_crossing() -> None:
    """The ego 1 m before a crossing, the peer 2 m before it, both at 1 m/s: their predictions
    would meet, so 'predicted' keeps the static cell; 'priority' slides the plane with the ego's
    prediction and holds the peer's, and the peer, planning from its side, builds the mirror
    plane (the same gap r_sum between them) with its own position inside at every sample."""
    ego, peer = ((-1.0, 0.0), (1.0, 0.0)), ((0.0, -2.0), (0.0, 1.0))
    A0, b0 = _peer_face(ego[1], peer[1], "none", pos_ego=ego[0], pos_peer=peer[0])
    Ap, bp = _peer_face(ego[1], peer[1], "predicted", pos_ego=ego[0], pos_peer=peer[0])
    np.testing.assert_array_equal(bp, b0)
    A1, b1 = _peer_face(ego[1], peer[1], "priority", pos_ego=ego[0], pos_peer=peer[0])
    ts = QPPlanner("r", standalone_layout()).ts
    own = np.array(ego[0]) + ts[:, None] * np.array(ego[1])
    diff = np.array(peer[0]) - own
    n = diff / np.linalg.norm(diff, axis=1)[:, None]
    np.testing.assert_allclose(A1, n, atol=1e-6)
    np.testing.assert_allclose(b1, np.einsum("sa,sa->s", n, 0.5 * (own + peer[0])) - 0.5 * R_SUM,
                               atol=1e-6)
    assert np.all(np.einsum("sa,sa->s", A1, own) <= b1 + 1e-9)  # the ego may go on
    A2, b2 = _peer_face(peer[1], ego[1], "priority", pos_ego=peer[0], pos_peer=ego[0])
    np.testing.assert_allclose(A2, -A1, atol=1e-6)
    np.testing.assert_allclose(-b2 - b1, R_SUM, atol=1e-6)
    assert np.all(A2 @ np.array(peer[0]) <= b2 + 1e-9)  # the peer may wait where it is


def test_static_rung_when_the_sliding_regions_are_infeasible(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The QP on the sliding planes fails: the ladder re-solves on the static cells (one more
    call) before the previous plan, and the plan keeps the regions it was solved in."""
    layout = standalone_layout()
    planner = QPPlanner("robot_0", layout, PlannerConfig())
    column = make_obs(layout, vel=(1.0, 0.0), peers=[(1.5, 0.0, 1.0, 0.0)])
    regions = planner.regions.build(decode(column, layout), np.zeros((0, 3)), None)
    assert regions.static is not None and not np.allclose(regions.b, regions.static.b)
    fake = ScriptedSolve(planner.solver.backend.solve, ["infeasible", "real"])
    monkeypatch.setattr(planner.solver.backend, "solve", fake)
    planner.act(column)
    st = planner.last_plan.stats
    assert (st.status, st.fallback) == ("solved", "static") and fake.calls == 2
    np.testing.assert_array_equal(planner.last_plan.polytopes[1], regions.static.b)
    assert in_regions(planner.last_plan)
    assert planner.last_accepted is not None  # a static solve is a solve
    # no sliding plane (no peer): no static rung, the ladder goes on as before
    still = make_obs(layout, time=0.04, pos=(0.04, 0.0), vel=(1.0, 0.0))
    assert planner.regions.build(decode(still, layout), np.zeros((0, 3)), None).static is None


def test_shared_waypoints_and_priorities_are_decoded() -> None:
    """`LinkConfig(share_waypoint=True)`: the planner reads each peer row's waypoint and
    priority and its own priority; distinct priorities give one order for every pair. Without
    it the fields are None."""
    env = mrenv.parallel_env("doorway", num_robots=4, link={"share_waypoint": True})
    obs, _ = env.reset(seed=0)
    targets = env.tasks.target()
    for i, agent in enumerate(env.possible_agents):
        ego = decode(obs[agent], env.layout)
        assert ego.priority == pytest.approx(targets[i, 2] + 1e-4 * i, abs=1e-5)
        present = ego.peers.present
        assert present.sum() == 3 and np.isinf(ego.peers.priorities[~present]).all()
        for k in np.flatnonzero(present):
            j = int(np.argmin(np.hypot(*(env.pos - ego.peers.positions[k]).T)))
            np.testing.assert_allclose(ego.peers.waypoints[k], targets[j, :2], atol=1e-6)
            assert ego.peers.priorities[k] == pytest.approx(targets[j, 2] + 1e-4 * j, abs=1e-5)
        assert len({ego.priority, *ego.peers.priorities[present].tolist()}) == 4
    plain = mrenv.parallel_env("doorway", num_robots=4)
    obs, _ = plain.reset(seed=0)
    ego = decode(obs["robot_0"], plain.layout)
    assert ego.priority is None and ego.peers.waypoints is None and ego.peers.priorities is None
