"""The MuJoCo model: a slab on robot tops, the robots driven by a deadbeat force servo.

Built from the package's own objects (``geometry.ConvexPolygon``, the robot radius r of
``params.FormationParams``) as an MJCF string; PHYSICS.md (beside the checkout) records
the measurements that chose every setting below.

The object
    A free body (``freejoint``) whose collision shape is the convex mesh of the polygon
    extruded ``thickness`` (3 cm) upward from the robot tops; its frame's origin is the
    polygon's centroid c_o on the bottom face. An explicit inertial: mass ``m``, centre
    of mass at height ``h`` above the bottom face (a slab carrying a payload), and the
    inertia of a uniform prism of the polygon about its centre of mass,

        I_xx = m (S_yy / A + t^2 / 12),   I_yy = m (S_xx / A + t^2 / 12),
        I_zz = m (S_xx + S_yy) / A,       I_xy = -m S_xy / A,

    with A the area (thesis Eq. 2.5) and S_xx = ∫ x^2 dA, S_yy = ∫ y^2 dA, S_xy = ∫ x y dA
    the second moments about c_o (Green's theorem over the edges, :func:`slab_inertia`).
The robots
    Heavy bodies (``robot_mass``, 1,000 kg) on x, y and z slide joints, each with a sphere
    top of radius r whose apex is at ``top_height``: a point support, as the thesis's
    balance rule assumes (c_o inside the hull of the support points). They are *not*
    mocap bodies: MuJoCo gives a mocap body no velocity, so friction would never drag the
    object (PHYSICS.md). A deadbeat force servo drives each joint to its target every
    physics step. With MuJoCo's semi-implicit Euler step (v+ = v + dt a, x+ = x + dt v+)
    the force that lands the joint exactly on the target x* is

        f = m ((x* - x) / dt - v) / dt  (+ m g on z),

    and the contact forces of the object move a 1,000 kg robot by only F dt^2 / m (about
    5e-8 m per step for 200 N): the robots follow the commanded motion, whatever the
    object does, and drag it through friction. The servo is the model's own actuators
    (one affine ``general`` actuator per joint, gain kp = m / dt^2, bias -kp x - kv v
    with kv = m / dt, set point ``ctrl`` = x* + g dt^2 on z), so a step is one
    ``mj_step`` with no force computed in Python (:meth:`SlabScene.drive`).
Robot states (:mod:`mrs_convex.physics.record`)
    SUPPORT: the top is at ``top_height`` with friction μ. SLIDE: at ``top_height``,
    frictionless (the contact has ``condim = 1``: a normal force only). LOWERED: the top
    is servoed ``lower_depth`` below, out of contact. The robot tops have a higher geom
    ``priority`` than the object, so their friction and ``condim`` decide every
    robot-object contact, and switching a state is a change of two numbers in the model.
    Robots collide with the object only (not with each other: the kinematic layer keeps
    them apart); environment obstacles are not modelled (the object passes over them).
Contact
    Elliptic friction cone, ``impratio`` 1e-5, ``noslip_iterations`` 10, ``solref``
    (0.004, 1), time step 0.5 ms. MuJoCo's main solver is a convex relaxation of
    Coulomb friction: a contact sliding at speed v_t acquires a separating normal
    velocity of about μ v_t, so after the thesis's 0 -> 10 m/s velocity step the default
    settings (either cone, any ``solref``) throw the object up at about 4 m/s and drag it
    at about 100 m/s^2 = 20 μ g (measured). With ``impratio`` 1e-5 the main solver's
    friction is so soft that it only sets the normal forces (non-penetration), and the
    no-slip pass -- a hard-friction post-solve with those normal forces fixed -- applies
    Coulomb's law: an object on robots that jump to 10 m/s accelerates at 4.87-4.92 m/s^2
    (μ g = 4.905) and stays on them; a velocity step Δv slips Δv^2 / (2 μ g) within 1 %;
    static friction creeps about 1.7 mm/s under a steady 2.5 m/s^2 (tests/test_physics.py).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import DependencyError, InvalidInputError
from ..geometry import ConvexPolygon, as_points
from ..params import DynamicsParams
from .record import LOWERED, SLIDE

__all__ = [
    "GRAVITY",
    "INSTALL_HINT",
    "PhysicsSettings",
    "SlabScene",
    "quat_to_mat",
    "require_mujoco",
    "slab_inertia",
]

FloatArray = NDArray[np.float64]

#: Standard gravity, m/s^2 (MuJoCo's default gravity is (0, 0, -9.81)).
GRAVITY = 9.81
_MIN_MUJOCO = (3, 1)
INSTALL_HINT = 'pip install "mrs_convex[physics]"'


def require_mujoco() -> Any:
    """Import and return the ``mujoco`` module, or raise a :class:`DependencyError`.

    Raises
    ------
    DependencyError
        MuJoCo is not installed, or older than 3.1; the message says how to install it.
    """
    try:
        import mujoco
    except ImportError as exc:
        raise DependencyError(
            "the physics replay needs MuJoCo (the 'mujoco' package, >= 3.1), which is not "
            f"installed; install it with: {INSTALL_HINT}",
            extra="physics",
        ) from exc
    try:
        version = tuple(int(p) for p in str(mujoco.__version__).split(".")[:2])
    except ValueError:  # pragma: no cover - unusual version strings
        version = _MIN_MUJOCO
    if version < _MIN_MUJOCO:
        raise DependencyError(
            f"the physics replay needs MuJoCo >= 3.1, found {mujoco.__version__}; upgrade "
            f"with: {INSTALL_HINT}",
            extra="physics",
        )
    return mujoco


def _positive(obj: Any, *names: str, allow_zero: bool = False) -> None:
    for name in names:
        v = getattr(obj, name)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise InvalidInputError(f"{type(obj).__name__}.{name} must be a number, got {v!r}")
        if v < 0 or (v == 0 and not allow_zero):
            bound = ">= 0" if allow_zero else "> 0"
            raise InvalidInputError(f"{type(obj).__name__}.{name} must be {bound}, got {v!r}")


@dataclass(frozen=True, kw_only=True)
class PhysicsSettings:
    """Engine and model settings of the replay (PHYSICS.md: what was measured with them).

    Attributes
    ----------
    timestep
        MuJoCo time step, s (a logged 2 ms step is 4 physics steps).
    robot_mass
        Mass of each robot body, kg: heavy, so the object cannot push it off its path.
    thickness
        Thickness of the object's collision slab, m.
    solref
        Contact (time constant, damping ratio); the time constant must be >= 2 timesteps.
    noslip_iterations
        MuJoCo's no-slip post-solver iterations (reduce the creep of soft static friction).
    cone
        Friction cone, ``"elliptic"`` or ``"pyramidal"``.
    impratio
        MuJoCo's ratio of frictional to normal constraint impedance. The default 1e-5
        leaves friction to the no-slip pass (see the module docstring: Coulomb sliding
        without the convex model's separation).
    settle_time
        Time the object rests on the robots before the replay starts, s.
    lower_depth
        How far a LOWERED robot's top goes below the supporting height, m.
    top_height
        Height of the supporting tops above the ground, m (geometry only).
    """

    timestep: float = 0.0005
    robot_mass: float = 1000.0
    thickness: float = 0.03
    solref: tuple[float, float] = (0.004, 1.0)
    noslip_iterations: int = 10
    cone: Literal["pyramidal", "elliptic"] = "elliptic"
    impratio: float = 1e-5
    settle_time: float = 0.05
    lower_depth: float = 0.05
    top_height: float = 0.3

    def __post_init__(self) -> None:
        _positive(
            self, "timestep", "robot_mass", "thickness", "lower_depth", "top_height", "impratio"
        )
        _positive(self, "settle_time", allow_zero=True)
        sr = tuple(self.solref)
        if len(sr) != 2 or not all(isinstance(x, int | float) and x > 0 for x in sr):
            raise InvalidInputError(
                f"PhysicsSettings.solref must be two positive numbers, got {self.solref!r}"
            )
        if sr[0] < 2 * self.timestep:
            raise InvalidInputError(
                f"PhysicsSettings.solref time constant {sr[0]} must be >= 2 * timestep "
                f"({2 * self.timestep}) for a stable contact"
            )
        object.__setattr__(self, "solref", (float(sr[0]), float(sr[1])))
        it = self.noslip_iterations
        if isinstance(it, bool) or not isinstance(it, int) or it < 0:
            raise InvalidInputError(
                f"PhysicsSettings.noslip_iterations must be an integer >= 0, got {it!r}"
            )
        if it == 0 and self.impratio < 0.1:
            raise InvalidInputError(
                f"PhysicsSettings: impratio {self.impratio} leaves friction to the no-slip "
                "pass, so noslip_iterations must be > 0 (or raise impratio to MuJoCo's "
                "soft friction, 1.0)"
            )
        if self.cone not in ("pyramidal", "elliptic"):
            raise InvalidInputError(
                f"PhysicsSettings.cone must be 'pyramidal' or 'elliptic', got {self.cone!r}"
            )

    def as_dict(self) -> dict[str, Any]:
        """Plain dictionary (for logs)."""
        out = dataclasses.asdict(self)
        out["solref"] = list(self.solref)
        return out


def slab_inertia(polygon: ConvexPolygon, mass: float, thickness: float) -> FloatArray:
    """Inertia tensor (3, 3) about the centre of mass of a uniform prism of the polygon.

    Second moments of the polygon about its centroid c_o by Green's theorem over the
    counter-clockwise edges (x_i, y_i) -> (x_{i+1}, y_{i+1}), with a_i = x_i y_{i+1} -
    x_{i+1} y_i:

        S_xx = Σ a_i (x_i^2 + x_i x_{i+1} + x_{i+1}^2) / 12,
        S_yy = Σ a_i (y_i^2 + y_i y_{i+1} + y_{i+1}^2) / 12,
        S_xy = Σ a_i (x_i y_{i+1} + 2 x_i y_i + 2 x_{i+1} y_{i+1} + x_{i+1} y_i) / 24;

    then I = (m / A) [[S_yy, -S_xy, 0], [-S_xy, S_xx, 0], [0, 0, S_xx + S_yy]] plus
    m t^2 / 12 on I_xx and I_yy for the thickness t (which also makes the tensor satisfy
    the strict triangle inequality MuJoCo checks).
    """
    v = polygon.vertices - polygon.centroid
    x, y = v[:, 0], v[:, 1]
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    a = x * y1 - x1 * y
    area = 0.5 * float(np.sum(a))
    sxx = float(np.sum(a * (x * x + x * x1 + x1 * x1))) / 12.0
    syy = float(np.sum(a * (y * y + y * y1 + y1 * y1))) / 12.0
    sxy = float(np.sum(a * (x * y1 + 2 * x * y + 2 * x1 * y1 + x1 * y))) / 24.0
    k = mass / area
    extra = mass * thickness**2 / 12.0
    return np.array(
        [
            [k * syy + extra, -k * sxy, 0.0],
            [-k * sxy, k * sxx + extra, 0.0],
            [0.0, 0.0, k * (sxx + syy)],
        ]
    )


def quat_to_mat(quat: ArrayLike) -> FloatArray:
    """Rotation matrices of unit quaternions (w, x, y, z): (..., 4) -> (..., 3, 3)."""
    q = np.asarray(quat, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty((*q.shape[:-1], 3, 3))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - w * z)
    out[..., 0, 2] = 2 * (x * z + w * y)
    out[..., 1, 0] = 2 * (x * y + w * z)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - w * x)
    out[..., 2, 0] = 2 * (x * z - w * y)
    out[..., 2, 1] = 2 * (y * z + w * x)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def _num(x: float) -> str:
    return f"{float(x):.12g}"


def _mjcf(
    polygon: ConvexPolygon,
    n: int,
    r: float,
    dyn: DynamicsParams,
    cfg: PhysicsSettings,
) -> str:
    """The MJCF document of the scene (see the module docstring)."""
    rel = polygon.vertices - polygon.centroid
    k = rel.shape[0]
    verts = np.vstack([np.c_[rel, np.zeros(k)], np.c_[rel, np.full(k, cfg.thickness)]])
    vtext = " ".join(_num(c) for c in verts.ravel())
    inertia = slab_inertia(polygon, dyn.object_mass, cfg.thickness)
    full = " ".join(
        _num(inertia[i, j]) for i, j in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
    )
    solref = f"{_num(cfg.solref[0])} {_num(cfg.solref[1])}"
    robot_mass = _num(cfg.robot_mass)
    robot_inertia = _num(0.4 * cfg.robot_mass * r * r)
    robots = []
    for i in range(n):
        robots.append(
            f'    <body name="robot{i}">\n'
            f'      <inertial pos="0 0 0" mass="{robot_mass}" diaginertia="{robot_inertia} '
            f'{robot_inertia} {robot_inertia}"/>\n'
            f'      <joint name="robot{i}_x" type="slide" axis="1 0 0"/>\n'
            f'      <joint name="robot{i}_y" type="slide" axis="0 1 0"/>\n'
            f'      <joint name="robot{i}_z" type="slide" axis="0 0 1"/>\n'
            f'      <geom name="top{i}" type="sphere" size="{_num(r)}" '
            f'pos="0 0 {_num(cfg.top_height - r)}" contype="1" conaffinity="0" priority="1" '
            f'condim="3" friction="{_num(dyn.mu)} 0 0" solref="{solref}" mass="0"/>\n'
            f'      <site name="touch{i}" type="sphere" size="{_num(r + 0.002)}" '
            f'pos="0 0 {_num(cfg.top_height - r)}"/>\n'
            "    </body>"
        )
    kp = _num(cfg.robot_mass / cfg.timestep**2)
    kv = _num(cfg.robot_mass / cfg.timestep)
    servos = "".join(
        f'    <general name="robot{i}_{axis}" joint="robot{i}_{axis}" gainprm="{kp}" '
        f'biastype="affine" biasprm="0 -{kp} -{kv}"/>\n'
        for i in range(n)
        for axis in "xyz"
    )
    touch = "".join(f'    <touch name="touch{i}" site="touch{i}"/>\n' for i in range(n))
    return (
        '<mujoco model="mrs_convex slab">\n'
        f'  <option timestep="{_num(cfg.timestep)}" cone="{cfg.cone}" '
        f'impratio="{_num(cfg.impratio)}" '
        f'noslip_iterations="{cfg.noslip_iterations}" gravity="0 0 {-GRAVITY}"/>\n'
        f'  <asset>\n    <mesh name="slab" vertex="{vtext}"/>\n  </asset>\n'
        "  <worldbody>\n"
        f'    <body name="object" pos="0 0 {_num(cfg.top_height)}">\n'
        "      <freejoint/>\n"
        f'      <inertial pos="0 0 {_num(dyn.com_height)}" mass="{_num(dyn.object_mass)}" '
        f'fullinertia="{full}"/>\n'
        f'      <geom name="slab" type="mesh" mesh="slab" contype="0" conaffinity="1" '
        f'friction="{_num(dyn.mu)} 0 0" solref="{solref}" mass="0"/>\n'
        "    </body>\n" + "\n".join(robots) + "\n  </worldbody>\n"
        f"  <actuator>\n{servos}  </actuator>\n"
        f"  <sensor>\n{touch}  </sensor>\n</mujoco>\n"
    )


class SlabScene:
    """A MuJoCo scene of one object on ``n`` robots; stepped by :meth:`advance`.

    Parameters
    ----------
    polygon
        The object (its shape; the scene places it with :meth:`reset`).
    n
        Number of robots.
    r
        Radius of the robots' supporting tops, m.
    dynamics, settings
        :class:`~mrs_convex.params.DynamicsParams`, :class:`PhysicsSettings` (defaults if ``None``).

    Raises
    ------
    DependencyError
        MuJoCo is not installed.
    InvalidInputError
        Bad polygon, robot count or radius.
    """

    def __init__(
        self,
        polygon: ConvexPolygon,
        n: int,
        r: float,
        dynamics: DynamicsParams | None = None,
        settings: PhysicsSettings | None = None,
    ) -> None:
        mujoco = require_mujoco()
        if not isinstance(polygon, ConvexPolygon):
            raise InvalidInputError(f"polygon must be a geometry.ConvexPolygon, got {polygon!r}")
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise InvalidInputError(f"n (robots) must be an integer >= 1, got {n!r}")
        if isinstance(r, bool) or not isinstance(r, int | float) or not 0 < r < 10:
            raise InvalidInputError(f"r (robot radius) must be in (0, 10) m, got {r!r}")
        self.dynamics = DynamicsParams() if dynamics is None else dynamics
        self.settings = PhysicsSettings() if settings is None else settings
        if not isinstance(self.dynamics, DynamicsParams):
            raise InvalidInputError(f"dynamics must be a DynamicsParams, got {dynamics!r}")
        if not isinstance(self.settings, PhysicsSettings):
            raise InvalidInputError(f"settings must be a PhysicsSettings, got {settings!r}")
        if self.settings.top_height <= r:
            raise InvalidInputError(
                f"PhysicsSettings.top_height ({self.settings.top_height}) must exceed r ({r})"
            )
        self._mj = mujoco
        self.polygon = polygon
        self.n = n
        self.r = float(r)
        self.xml = _mjcf(polygon, n, self.r, self.dynamics, self.settings)
        try:
            self.model = mujoco.MjModel.from_xml_string(self.xml)
        except ValueError as exc:  # the compiler's message, e.g. a degenerate mesh
            raise InvalidInputError(f"MuJoCo rejected the scene: {exc}") from exc
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.object_body = m.body("object").id
        self.object_geom = m.geom("slab").id
        self.top_geoms = np.array([m.geom(f"top{i}").id for i in range(n)])
        self.robot_of_geom = np.full(m.ngeom, -1, dtype=int)
        self.robot_of_geom[self.top_geoms] = np.arange(n)
        q0 = m.jnt_qposadr[m.joint("robot0_x").id]
        v0 = m.jnt_dofadr[m.joint("robot0_x").id]
        # the robots' joints are consecutive (x, y, z per robot) after the free joint
        self._qs = slice(int(q0), int(q0) + 3 * n)
        self._vs = slice(int(v0), int(v0) + 3 * n)
        self._mass = np.array([m.body_mass[m.body(f"robot{i}").id] for i in range(n)])
        self._state = np.full(n, -1, dtype=np.int8)
        self.steps = 0  # physics steps taken

    # -- state ------------------------------------------------------------------------
    def set_state(self, state: ArrayLike) -> None:
        """Apply the robot states (n,) to the contacts: friction μ, or none (SLIDE)."""
        s = np.asarray(state, dtype=np.int8)
        changed = np.flatnonzero(s != self._state)
        for i in changed:
            g = self.top_geoms[i]
            slide = s[i] == SLIDE
            self.model.geom_friction[g, 0] = 0.0 if slide else self.dynamics.mu
            self.model.geom_condim[g] = 1 if slide else 3
        self._state = s.copy()

    def _heights(self, state: NDArray[np.int8]) -> FloatArray:
        return np.where(state == LOWERED, -self.settings.lower_depth, 0.0)

    def reset(self, centroid: ArrayLike, robots: ArrayLike, state: ArrayLike) -> None:
        """Place the object flat and at rest with c_o over ``centroid``; robots at ``robots``.

        Then let it settle for ``settings.settle_time`` with the robots held still.
        """
        q = as_points(robots, "robots", allow_empty=False)
        if q.shape[0] != self.n:
            raise InvalidInputError(f"robots must have {self.n} rows, got {q.shape[0]}")
        s = np.asarray(state, dtype=np.int8)
        d = self.data
        self._mj.mj_resetData(self.model, d)
        c = np.asarray(centroid, dtype=float)
        d.qpos[0:3] = (c[0], c[1], self.settings.top_height)
        d.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
        z = self._heights(s)
        d.qpos[self._qs] = np.c_[q, z].ravel()
        self.set_state(s)
        self._mj.mj_forward(self.model, d)
        steps = round(self.settings.settle_time / self.settings.timestep)
        if steps:
            self.advance(q, q, s, steps)

    # -- stepping ---------------------------------------------------------------------
    def servo_targets(
        self,
        q_from: FloatArray,
        q_to: FloatArray,
        state: ArrayLike,
        steps: ArrayLike,
        *,
        v_from: FloatArray | None = None,
        v_to: FloatArray | None = None,
        durations: ArrayLike | None = None,
    ) -> FloatArray:
        """The servo's set points (the ``ctrl`` rows) of K consecutive intervals, vectorised.

        Interval k moves the robots from ``q_from[k]`` to ``q_to[k]`` ((K, n, 2) or
        (n, 2) for one interval) in ``steps[k]`` physics steps, in the robot state
        ``state`` (n,) (which sets the tops' heights). Without velocities the path is
        linear (a constant velocity over the interval, as the kinematic model
        integrates it). With node velocities ``v_from``, ``v_to`` (same shape as the
        positions) and the intervals' ``durations`` T it is the cubic Hermite segment

            p(s) = h00(s) q0 + h10(s) T v0 + h01(s) q1 + h11(s) T v1,   s = j / steps,
            h00 = 2s^3 - 3s^2 + 1, h10 = s^3 - 2s^2 + s, h01 = -2s^3 + 3s^2, h11 = s^3 - s^2,

        which passes through both samples with the given velocities (at s = 1 exactly
        ``q1``). The z set points carry the servo's weight term g dt^2 (module
        docstring). Returns (sum(steps), 3 n): row j is the set point of physics step j.
        """
        q0 = np.asarray(q_from, dtype=float).reshape(-1, self.n, 2)
        q1 = np.asarray(q_to, dtype=float).reshape(q0.shape)
        K = q0.shape[0]
        st = np.broadcast_to(np.asarray(steps, dtype=np.int64).reshape(-1), (K,))
        if np.any(st < 1):
            raise InvalidInputError(f"every interval needs >= 1 physics step, got {st.tolist()}")
        z = np.broadcast_to(self._heights(np.asarray(state, dtype=np.int8)), (K, self.n))
        p0 = np.concatenate((q0, z[..., None]), axis=2).reshape(K, 3 * self.n)
        p1 = np.concatenate((q1, z[..., None]), axis=2).reshape(K, 3 * self.n)
        if v_from is None or v_to is None:
            m0 = m1 = p1 - p0
        else:
            dt = self.settings.timestep
            span = (
                st * dt
                if durations is None
                else np.broadcast_to(np.asarray(durations, dtype=float).reshape(-1), (K,))
            )
            zero = np.zeros((K, self.n, 1))
            vel0 = np.asarray(v_from, dtype=float).reshape(K, self.n, 2)
            vel1 = np.asarray(v_to, dtype=float).reshape(K, self.n, 2)
            m0 = (np.concatenate((vel0, zero), axis=2) * span[:, None, None]).reshape(K, -1)
            m1 = (np.concatenate((vel1, zero), axis=2) * span[:, None, None]).reshape(K, -1)
        idx = np.repeat(np.arange(K), st)
        first = np.repeat(np.cumsum(st) - st, st)
        s1 = ((np.arange(idx.size) - first + 1) / st[idx])[:, None]
        s2, s3 = s1 * s1, s1 * s1 * s1
        target = (
            (2 * s3 - 3 * s2 + 1) * p0[idx]
            + (s3 - 2 * s2 + s1) * m0[idx]
            + (-2 * s3 + 3 * s2) * p1[idx]
            + (s3 - s2) * m1[idx]
        )
        target[:, 2::3] += GRAVITY * self.settings.timestep**2
        return target

    def drive(
        self,
        targets: FloatArray,
        marks: ArrayLike | None = None,
        on_mark: Any = None,
    ) -> int:
        """Step the engine once per row of ``targets`` (the servo's set points).

        ``marks`` are step counts (increasing, 1-based) after which ``on_mark(i)`` is
        called with the mark's index; if it returns True the drive stops there.
        Returns the number of physics steps taken.
        """
        mj, m, d = self._mj, self.model, self.data
        step = mj.mj_step
        ctrl = d.ctrl
        rows = np.ascontiguousarray(targets, dtype=float)
        if marks is None or on_mark is None:
            for row in rows:
                ctrl[:] = row
                step(m, d)
            self.steps += rows.shape[0]
            return rows.shape[0]
        j = 0
        for i_mark, end in enumerate(int(x) for x in np.asarray(marks).reshape(-1)):
            while j < end:
                ctrl[:] = rows[j]
                step(m, d)
                j += 1
            if on_mark(i_mark):
                break
        self.steps += j
        return j

    def advance(
        self,
        q_from: FloatArray,
        q_to: FloatArray,
        state: NDArray[np.int8],
        steps: int,
        *,
        v_from: FloatArray | None = None,
        v_to: FloatArray | None = None,
        duration: float | None = None,
    ) -> None:
        """Move the robots from ``q_from`` to ``q_to`` (n, 2) in ``steps`` physics steps.

        One interval of :meth:`servo_targets` (linear, or the Hermite segment with node
        velocities ``v_from``, ``v_to`` over ``duration``), in robot state ``state``;
        every physics step the deadbeat servo (module docstring) lands each robot on its
        target.
        """
        self.set_state(state)
        targets = self.servo_targets(
            q_from,
            q_to,
            state,
            steps,
            v_from=v_from,
            v_to=v_to,
            durations=None if duration is None else [float(duration)],
        )
        self.drive(targets)

    # -- measurements -----------------------------------------------------------------
    def object_pose(self) -> tuple[FloatArray, FloatArray]:
        """(3,) position of the object frame's origin (c_o on the bottom face), (3, 3) R.

        From the free joint's ``qpos`` (position, unit quaternion): the pose after the
        last step. (``data.xpos`` / ``xmat`` are computed at the *start* of a step and
        lag it by one time step.)
        """
        qp = self.data.qpos
        return qp[0:3].copy(), quat_to_mat(qp[3:7])

    def com_height(self) -> float:
        """Height of the object's centre of mass above the ground, m (after the last step)."""
        qp = self.data.qpos
        x, y = qp[4], qp[5]
        return float(qp[2] + (1.0 - 2.0 * (x * x + y * y)) * self.dynamics.com_height)

    def touching(self) -> NDArray[np.bool_]:
        """(n,) whether each robot's top presses on the object (as of the last step).

        A ``touch`` sensor per robot (a site around its top): the normal force of the
        contacts there is > 0. The robots touch nothing but the object.
        """
        return self.data.sensordata[: self.n] > 0.0

    def support_gaps(self) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Gap between each robot's top and the object's bottom face, and footprint flags.

        For a sphere top of centre p and radius r under the bottom plane (origin o,
        unit normal n = R e_z), the gap is (o - p) . n - r (negative: the contact is
        compressed). ``inside`` says whether the foot of p on that plane lies within the
        object's polygon.

        Returns
        -------
        gap
            (n,) m.
        inside
            (n,) bool.
        """
        pos, rot = self.object_pose()
        gap, inside = self.gaps_of(pos[None], rot[None], self.robot_positions()[None])
        return gap[0], inside[0]

    def gaps_of(
        self, pos: FloatArray, rot: FloatArray, robots: FloatArray
    ) -> tuple[FloatArray, NDArray[np.bool_]]:
        """:meth:`support_gaps` of K recorded poses at once.

        ``pos`` (K, 3) and ``rot`` (K, 3, 3) the object's poses, ``robots`` (K, n, 3) the
        robots' joint positions; returns gap (K, n), m, and inside (K, n).
        """
        centres = robots.copy()
        centres[..., 2] += self.settings.top_height - self.r
        local = np.einsum("kij,kni->knj", rot, centres - pos[:, None, :])  # R^T (p - o)
        gap = -local[..., 2] - self.r
        flat = local[..., :2].reshape(-1, 2) + self.polygon.centroid
        d = flat @ self.polygon.inward_normals.T - self.polygon.offsets
        inside = (np.min(d, axis=1) >= -1e-9).reshape(gap.shape)  # as contains()
        return gap, inside

    @property
    def joint_slice(self) -> slice:
        """Where the robots' joints (x, y, z per robot) are in ``qpos``."""
        return self._qs

    def robot_positions(self) -> FloatArray:
        """(n, 3) joint positions (x, y, z offset) of the robots."""
        return self.data.qpos[self._qs].reshape(self.n, 3).copy()
