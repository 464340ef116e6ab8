"""The physical world: the only module that imports pymunk.

Robots are dynamic bodies (a circle, or a box for specs with length and width); walls are static
segments; obstacles are static circles and polygons. Robot state moves between numpy and pymunk
through `pymunk.batch`, one call per substep, so a step costs the same few calls for any team;
those calls and Chipmunk's step are made straight through pymunk's cffi module with their
structs made once (`_BatchCalls`), where pymunk's Python wrappers would cost more than the
physics of a small team.

Robots are never removed from the space while an episode runs: removing a body reorders
Chipmunk's body array (swap-remove), which would break the batched layout. A robot that leaves the
episode has its shape removed and its velocity held at zero instead.

**No reference cycles.** Pymunk ties every body, shape and collision handler to itself through a
cffi handle (the C object's user data) and each handler to its space; a World would therefore
live until a full garbage collection, and so would the env that holds it (100-300 objects
per episode). The contact callbacks are bound methods of a `_ContactRecorder` that holds no
reference back to the World, so the World is freed by reference counting, and its `close` (run
by `__del__`, or called directly) takes everything out of the space and drops those handles:
the whole world is then freed by reference counting alone (tests/mrenv/test_reference_cycles.py).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pymunk
import pymunk.batch as pb

try:  # the cffi module pymunk.batch calls; missing in another pymunk: `pymunk.batch` only
    from pymunk._chipmunk_cffi import ffi as _ffi
    from pymunk._chipmunk_cffi import lib as _lib
except ImportError:  # pragma: no cover - guards a pymunk change
    _ffi = _lib = None

from mrenv.config import RobotSpec

ROBOT = 1
STATIC = 2
# pymunk's default slop (0.1 m, a small robot's whole radius) let a pressed robot sink to its
# centre into a wall (found by benchmarks/fuzz.py); 0.01 also stopped that, but pressing robots
# then no longer continued bit for bit after pickling (pymunk does not restore every contact
# cache), 0.03 does both
COLLISION_SLOP = 0.03

_STATE_FIELDS = (
    pb.BodyFields.ANGLE | pb.BodyFields.POSITION | pb.BodyFields.VELOCITY
    | pb.BodyFields.ANGULAR_VELOCITY
)


@dataclass(frozen=True)
class Contact:
    """A contact that began in a step: robot `a` touched robot `b`, or the static world (b=-1)."""

    a: int
    b: int

    @property
    def is_static(self) -> bool:
        return self.b < 0


_SPACE_QUEUES = ("_bodies_to_check", "_removed_shapes", "_add_later", "_remove_later",
                 "_post_step_callbacks")
"""What pymunk's `Space.step` attends to around Chipmunk's step; while all are empty (no body or
shape added or removed since the last step, no post-step callback), the step is `cpSpaceStep`
alone, which `World.step` then calls directly."""


class _BatchCalls:
    """`pymunk.batch`'s two calls of every step, `set_space_bodies` (forces) and
    `get_space_bodies` (the state), and `Space.step`, with their cffi structs made once:
    pymunk makes them in Python at every call, which costs more than the calls themselves."""

    def __init__(self, space: pymunk.Space, force_buf: pb.Buffer, state_buf: pb.Buffer,
                 n: int) -> None:
        self.space = space
        self.ptr = space._space
        self.set_fn = _ffi.addressof(_lib, "pmSpaceBodySetIteratorFuncBatched")
        self.get_fn = _ffi.addressof(_lib, "pmSpaceBodyGetIteratorFuncBatched")
        self.set_data = self._data(pb.BodyFields.FORCE, force_buf)
        self.get_data = self._data(_STATE_FIELDS, state_buf)
        self.force_arr = force_buf._float_arr
        self.state_arr = state_buf._float_arr
        self.size = 6 * n
        self._view: tuple[object, np.ndarray] | None = None  # (pointer, array over it)

    @staticmethod
    def _data(fields: pb.BodyFields, buf: pb.Buffer) -> object:
        data = _ffi.new("pmBatchedData *")
        data.fields = fields.value
        data.floatArray = buf._float_arr
        data.intArray = buf._int_arr
        return data

    def pending(self) -> bool:
        """Whether `Space.step` has more to do than Chipmunk's step."""
        s = self.space  # the names of _SPACE_QUEUES, spelled out: this runs every step
        return bool(s._bodies_to_check or s._removed_shapes or s._add_later or s._remove_later
                    or s._post_step_callbacks)

    def set_forces(self) -> None:
        arr = self.force_arr
        num = arr.num
        arr.num = 0  # the setter walks the buffer from its start (as pymunk.batch does)
        _lib.cpSpaceEachBody(self.ptr, self.set_fn, self.set_data)
        arr.num = num

    def step(self, dt: float) -> None:
        """`cpSpaceStep` under pymunk's lock (a callback's add or remove is deferred)."""
        space = self.space
        space._locked = True
        try:
            _lib.cpSpaceStep(self.ptr, dt)
        finally:
            space._locked = False

    def read(self, out: np.ndarray | None = None) -> np.ndarray:
        """A copy of the (N, 6) state (into `out` when given), from a view of pymunk's buffer
        kept while the buffer stays where it is."""
        arr = self.state_arr
        arr.num = 0
        _lib.cpSpaceEachBody(self.ptr, self.get_fn, self.get_data)
        view = self._view
        if view is None or view[0] != arr.arr or arr.num < self.size:
            flat = np.frombuffer(_ffi.buffer(arr.arr, 8 * arr.num), dtype=np.float64)
            view = self._view = (arr.arr, flat[: self.size].reshape(self.size // 6, 6))
        if out is None:
            return view[1].copy()
        out[...] = view[1]  # a slot assignment: np.copyto dispatches in Python first
        return out


_PYMUNK_SELF_HANDLES = ("_data_handle", "_h")
"""Attributes by which pymunk 7's bodies (`_data_handle`) and shapes (`_h`) keep the cffi handle
of themselves that their C object's user data points at: each is a reference cycle."""


class _ContactRecorder:
    """The contact callbacks and what they fill: owns no reference to the World or its space
    (a bound method of the World in the space's handlers would make a cycle of them)."""

    def __init__(self) -> None:
        self.shape_owner: dict[pymunk.Shape, int] = {}
        self.new: list[Contact] = []

    def robot_robot(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        s1, s2 = arbiter.shapes
        a, b = self.shape_owner[s1], self.shape_owner[s2]
        self.new.append(Contact(min(a, b), max(a, b)))

    def robot_static(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        s1, s2 = arbiter.shapes
        owner = self.shape_owner.get(s1, self.shape_owner.get(s2))
        if owner is not None:
            self.new.append(Contact(owner, -1))


class World:
    """Pymunk space holding robots, walls and obstacles, stepped with batched state transfer."""

    def __init__(self, specs: Sequence[RobotSpec], substep: float) -> None:
        self.specs = tuple(specs)
        self.substep = float(substep)
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self.space.iterations = 10
        self.space.collision_slop = COLLISION_SLOP
        self.bodies: list[pymunk.Body] = []
        self.robot_shapes: list[pymunk.Shape] = []
        self.static_shapes: list[pymunk.Shape] = []
        self._removed = np.zeros(len(self.specs), dtype=bool)
        self._any_removed = False
        self._recorder = _ContactRecorder()
        self._shape_owner = self._recorder.shape_owner
        self.space.on_collision(ROBOT, ROBOT, begin=self._recorder.robot_robot)
        self.space.on_collision(ROBOT, STATIC, begin=self._recorder.robot_static)
        self._closed = False

    # --- building -----------------------------------------------------------------------------
    def add_wall(self, a: Sequence[float], b: Sequence[float], radius: float = 0.0) -> None:
        seg = pymunk.Segment(self.space.static_body, tuple(a), tuple(b), radius)
        self._add_static(seg)

    def add_circle(self, center: Sequence[float], radius: float) -> None:
        shape = pymunk.Circle(self.space.static_body, radius, tuple(center))
        self._add_static(shape)

    def add_polygon(self, vertices: Sequence[Sequence[float]]) -> None:
        shape = pymunk.Poly(self.space.static_body, [tuple(v) for v in vertices])
        self._add_static(shape)

    def _add_static(self, shape: pymunk.Shape) -> None:
        shape.collision_type = STATIC
        shape.friction = 0.5
        shape.elasticity = 0.0
        self.space.add(shape)
        self.static_shapes.append(shape)

    def add_robots(self, positions: np.ndarray, headings: np.ndarray) -> None:
        """Create one body per spec at the given poses (call once, after the static geometry)."""
        for i, spec in enumerate(self.specs):
            if spec.shape == "circle":
                moment = pymunk.moment_for_circle(spec.mass, 0.0, spec.radius)
            else:
                moment = pymunk.moment_for_box(spec.mass, (spec.length, spec.width))
            if spec.model == "holonomic":
                moment = float("inf")  # a multirotor at fixed altitude does not yaw from contacts
            body = pymunk.Body(spec.mass, moment)
            body.position = (float(positions[i, 0]), float(positions[i, 1]))
            body.angle = float(headings[i])
            if spec.shape == "circle":
                shape: pymunk.Shape = pymunk.Circle(body, spec.radius)
            else:
                shape = pymunk.Poly.create_box(body, (spec.length, spec.width))
            shape.collision_type = ROBOT
            shape.friction = 0.5
            shape.elasticity = 0.0
            shape.filter = pymunk.ShapeFilter(group=i + 1)  # its own rays skip it
            self.space.add(body, shape)
            self.bodies.append(body)
            self.robot_shapes.append(shape)
            self._shape_owner[shape] = i
        self._n = len(self.bodies)
        self._buf = pb.Buffer()
        self._mass = np.array([s.mass for s in self.specs])
        self._mass_col = self._mass[:, None]
        self._force_arr = np.zeros((self._n, 2))
        self._force_buf = pb.Buffer()
        self._force_buf.set_float_buf(self._force_arr.reshape(-1))
        self._bind_calls()
        self._dd_bodies = [(i, b) for i, (b, s) in enumerate(zip(self.bodies, self.specs))
                           if s.model == "diff_drive"]
        # the most a diff-drive body's velocity may change in one substep: speeding up plus
        # turning its velocity; a contact that held it back is not overridden at once
        self._dd_max_dv = [(s.max_accel + s.max_speed * s.max_omega) * self.substep
                           for s in self.specs if s.model == "diff_drive"]
        state = self.read_state()
        expected = np.array([[b.position.x, b.position.y] for b in self.bodies])
        if not np.allclose(state[:, 1:3], expected):  # pragma: no cover - guards a pymunk change
            raise RuntimeError("pymunk.batch body order differs from insertion order")

    # --- contacts -----------------------------------------------------------------------------
    def pop_contacts(self) -> list[Contact]:
        """Contacts that began since the last call."""
        rec = self._recorder
        out, rec.new = rec.new, []
        return out

    # --- teardown: no reference cycles ---------------------------------------------------------
    def close(self) -> None:
        """Empty the space and break pymunk's self-references, so that the space, bodies,
        shapes and handlers are freed by reference counting once the World is (idempotent;
        the World cannot be stepped afterwards).

        Every shape and body leaves the space first (Chipmunk calls no callback of ours for
        that: only `begin` handlers are set, and they are reset to none), so no C object is
        left that could call back through the handles dropped next: the cffi handles by which
        pymunk's bodies, shapes and handlers point at themselves, and the handlers' reference to
        the space. A pymunk without these attributes (another major version) is left as it is.
        """
        if getattr(self, "_closed", True):
            return
        self._closed = True
        space = self.space
        space.remove(*space.shapes, *space.bodies)
        static = space.static_body
        for obj in (*self.bodies, *self.robot_shapes, *self.static_shapes, static):
            for attr in _PYMUNK_SELF_HANDLES:
                if attr in obj.__dict__:
                    delattr(obj, attr)
        handlers = getattr(space, "_handlers", None)
        if isinstance(handlers, dict):
            for handler in handlers.values():
                handler.begin = None
                handler.__dict__.pop("_userData", None)
                handler.__dict__.pop("_space", None)
            handlers.clear()
        self._recorder.shape_owner.clear()
        self._recorder.new = []

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # pragma: no cover - interpreter shutdown: modules half torn down
            pass

    # --- state --------------------------------------------------------------------------------
    def read_state(self, out: np.ndarray | None = None) -> np.ndarray:
        """(N, 6) array: angle, x, y, vx, vy, omega of every robot (written into `out`, an
        (N, 6) float64 array, when given: the vector env reads into its stacked state)."""
        if self._calls is not None:
            return self._calls.read(out)
        self._buf.clear()
        pb.get_space_bodies(self.space, _STATE_FIELDS, self._buf)
        flat = np.frombuffer(self._buf.float_buf(), dtype=np.float64)
        state = flat[: self._n * 6].reshape(self._n, 6)
        if out is None:
            return state.copy()
        out[...] = state
        return out

    def _bind_calls(self) -> None:
        """The direct calls of `_BatchCalls` where this pymunk has what they use."""
        self._calls: _BatchCalls | None = None
        if _lib is not None and all(hasattr(self.space, q) for q in _SPACE_QUEUES) \
                and hasattr(self.space, "_locked"):
            self._calls = _BatchCalls(self.space, self._force_buf, self._buf, self._n)

    def step(self, accel: np.ndarray, dd_vel: np.ndarray, dd_omega: np.ndarray) -> None:
        """Advance one control step of `len(dd_vel)` substeps.

        accel (N, 2) is applied as a force m a to every body through every substep (zero rows for
        diff-drive and removed robots); the diff-drive bodies, in order, get velocity dd_vel[k]
        and yaw rate dd_omega[k] at the start of substep k.
        """
        forces = self._force_arr
        np.multiply(accel, self._mass_col, out=forces)
        if self._any_removed:
            forces[self._removed] = 0.0
        dd = self._dd_bodies
        calls = self._calls
        if calls is not None and not calls.pending():
            set_forces, space_step = calls.set_forces, calls.step
        else:
            set_forces, space_step = self._set_forces, self.space.step
        for k in range(len(dd_vel)):
            set_forces()  # every substep: Chipmunk resets the forces after each
            for j, (i, body) in enumerate(dd):
                if self._removed[i]:
                    continue
                vx, vy = float(dd_vel[k, j, 0]), float(dd_vel[k, j, 1])
                cx, cy = body.velocity
                dv = math.hypot(vx - cx, vy - cy)
                cap = self._dd_max_dv[j]
                if dv > cap:  # pushing into a wall: setting the velocity outright would push
                    #            with unlimited force and tunnel a fast robot through it
                    f = cap / dv
                    vx, vy = cx + f * (vx - cx), cy + f * (vy - cy)
                body.velocity = (vx, vy)
                body.angular_velocity = float(dd_omega[k, j])
            space_step(self.substep)

    def _set_forces(self) -> None:
        pb.set_space_bodies(self.space, pb.BodyFields.FORCE, self._force_buf)

    def remove_robot(self, i: int) -> None:
        """Take robot i out of the episode: its shape leaves the space, its body stays parked."""
        if self._removed[i]:
            return
        self._removed[i] = True
        self._any_removed = True
        self.space.remove(self.robot_shapes[i])
        self.bodies[i].velocity = (0.0, 0.0)
        self.bodies[i].angular_velocity = 0.0

    # --- pickling: pymunk buffers and cffi handles are rebuilt ---------------------------------
    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for key in ("_buf", "_force_buf", "_calls"):
            state.pop(key, None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.space.collision_slop = COLLISION_SLOP  # pymunk does not pickle it
        if "_force_arr" in state:
            self._buf = pb.Buffer()
            self._force_buf = pb.Buffer()
            self._force_buf.set_float_buf(self._force_arr.reshape(-1))
            self._mass_col = self._mass[:, None]
            self._any_removed = bool(self._removed.any())
            self._bind_calls()

    # --- reference queries (tests compare the numpy lidar against these) ----------------------
    def segment_query_first(self, robot: int, start: Sequence[float], end: Sequence[float]):
        """pymunk's own first hit along a segment, skipping robot `robot`'s shape."""
        flt = pymunk.ShapeFilter(group=robot + 1)
        return self.space.segment_query_first(tuple(start), tuple(end), 0.0, flt)
