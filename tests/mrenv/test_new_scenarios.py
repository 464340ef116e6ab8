"""LSC-DR's 2D benchmarks as scenarios: forest_swap and maze (known answers)."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

import mrenv
from mrenv import ConfigError, ScenarioError
from mrenv.scenarios.forest_swap import BENCHMARK_ROBOT, benchmark_env
from mrenv.scenarios.maze import DENSITIES, maze_walls, neighbours, passage, prim_maze, solve_maze

SMALL_LIDAR = {"lidar": {"num_rays": 8}}


def make(scenario, **kw):
    return mrenv.parallel_env(scenario, **{**benchmark_env(), **SMALL_LIDAR, **kw})


def pairwise(points):
    d = np.hypot(*(points[:, None] - points[None]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    return d


# --- shared benchmark settings --------------------------------------------------------------------
def test_benchmark_env_is_lsc_dr_setting():
    cfg = benchmark_env()
    assert cfg["max_cycles"] == 1500 and cfg["num_robots"] == 10 and cfg["dt"] == 0.04
    assert benchmark_env(dt=0.05)["max_cycles"] == 1200
    env = make("forest_swap")
    spec = env.specs[0]
    assert (spec.model, spec.shape, spec.radius, spec.max_speed, spec.max_accel) == (
        "holonomic", "circle", 0.15, 1.0, 2.0)
    assert env.config.max_cycles == 1500 and env.n == 10
    cfg["robot"]["radius"] = 9.0  # a copy: the module constant is untouched
    assert BENCHMARK_ROBOT["radius"] == 0.15
    with pytest.raises(ConfigError, match="-1"):
        benchmark_env(dt=-1)


# --- forest_swap ----------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", range(4))
def test_forest_layout_known_answers(seed):
    env = make("forest_swap")
    env.reset(seed=seed)
    o = env.scenario.options
    spec = env.scenario_spec
    r = env.team_state().radius
    trees = spec.circles
    assert len(trees) == 40 and len(spec.polygons) == 0
    assert ((trees[:, 2] >= 0.15) & (trees[:, 2] <= 0.3)).all()
    assert (np.hypot(trees[:, 0], trees[:, 1]) + trees[:, 2] <= o.radius + 1e-9).all()
    d = pairwise(trees[:, :2])
    assert (d >= trees[:, 2][:, None] + trees[:, 2][None]).all()  # trees never overlap
    goals = np.array([w[-1, :2] for w in spec.waypoints])
    np.testing.assert_allclose(np.hypot(*spec.starts.T), 4.0)
    np.testing.assert_allclose(goals, -spec.starts, atol=1e-12)  # antipodal
    for pts in (spec.starts, goals):
        gap = np.hypot(*(pts[:, None] - trees[None, :, :2]).transpose(2, 0, 1))
        assert (gap - trees[None, :, 2] - r[:, None] >= o.clearance - 1e-9).all()
        assert (pairwise(pts) >= r[:, None] + r[None] + o.clearance - 1e-9).all()
    for w in spec.waypoints:  # the goal, at half the top speed along the 8 m diameter
        assert w.shape == (1, 3) and w[0, 2] == pytest.approx(8.0 / 0.5)


def test_forest_options_and_team_size():
    env = make("forest_swap", num_robots=16, num_obstacles=25, radius=5.0,
               obstacle_radius=[0.2, 0.2], obstacle_gap=0.3)
    env.reset(seed=1)
    spec = env.scenario_spec
    assert len(spec.starts) == 16 and len(spec.circles) == 25
    assert (spec.circles[:, 2] == 0.2).all()
    assert (pairwise(spec.circles[:, :2]) >= 0.4 + 0.3 - 1e-9).all()
    np.testing.assert_allclose(np.hypot(*spec.starts.T), 5.0)
    empty = make("forest_swap", num_obstacles=0)
    empty.reset(seed=0)
    assert empty.scenario_spec.circles.shape == (0, 3)
    fixed = make("forest_swap", rotate=False)
    fixed.reset(seed=0)
    np.testing.assert_allclose(fixed.scenario_spec.starts[0], [4.0, 0.0], atol=1e-12)


def test_forest_capacity_errors():
    with pytest.raises(ScenarioError, match="do not fit"):
        make("forest_swap", num_robots=200).reset(seed=0)
    with pytest.raises(ScenarioError, match="num_obstacles=400"):
        make("forest_swap", num_obstacles=400, max_tries=3000).reset(seed=0)


# --- maze: the pure pieces -----------------------------------------------------------------------
@pytest.mark.parametrize("size", [2, 6, 9, 13])
def test_prim_maze_is_a_spanning_tree(size):
    for seed in range(5):
        passages = prim_maze(size, np.random.default_rng(seed))
        assert len(passages) == size * size - 1
        for a, b in passages:  # between adjacent cells of the grid
            assert b in neighbours(a, size) and passage(a, b) == (a, b)
        graph = {}
        for a, b in passages:
            graph.setdefault(a, []).append(b)
            graph.setdefault(b, []).append(a)
        seen, queue = {(0, 0)}, deque([(0, 0)])
        while queue:
            for nb in graph.get(queue.popleft(), []):
                if nb not in seen:
                    seen.add(nb)
                    queue.append(nb)
        assert len(seen) == size * size  # connected with cells - 1 edges: a tree, no loops


def test_solve_maze_known_answer():
    # 3 x 3 serpentine: (0,0)-(1,0)-(2,0)-(2,1)-(1,1)-(0,1)-(0,2)-(1,2)-(2,2)
    snake = [(0, 0), (1, 0), (2, 0), (2, 1), (1, 1), (0, 1), (0, 2), (1, 2), (2, 2)]
    passages = [passage(a, b) for a, b in zip(snake, snake[1:], strict=False)]
    assert solve_maze(3, passages, (0, 0), (2, 2)) == tuple(snake)
    assert solve_maze(3, passages, (1, 1), (0, 2)) == ((1, 1), (0, 1), (0, 2))
    with pytest.raises(ScenarioError, match=r"no route"):
        solve_maze(3, passages[:2], (0, 0), (2, 2))


def on_wall(walls, p, eps=1e-9):
    """Whether point p lies on one of the axis-aligned segments."""
    x1, y1, x2, y2 = walls.T
    inx = (np.minimum(x1, x2) - eps <= p[0]) & (p[0] <= np.maximum(x1, x2) + eps)
    iny = (np.minimum(y1, y2) - eps <= p[1]) & (p[1] <= np.maximum(y1, y2) + eps)
    return bool(np.any(inx & iny))


def test_maze_walls_close_every_edge_but_the_passages():
    size, cell = 5, 0.5
    passages = prim_maze(size, np.random.default_rng(3))
    walls = maze_walls(size, cell, passages, openings=[(0, 2), (4, 0)])
    x0 = -0.5 * size * cell
    for i in range(size):
        for j in range(size):
            for nb in ((i + 1, j), (i, j + 1)):
                if nb[0] >= size or nb[1] >= size:
                    continue
                mid = x0 + cell * (np.array([i, j]) + np.array(nb) + 1) / 2
                assert on_wall(walls, mid) == (passage((i, j), nb) not in passages)
    # west / east boundary closed except the openings; collinear edges merged
    for j in range(size):
        assert on_wall(walls, (x0, x0 + (j + 0.5) * cell)) == (j != 2)
        assert on_wall(walls, (-x0, x0 + (j + 0.5) * cell)) == (j != 0)
    unmerged = (size + 1) * size + (size - 1) * size - len(passages) - 2
    assert len(walls) < unmerged


# --- maze: the scenario --------------------------------------------------------------------------
@pytest.mark.parametrize("density", sorted(DENSITIES))
def test_maze_layout_known_answers(density):
    size, cell = DENSITIES[density]
    for seed in range(3):
        env = make("maze", density=density)
        env.reset(seed=seed)
        maze = env.scenario.layout
        spec = env.scenario_spec
        half = 0.5 * size * cell
        assert (maze.size, maze.cell) == (size, cell)
        assert len(maze.passages) == size * size - 1  # perfect maze
        west, east = maze.entrances
        assert west[0] == 0 and east[0] == size - 1
        assert maze.path[0] == west and maze.path[-1] == east
        for a, b in zip(maze.path, maze.path[1:], strict=False):
            assert passage(a, b) in maze.passages
        assert len(set(maze.path)) == len(maze.path)
        # the built walls are the maze's (plus the arena box)
        for w in maze.walls():
            assert any(np.allclose(w, s) for s in spec.walls)
        centres = maze.path_points()
        r = env.team_state().radius
        goals = np.array([w[-1, :2] for w in spec.waypoints])
        for i, w in enumerate(spec.waypoints):
            side = -1.0 if i % 2 == 0 else 1.0  # even robots start west
            assert spec.starts[i, 0] * side > half + r[i]  # queued outside the maze
            assert goals[i, 0] * side < -(half + r[i])  # beyond the other entrance
            assert (np.diff(w[:, 2]) > 0).all() and w[0, 2] > 0
            route = centres if side < 0 else centres[::-1]
            inner = w[np.abs(w[:, 0]) < half, :2]
            np.testing.assert_allclose(inner, route)  # every path cell, in order
            v = np.hypot(*np.diff(w[:, :2], axis=0).T) / np.diff(w[:, 2])
            np.testing.assert_allclose(v, 0.5)  # stamped at speed_fraction * max_speed
        everyone = np.vstack((spec.starts, goals))
        rr = np.concatenate((r, r))
        clearance = env.scenario.options.slot_clearance
        assert (pairwise(everyone) >= rr[:, None] + rr[None] + clearance - 1e-9).all()


def test_maze_teams_split_and_enter_in_turn():
    env = make("maze", num_robots=7, density="sparse", headway=3.0)
    env.reset(seed=5)
    spec = env.scenario_spec
    assert (spec.starts[0::2, 0] < 0).sum() == 4 and (spec.starts[1::2, 0] > 0).sum() == 3
    half = 0.5 * 6 * 1.0
    for team in (range(0, 7, 2), range(1, 7, 2)):
        # time each robot is due at the first path cell: at least `headway` apart
        t_in = np.sort([spec.waypoints[i][np.abs(spec.waypoints[i][:, 0]) < half][0, 2]
                        for i in team])
        assert (np.diff(t_in) >= 3.0 - 1e-9).all()


def test_maze_seeding():
    def layout(seed, **kw):
        env = make("maze", **kw)
        env.reset(seed=seed)
        s = env.scenario_spec
        return s.walls, s.starts, s.waypoints

    for density in DENSITIES:
        a, b = layout(4, density=density), layout(4, density=density)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
        for wa, wb in zip(a[2], b[2], strict=True):
            np.testing.assert_array_equal(wa, wb)
        c = layout(5, density=density)
        assert a[0].shape != c[0].shape or not np.array_equal(a[0], c[0])


def test_forest_seeding():
    def layout(seed):
        env = make("forest_swap")
        env.reset(seed=seed)
        return env.scenario_spec.circles, env.scenario_spec.starts

    a, b, c = layout(2), layout(2), layout(3)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.allclose(a[0], c[0]) and not np.allclose(a[1], c[1])


@pytest.mark.parametrize("scenario, options, value, allowed", [
    ("maze", {"density": "medium"}, "'medium'", "'sparse' or 'dense'"),
    ("maze", {"cells": -3}, "-3", "an int >= 2"),
    ("maze", {"cell_size": -0.5}, "-0.5", "> 0"),
    ("maze", {"headway": 0}, "0", "> 0"),
    ("maze", {"speed_fraction": 1.5}, "1.5", "0 < speed_fraction <= 1"),
    ("forest_swap", {"num_obstacles": -1}, "-1", "an int >= 0"),
    ("forest_swap", {"num_obstacles": 2.5}, "2.5", "an int >= 0"),
    ("forest_swap", {"radius": -4.0}, "-4.0", "> 0"),
    ("forest_swap", {"obstacle_radius": (0.3, 0.1)}, r"\(0.3, 0.1\)", "0 < lo <= hi"),
    ("forest_swap", {"clearance": -0.1}, "-0.1", ">= 0"),
])
def test_bad_options_name_the_value(scenario, options, value, allowed):
    with pytest.raises(ConfigError, match=rf"{scenario}\.\w+ = {value} is invalid; allowed: "
                                          rf".*{allowed}"):
        make(scenario, **options)


def test_bad_team_sizes():
    with pytest.raises(ConfigError, match="num_robots = -2"):
        make("maze", num_robots=-2)
    with pytest.raises(ConfigError, match="num_robots = 0"):
        make("forest_swap", num_robots=0)
    with pytest.raises(ScenarioError, match="at most 8 .*lobby_depth=1.0"):
        make("maze", num_robots=20, density="dense", lobby_depth=1.0).reset(seed=0)
    big = make("maze", num_robots=40, density="dense")  # the lobbies grow to hold the team
    big.reset(seed=0)
    assert len(big.scenario_spec.starts) == 40
    # a Firefly (radius 0.33 m) cannot enter 0.5 m corridors
    with pytest.raises(ScenarioError, match="radius 0.33 m do not fit corridors of 0.5 m"):
        mrenv.parallel_env("maze", density="dense", num_robots=2,
                           robot="asctec_firefly").reset(seed=0)


@pytest.mark.parametrize("scenario", ["forest_swap", "maze"])
def test_the_benchmark_setting_is_the_default_and_explicit_keys_win(scenario):
    env = mrenv.parallel_env(scenario)
    assert env.config.num_robots == 10 and env.config.max_cycles == 1500
    assert all(s.radius == 0.15 and s.max_speed == 1.0 and s.max_accel == 2.0
               for s in env.specs)
    env = mrenv.parallel_env(scenario, num_robots=4, max_cycles=100, robot="asctec_firefly")
    assert (env.config.num_robots, env.config.max_cycles) == (4, 100)
    assert env.specs[0].radius == 0.33
    assert mrenv.parallel_env("intersection").config.num_robots == 4  # others unchanged


@pytest.mark.parametrize("scenario, options", [
    ("forest_swap", {}), ("maze", {"density": "sparse"}), ("maze", {"density": "dense"}),
])
def test_random_action_episode_runs(scenario, options):
    env = make(scenario, max_cycles=40, **options)
    obs, _ = env.reset(seed=0)
    env.step(dict.fromkeys(env.agents, np.zeros(2)))
    assert env.robot_contacts.sum() == 0 and env.static_contacts.sum() == 0  # all start clear
    rng = np.random.default_rng(0)
    steps = 1
    while env.agents:
        obs, rewards, terms, truncs, infos = env.step(
            {a: rng.uniform(-1, 1, 2) for a in env.agents})
        steps += 1
        assert all(np.isfinite(o).all() for o in obs.values())
    assert steps == 40
    result = mrenv.rollout(env, mrenv.RandomPolicy(), seed=1, max_steps=20)
    assert result.num_robots == 10
