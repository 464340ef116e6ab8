"""Stage 3b (ours): a path around the obstacles the lidar has shown, for the aim.

One convex safe region per sample cannot reach a target behind an obstacle: its plane on that
obstacle cuts the way off, and the robot stops in front of it (a local minimum: in the forest
swap every robot stalled within 2 m of its start, with only one peer in the scene). Guidance
turns the straight aim into one along a shortest path through a grid around the robot:

1. the lidar returns of this scan and of the last `memory` s, heard peers' returns removed
   (peers are the regions' business), stamped into a grid of `cell` m around the robot:
   blocked within the robot's radius + `clearance` of a return, dearer within `margin` more
   (paths keep to the middle of gaps);
2. if the straight segment to the target is free, the target stays as it is;
3. else Dijkstra from the robot's cell (8-connected, compiled) towards the next waypoint
   (searched again every `period` s, the last path followed in between); the aim becomes the
   farthest path point in straight sight, no farther along the path than the target was. A
   waypoint beyond the grid is reached through the border cell, within `goal_cone` of its
   direction, with the least path cost plus straight distance to it. With every border cell a
   candidate, robots in the doorway scenario stood in their rooms aiming at the room's far
   border: the clearance closes the 1.6-diameter door in the grid, so that border, reached
   through free cells, scored better than any path through the door (measured; with the
   cone, the doorway with 6 / 8 robots went from 57 / 18 % to 73 / 33 % on 10 seeds).

Unknown space counts as free, so the path is optimistic and is searched again every cycle.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numba import njit

from planner.config import GuidanceConfig
from planner.kernels import grid_discs
from planner.observation import EgoObservation
from planner.obstacles import scan_pose
from planner.perception import scan_points
from planner.targets import Target

BLOCKED = 1e3  # cost of a cell within the robot's radius + clearance of a return
_STEPS = np.array([(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)],
                  dtype=np.int64)


@njit(cache=True)
def _stamp(cost: np.ndarray, origin: np.ndarray, cell: float, discs: np.ndarray,
           r_block: float, r_soft: float, soft_cost: float) -> None:
    """Raise the cost of cells near each disc (x, y, r; a lidar return has r = 0): BLOCKED
    within r_block of its edge, up to 1 + soft_cost falling linearly to 1 at r_soft (r_soft =
    r_block: the blocked cells alone)."""
    n = cost.shape[0]
    for k in range(discs.shape[0]):
        reach = int(math.ceil((r_soft + discs[k, 2]) / cell))
        ci = int(math.floor((discs[k, 0] - origin[0]) / cell))
        cj = int(math.floor((discs[k, 1] - origin[1]) / cell))
        # cells surely beyond r_soft, or already blocked, cannot change: skip their sqrt
        far = (r_soft + discs[k, 2]) ** 2 * (1.0 + 1e-9)
        for i in range(max(ci - reach, 0), min(ci + reach + 1, n)):
            x = origin[0] + (i + 0.5) * cell - discs[k, 0]
            for j in range(max(cj - reach, 0), min(cj + reach + 1, n)):
                if cost[i, j] >= BLOCKED:
                    continue
                y = origin[1] + (j + 0.5) * cell - discs[k, 1]
                q = x * x + y * y
                if q > far:
                    continue
                d = math.sqrt(q) - discs[k, 2]
                if d <= r_block:
                    c = BLOCKED
                elif d < r_soft:
                    c = 1.0 + soft_cost * (r_soft - d) / (r_soft - r_block)
                else:
                    continue
                if c > cost[i, j]:
                    cost[i, j] = c


@njit(cache=True)
def _dijkstra(cost: np.ndarray, si: int, sj: int, steps: np.ndarray,
              extra: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Path costs from (si, sj) over the grid (step cost: mean cell cost x step length) and
    each cell's predecessor (flat index; -1 none), final for every cell whose path cost does
    not exceed the least `dist + extra` (flat, inf off the candidates): the search stops
    there, as no cell popped later can score lower, nor tie."""
    n = cost.shape[0]
    best = np.inf
    dist = np.full(n * n, np.inf)
    pred = np.full(n * n, -1, dtype=np.int64)
    heap_d = np.empty(8 * n * n + 1)
    heap_v = np.empty(8 * n * n + 1, dtype=np.int64)
    size = 0
    start = si * n + sj
    dist[start] = 0.0
    heap_d[0], heap_v[0] = 0.0, start
    size = 1
    while size > 0:
        d, v = heap_d[0], heap_v[0]
        size -= 1
        # pop: move the last entry to the root and sift down
        heap_d[0], heap_v[0] = heap_d[size], heap_v[size]
        k = 0
        while True:
            c = 2 * k + 1
            if c >= size:
                break
            if c + 1 < size and heap_d[c + 1] < heap_d[c]:
                c += 1
            if heap_d[c] >= heap_d[k]:
                break
            heap_d[k], heap_d[c] = heap_d[c], heap_d[k]
            heap_v[k], heap_v[c] = heap_v[c], heap_v[k]
            k = c
        if d > dist[v]:
            continue
        if d > best:
            break
        if d + extra[v] < best:
            best = d + extra[v]
        vi, vj = v // n, v % n
        for s in range(steps.shape[0]):
            i, j = vi + steps[s, 0], vj + steps[s, 1]
            if i < 0 or j < 0 or i >= n or j >= n:
                continue
            length = 1.4142135623730951 if steps[s, 0] != 0 and steps[s, 1] != 0 else 1.0
            nd = d + 0.5 * (cost[vi, vj] + cost[i, j]) * length
            w = i * n + j
            if nd < dist[w]:
                dist[w] = nd
                pred[w] = v
                # push and sift up
                k = size
                heap_d[k], heap_v[k] = nd, w
                size += 1
                while k > 0:
                    p = (k - 1) // 2
                    if heap_d[p] <= heap_d[k]:
                        break
                    heap_d[k], heap_d[p] = heap_d[p], heap_d[k]
                    heap_v[k], heap_v[p] = heap_v[p], heap_v[k]
                    k = p
    return dist, pred


