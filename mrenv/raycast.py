"""Compiled 2D ray casting (numba, `cache=True`) for one world or a batch of worlds in one call.

`cast_rays_batch` is the kernel: every ray of every robot of every world against the segments
and circles of that robot's own world. Worlds are concatenated: robot m belongs to world
`world[m]`, whose segments are rows `segment_offsets[w]:segment_offsets[w + 1]` of `segments`
(circles likewise). `cast_rays_world` wraps it for one world.

The arithmetic is that of the numpy reference `mrenv.sensors.cast_rays`, term by term; its
2-term dot products are fused as OpenBLAS's dgemm kernels fuse them (`_dot2`), so the two agree
bit for bit where numpy's `@` runs on such a kernel (x86-64 with FMA), and both agree with
pymunk's `segment_query_first` (tests/mrenv/test_lidar.py). Unlike BLAS, the result does not
depend on the machine: an fma is exactly rounded everywhere.

numba compiles the kernels the first time this module is used in a fresh checkout and caches the
machine code in `mrenv/__pycache__` (`cache=True`); later processes load it from there. Import
this module lazily: `import numba` alone costs a few tenths of a second.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic


@intrinsic
def _fma(typingctx: Any, a: Any, b: Any, c: Any) -> Any:  # pragma: no cover - compiled
    """a * b + c rounded once (LLVM's fma)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        d = ir.DoubleType()
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(d, [d, d, d]),
                                            "llvm.fma.f64")
        return builder.call(fn, args)

    return sig, codegen


@numba.njit(cache=True, nogil=True, boundscheck=False, error_model="numpy")
def _dot2(a0: float, b0: float, a1: float, b1: float) -> float:  # pragma: no cover - compiled
    """a0 b0 + a1 b1 as OpenBLAS's dgemm kernels sum a 2-term product (numpy's `@` here)."""
    return _fma(a1, b1, a0 * b0)


_CULL_MARGIN = 1e-6
"""Metres beyond the range within which primitives are still intersected (see `_kernel`)."""


@numba.njit(cache=True, nogil=True, boundscheck=False, error_model="numpy")
def _kernel(origins, dirs, world, self_id, max_range, segments, seg_off, seg_owner,
            circles, circ_off, circ_owner, rows, out):
    r = out.shape[1]
    # primitives farther than this from the origin cannot be hit within max_range (the margin
    # keeps rounding from deciding: a hit they could give would lie beyond max_range anyway)
    reach = max_range + _CULL_MARGIN
    for j in range(rows.shape[0]):  # the robots to scan: out[m] for m in rows, others untouched
        m = rows[j]
        w = world[m]
        me = self_id[m]
        ox = origins[m, 0]
        oy = origins[m, 1]
        for k in range(r):
            out[m, k] = max_range
        for s in range(seg_off[w], seg_off[w + 1]):
            if seg_owner[s] == me and me >= 0:
                continue
            ax = segments[s, 0]
            ay = segments[s, 1]
            bx = segments[s, 2]
            by = segments[s, 3]
            if (ax - ox > reach and bx - ox > reach) or (ox - ax > reach and ox - bx > reach) \
                    or (ay - oy > reach and by - oy > reach) \
                    or (oy - ay > reach and oy - by > reach):
                continue  # the segment's bounding box lies outside the square of the range
            ex = segments[s, 2] - ax
            ey = segments[s, 3] - ay
            wx = ax - ox
            wy = ay - oy
            num_t = wx * ey - wy * ex
            nex = -ex
            nwy = -wy
            for k in range(r):
                dx = dirs[m, 0, k]
                dy = dirs[m, 1, k]
                inv = 1.0 / _dot2(ey, dx, nex, dy)
                t = num_t * inv
                u = _dot2(nwy, dx, wx, dy) * inv
                if t >= 0.0 and u >= 0.0 and u <= 1.0 and t < out[m, k]:
                    out[m, k] = t
        inside = False
        for c in range(circ_off[w], circ_off[w + 1]):
            if circ_owner[c] == me and me >= 0:
                continue
            fx = ox - circles[c, 0]
            fy = oy - circles[c, 1]
            rad = circles[c, 2]
            if fx * fx + fy * fy > (reach + rad) * (reach + rad):
                continue  # beyond the range (and the origin is not inside it)
            cc = fx * fx + fy * fy - rad * rad
            if cc <= 0.0:  # the ray starts inside the circle: it hits at once
                inside = True
            for k in range(r):
                b = _dot2(fx, dirs[m, 0, k], fy, dirs[m, 1, k])
                t = -b - np.sqrt(b * b - cc)
                if t >= 0.0 and t < out[m, k]:
                    out[m, k] = t
        if inside:
            for k in range(r):
                out[m, k] = 0.0
    # returns nothing: boxing a returned array costs each call an unpickle of its type


def _f64(a: Any, ndim: int) -> np.ndarray:
    out = np.ascontiguousarray(a, dtype=np.float64)
    if out.ndim != ndim:
        raise ValueError(f"expected a {ndim}-d array, got shape {out.shape}")
    return out


def _i64(a: Any) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.int64).reshape(-1)