@njit(cache=True)
def _segment_cells(n: int, origin: np.ndarray, cell: float, a: np.ndarray, b: np.ndarray,
                   skip: float) -> np.ndarray:
    """The grid cells (i, j) of the segment a-b beyond `skip` m from a, sampled at half a cell
    (parts outside the n x n grid left out), in order from a."""
    length = math.sqrt((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2)
    m = int(length / (0.5 * cell)) + 1
    cells = np.empty((m + 1, 2), dtype=np.int64)
    c = 0
    for k in range(m + 1):
        f = k / m
        if f * length < skip:
            continue
        i = int(math.floor((a[0] + f * (b[0] - a[0]) - origin[0]) / cell))
        j = int(math.floor((a[1] + f * (b[1] - a[1]) - origin[1]) / cell))
        if 0 <= i < n and 0 <= j < n:
            cells[c, 0], cells[c, 1] = i, j
            c += 1
    return cells[:c]


@njit(cache=True)
def _segment_free_of_discs(n: int, origin: np.ndarray, cell: float, discs: np.ndarray,
                           r_block: float, a: np.ndarray, b: np.ndarray,
                           skip: float = 0.0) -> bool:
    """`_segment_free` on the grid `_stamp` would build from `discs`, without building it: the
    cells the segment passes are tested against the discs directly (the same cell centres and
    distances, so the same answer at a fraction of the cost when the way is clear)."""
    cells = _segment_cells(n, origin, cell, a, b, skip)
    for c in range(cells.shape[0]):
        x0 = origin[0] + (cells[c, 0] + 0.5) * cell
        y0 = origin[1] + (cells[c, 1] + 0.5) * cell
        for d in range(discs.shape[0]):
            x, y = x0 - discs[d, 0], y0 - discs[d, 1]
            if math.sqrt(x * x + y * y) - discs[d, 2] <= r_block:
                return False
    return True


@njit(cache=True)
def _segment_free(cost: np.ndarray, origin: np.ndarray, cell: float, a: np.ndarray,
                  b: np.ndarray, skip: float = 0.0) -> bool:
    """No BLOCKED cell on the segment a-b beyond `skip` m from a (sampled at half a cell;
    parts outside the grid are free)."""
    cells = _segment_cells(cost.shape[0], origin, cell, a, b, skip)
    for c in range(cells.shape[0]):
        if cost[cells[c, 0], cells[c, 1]] >= BLOCKED:
            return False
    return True


class NoGuidance:
    """The straight aim (the paper)."""

    def reset(self) -> None:
        pass

    def __call__(self, ego: EgoObservation, target: Target, circles: np.ndarray) -> Target:
        return target


def _compile() -> None:
    """Run each kernel once: the first call compiles (or loads the cache), which takes far
    longer than a decision's budget, so it is paid when a planner is built, not in `act`."""
    cost = np.ones((3, 3))
    origin = np.zeros(2)
    _stamp(cost, origin, 1.0, np.zeros((1, 3)), 0.5, 1.0, 1.0)
    _dijkstra(cost, 1, 1, _STEPS, np.zeros(9))
    _segment_free(cost, origin, 1.0, origin, np.ones(2), 0.0)
    _segment_free_of_discs(3, origin, 1.0, np.zeros((1, 3)), 0.5, origin, np.ones(2), 0.0)


class GridGuidance:
    """The aim along a grid path around the lidar's obstacles (see the module docstring)."""

    _compiled = False

    def __init__(self, config: GuidanceConfig, ray_angles: Sequence[float],
                 lidar_range: float) -> None:
        if not GridGuidance._compiled:
            _compile()
            GridGuidance._compiled = True
        self.cfg = config
        self.ray_angles = np.asarray(ray_angles, dtype=np.float64)
        self.lidar_range = float(lidar_range)
        self.size = 2 * int(math.ceil((min(self.lidar_range, config.window) + 0.5)
                                      / config.cell))
        self.reset()

    def reset(self) -> None:
        self.discs = np.zeros((0, 3))
        self.stamps = np.zeros(0)
        self.path = np.zeros((0, 2))  # the last searched path (world frame) and when
        self.path_time = -math.inf

    def obstacles(self, ego: EgoObservation, circles: np.ndarray) -> np.ndarray:
        """This cycle's obstacle circles and lidar returns (world frame, heard peers' removed;
        a return is a disc of radius 0) joined to the remembered ones of the last `memory` s,
        one per cell. The circles cover what the returns miss: a tree's flanks, seen at a
        grazing angle, return few rays."""
        hit = ego.lidar < self.lidar_range - 1e-6
        pts = scan_points(ego.lidar[hit], self.ray_angles[hit], *scan_pose(ego))
        peers = ego.peers
        size = len(circles) + len(pts) + len(self.discs)
        discs, stamps = np.empty((size, 3)), np.empty(size)
        m = grid_discs(circles[:, :3], pts, peers.positions[peers.present],
                       peers.radii[peers.present], self.discs, self.stamps, float(ego.time),
                       float(self.cfg.memory), float(self.cfg.cell), discs, stamps)
        self.discs, self.stamps = discs[:m], stamps[:m]
        return self.discs

    def search(self, ego: EgoObservation, target: Target, cost: np.ndarray,
               origin: np.ndarray) -> np.ndarray:
        """Dijkstra from the robot's cell towards the next waypoint: to its cell when the grid
        holds it, else to the border cell that minimises path cost + straight distance to it.
        The path's cell centres (world frame), the robot's cell first."""
        n, cell = self.size, self.cfg.cell
        si = sj = n // 2
        cx, cy = (origin[:, None] + (np.arange(n) + 0.5) * cell)
        # the target lies on the straight way to the next waypoint
        valid = np.flatnonzero(ego.waypoints.valid)
        gx, gy = (ego.waypoints.points[valid[0]] if len(valid) else target.point)
        to_goal = np.hypot(cx[:, None] - gx, cy[None, :] - gy) / cell
        border = np.zeros((n, n), dtype=bool)
        border[[0, -1], :] = border[:, [0, -1]] = True
        if self.cfg.goal_cone < math.pi:  # only the border cells towards the goal
            p = ego.position
            ux, uy = cx[:, None] - p[0], cy[None, :] - p[1]
            gdx, gdy = gx - p[0], gy - p[1]
            cos = (ux * gdx + uy * gdy) / np.maximum(np.hypot(ux, uy) * math.hypot(gdx, gdy),
                                                     1e-12)
            border &= cos >= math.cos(self.cfg.goal_cone)
        candidates = (to_goal <= 1.5) | border
        extra = np.where(candidates.ravel(), to_goal.ravel(), np.inf)
        dist, pred = _dijkstra(cost, si, sj, _STEPS, extra)
        score = dist + extra
        end = int(np.argmin(score))
        path = [end]
        while path[-1] != si * n + sj and pred[path[-1]] >= 0:
            path.append(int(pred[path[-1]]))
        cells = np.array(path[::-1])
        return np.column_stack((cx[cells // n], cy[cells % n]))

    def __call__(self, ego: EgoObservation, target: Target, circles: np.ndarray) -> Target:
        cfg = self.cfg
        discs = self.obstacles(ego, circles)
        if not len(discs):
            return target
        p = np.asarray(ego.position, dtype=np.float64)
        n, cell = self.size, cfg.cell
        origin = p - 0.5 * n * cell
        r_block = ego.radius + cfg.clearance
        # what lies within the blocking radius is the regions' business (a robot in a doorway
        # is already inside its jambs' inflation): only the way beyond it decides
        skip = r_block + cell
        if _segment_free_of_discs(n, origin, cell, discs, r_block, p, target.point, skip):
            return target
        cost = np.ones((n, n))
        searching = ego.time - self.path_time >= cfg.period - 1e-6 or len(self.path) < 2
        # between searches only the blocked cells are read: stamp those alone (a third of the
        # cells of the soft margin's reach)
        r_soft = r_block + cfg.margin if searching else r_block
        _stamp(cost, origin, cell, discs, r_block, r_soft, cfg.margin_cost)
        if searching:
            self.path = self.search(ego, target, cost, origin)
            self.path_time = ego.time
        # from the path's point nearest the robot on
        start = int(np.argmin(np.linalg.norm(self.path - p, axis=1))) if len(self.path) else 0
        xy = np.concatenate((p[None, :], self.path[start + 1:]))
        along = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))))
        reach = float(np.linalg.norm(target.point - p))
        aim = 0
        for k in range(1, len(xy)):
            if along[k] > reach:
                break
            if _segment_free(cost, origin, cell, p, xy[k], skip):
                aim = k
        if aim == 0:
            return target
        at_end = aim == len(xy) - 1 and bool(np.hypot(*(xy[aim] - target.point)) < cell)
        return Target(xy[aim], target.stop and at_end, target.inside)


def make_guidance(config: GuidanceConfig, ray_angles: Sequence[float], lidar_range: float
                  ) -> GridGuidance | NoGuidance:
    if config.mode == "grid":
        return GridGuidance(config, ray_angles, lidar_range)
    return NoGuidance()