def cast_rays_batch(
    origins: np.ndarray,
    dirs: np.ndarray,
    world: np.ndarray,
    self_id: np.ndarray,
    max_range: float,
    segments: np.ndarray,
    segment_offsets: np.ndarray,
    segment_owner: np.ndarray,
    circles: np.ndarray,
    circle_offsets: np.ndarray,
    circle_owner: np.ndarray,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """Distance along each ray to the first hit in its robot's world (`max_range`: no hit).

    - origins (M, 2): ray origins of M robots, over all worlds;
    - dirs (M, 2, R): unit directions of their R rays (cos, sin of the absolute ray angles);
    - world (M,): the world of each robot, in `0 .. W-1`;
    - self_id (M,): the owner id of each robot's own shape, skipped by its rays (-1: none);
    - segments (S, 4) x1, y1, x2, y2 and circles (C, 3) x, y, r of all worlds, concatenated;
    - segment_offsets, circle_offsets (W + 1,): world w's rows are `off[w]:off[w + 1]`;
    - segment_owner (S,), circle_owner (C,): each primitive's owner id (-1: static), in the
      same numbering as `self_id` (the robot's index within its world, say);
    - out (M, R) float64, C-contiguous: written in place when given.

    A ray that starts inside a circle other than its own returns 0 (pymunk's convention).
    Returns `out` (M, R) float64. The inputs are converted to contiguous float64 / int64 where
    they are not already (no copy when they are).
    """
    origins = _f64(origins, 2)
    dirs = _f64(dirs, 3)
    m = origins.shape[0]
    if dirs.shape[0] != m or dirs.shape[1] != 2:
        raise ValueError(f"dirs has shape {dirs.shape}; expected ({m}, 2, R)")
    r = dirs.shape[2]
    if out is None:
        out = np.empty((m, r))
    elif out.shape != (m, r) or out.dtype != np.float64 or not out.flags.c_contiguous:
        raise ValueError(f"out must be a C-contiguous float64 array of shape {(m, r)}")
    segments = _f64(segments, 2).reshape(-1, 4)
    circles = _f64(circles, 2).reshape(-1, 3)
    _kernel(origins, dirs, _i64(world), _i64(self_id), float(max_range), segments,
            _i64(segment_offsets), _i64(segment_owner), circles, _i64(circle_offsets),
            _i64(circle_owner), np.arange(m), out)
    return out


cast_rays_into = _kernel
"""`cast_rays_batch`'s kernel, called as `cast_rays_into(origins, dirs, world, self_id,
max_range, segments, segment_offsets, segment_owner, circles, circle_offsets, circle_owner,
rows, out)`: the rays of the robots `rows` (int64 indices into origins) into those rows of
`out` (M, R), its other rows untouched; no conversion and no check, for a caller whose arrays
already are what `cast_rays_batch` converts them to (float64 / int64, `out` C-contiguous);
returns nothing. The vector env casts so every step: the conversions cost more than a tenth of
the cast, and the robots still running are scanned in place without gathering their rows."""


def cast_rays_world(
    origins: np.ndarray,
    dirs: np.ndarray,
    max_range: float,
    segments: np.ndarray,
    circles: np.ndarray,
    segment_owner: np.ndarray | None = None,
    circle_owner: np.ndarray | None = None,
    self_id: np.ndarray | None = None,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """`cast_rays_batch` for one world: robot m's rays skip the primitives whose owner is
    `self_id[m]` (default: m, as in `mrenv.sensors.cast_rays`). dirs (M, 2, R)."""
    m = len(origins)
    segments = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    circles = np.asarray(circles, dtype=np.float64).reshape(-1, 3)
    s, c = len(segments), len(circles)
    so = np.full(s, -1) if segment_owner is None else segment_owner
    co = np.full(c, -1) if circle_owner is None else circle_owner
    ids = np.arange(m) if self_id is None else self_id
    return cast_rays_batch(origins, dirs, np.zeros(m, dtype=np.int64), ids, max_range,
                           segments, np.array([0, s]), so, circles, np.array([0, c]), co,
                           out=out)


_ONE_WORLD: dict[tuple[int, int, int], tuple[np.ndarray, np.ndarray, np.ndarray,
                                            np.ndarray]] = {}


def scan_one_world(origins: np.ndarray, dirs: np.ndarray, self_id: np.ndarray | None,
                   max_range: float, segments: np.ndarray, segment_owner: np.ndarray,
                   circles: np.ndarray, circle_owner: np.ndarray) -> np.ndarray:
    """`cast_rays_world` without its conversions and checks, for the env's own arrays: float64
    origins (M, 2), dirs (M, 2, R), segments (S, 4), circles (C, 3), int64 owners and ids
    (None: 0 .. M-1); other dtypes would compile another specialisation of the kernel."""
    m, s, c = len(origins), len(segments), len(circles)
    fixed = _ONE_WORLD.get((m, s, c))
    if fixed is None:  # the world index, default ids and offsets of this size, made once
        if len(_ONE_WORLD) > 1024:
            _ONE_WORLD.clear()
        fixed = _ONE_WORLD[(m, s, c)] = (np.zeros(m, dtype=np.int64), np.arange(m),
                                          np.array([0, s]), np.array([0, c]))
    world, ids, seg_off, circ_off = fixed
    out = np.empty((m, dirs.shape[2]))
    _kernel(origins, dirs, world, ids if self_id is None else self_id, max_range, segments,
            seg_off, segment_owner, circles, circ_off, circle_owner, ids, out)
    return out


def ray_dirs(angles: np.ndarray) -> np.ndarray:
    """(M, 2, R) unit directions (cos, sin) of absolute ray angles (M, R)."""
    return np.stack((np.cos(angles), np.sin(angles)), axis=1)
