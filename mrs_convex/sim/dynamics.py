r"""The dynamic motion model of the kernel: velocity state, limits, rest (beyond the thesis).

The thesis applies every IAPF command at once (the kinematic model: 0 -> 10 m/s in one
2 ms step). With :class:`~mrs_convex.params.DynamicsParams` enabled the robots have
velocity state :math:`v_{k-1}` (the velocity applied at the previous step; a run starts
at rest, :math:`v_{-1} = 0`) and the command of step k is the next velocity
:math:`u_k`, with acceleration :math:`a_k = (u_k - v_{k-1}) / \Delta t`.

What the loop does with it (:func:`mrs_convex.sim.simulate`, ``dynamics=``):

1. **Desired velocity.** The IAPF output :math:`u_{des}` is capped by the braking
   envelope :math:`\|u_{des}\| \le \sqrt{2\, a_{env}\, d}` with d the distance of the
   controlled point from the active goal (the real one, or the temporary target it heads
   for: reached within ``temp_tol`` at :math:`\le \sqrt{2 a_{env} temp\_tol}`, so it can
   turn to the next waypoint) and then by the turn-rate cap of
   :meth:`MotionModel.follow`; :math:`a_{env} = a_b / 2`
   (:attr:`MotionModel.envelope_accel`): a robot at that speed can stop at the goal
   with half its braking authority, the rest stays for the filter's barriers. Without
   it a robot at 10 m/s under a 3 m/s^2 drive would overshoot by v^2 / (2 a) = 17 m.
2. **Limits.** With the safety filter on, the filter's dynamic rows do it
   (``SafetyFilter.filter_*(..., v_prev=, dynamics=)``: friction and drive polygons, ZMP,
   braking-aware barriers, status ``"brake"``). With the filter off the limits are
   still enforced, without barriers: :meth:`MotionModel.limit` scales the acceleration
   by the largest :math:`s \in [0, 1]` with :math:`s\,a` inside the disc of the polygon
   inradius :math:`a_b` and inside every ZMP row :math:`n_e^\top a \le (g/h)(d_e -
   \delta)`. Both sets are convex and contain :math:`a = 0` (when the ZMP holds at rest),
   so :math:`s\,a` satisfies them; if the centroid is already within :math:`\delta` of
   the hull edge, :math:`s = 0` (keep the velocity).
3. **Rest.** A goal is reached when the position is within ``motion.goal_tol`` AND the
   speed is at most :attr:`MotionModel.rest_speed` :math:`= a_b\,\Delta t`: the stop of
   the final row (command zero) is then itself a step within the limits.
4. **Logs.** Per step: the applied velocity, the acceleration norm, friction use
   :math:`\|a\|/(\mu g)` (the object's robots; 0 for a repositioning robot, which slides
   under the object and carries no horizontal force, PHYSICS.md item 5), the ZMP margin
   :math:`\min_e d_e - (h/g)\, n_e^\top a` (transport; ``inf`` otherwise) and drive use
   :math:`\|a\|/a_{drive}`. Monitors (:mod:`mrs_convex.sim.monitors`:
   ``FrictionUse``, ``ZmpMargin``, ``DriveUse``) turn them into violation records.

Here :math:`a_b = R \cos(\pi / N)`, the inradius of the N-gon inscribed in the disc of
radius :math:`R = \min(\eta \mu g, a_{drive})` (transport: the object feels the common
acceleration) or :math:`R = a_{drive}` (a repositioning robot).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import InvalidInputError
from ..geometry import ConvexPolygon, convex_hull
from ..params import DynamicsParams

__all__ = ["MotionModel", "limit_steps"]

FloatArray = NDArray[np.float64]


class MotionModel:
    """Velocity state and the dynamic limits of one run.

    Parameters
    ----------
    dynamics
        Enabled :class:`~mrs_convex.params.DynamicsParams`.
    dt
        Time step, s.
    carries
        The command moves the object (transport: friction and ZMP apply) or not (a
        repositioning robot: drive limit only).
    """

    def __init__(self, dynamics: DynamicsParams, dt: float, *, carries: bool) -> None:
        if not isinstance(dynamics, DynamicsParams):
            raise InvalidInputError(
                f"dynamics must be DynamicsParams, got {type(dynamics).__name__}"
            )
        self.params = dynamics
        self.dt = float(dt)
        self.carries = bool(carries)
        d = dynamics
        radius = min(d.friction_accel, d.drive_accel) if carries else d.drive_accel
        #: a_b, the polygon inradius: the acceleration every direction allows, m/s^2.
        self.a_b = radius * math.cos(math.pi / d.polygon_sides)
        #: a_env = a_b / 2, the deceleration the braking envelope plans with, m/s^2.
        self.envelope_accel = 0.5 * self.a_b
        #: a_b dt: the speed below which a robot at its goal counts as at rest, m/s.
        self.rest_speed = self.a_b * self.dt
        self._mu_g = d.mu * d.gravity
        self._ratio = d.gravity / d.com_height  # g / h, 1/s^2
        self._hull_key: FloatArray | None = None
        # follow(): the last (desired, point, goal) and the speed cap, m/s
        self._follow: tuple[FloatArray | None, FloatArray, FloatArray] | None = None
        self._cap = math.inf
        self._hull: tuple[FloatArray, FloatArray] | None = None

    # -- step 1: the braking envelope --------------------------------------------------
    def envelope(self, desired: FloatArray, distance: float) -> FloatArray:
        r"""``desired`` capped at :math:`\sqrt{2 a_{env} d}` (d: distance to the goal)."""
        cap = math.sqrt(2.0 * self.envelope_accel * max(distance, 0.0))
        speed = float(np.sqrt(np.dot(desired.ravel(), desired.ravel())))
        if speed <= cap:
            return desired
        return desired * (cap / speed)

    # -- step 1b: a desired velocity a bounded-acceleration robot can follow ---------------
    def follow(self, desired: FloatArray, point: FloatArray, goal: FloatArray) -> FloatArray:
        r"""``desired`` capped at the speed at which the robot can follow its direction.

        The desired velocity is a field :math:`w(q)` (the IAPF output after the
        envelope). A robot following its direction :math:`\hat w` at speed c turns at
        the rate :math:`c\, \kappa` with :math:`\kappa = \|d\hat w / ds\|` (1/m, per metre
        travelled), which needs the centripetal acceleration :math:`c^2 \kappa`; it can
        follow only while :math:`c^2 \kappa \le a_{env}`. (The magnitude of w is the
        envelope's business: along it the deceleration is :math:`a_{env}` by
        construction.) Near obstacles the repulsion of Eq. 3.9 / 4.2 (steep, and scaled
        by :math:`\rho_{att}^n`) turns :math:`\hat w` around within centimetres: at 1 m/s
        the robot would need tens of m/s^2, overshoots and circles in the trap (a limit
        cycle no stall test sees) or bounces along the barrier. So the speed is capped
        at :math:`c_k = \min(\sqrt{a_{env} / \kappa_k},\ c_{k-1} + a_{env} \Delta t)` with
        :math:`\kappa_k = \|\hat w_k - \hat w_{k-1}\| / \|q_k - q_{k-1}\|` measured on the
        last step (no extra field evaluation); the cap rises no faster than the robot can
        accelerate. At a trap :math:`\hat w` flips, the cap drops, the robot settles and
        the stall test sees it. A change of the active goal (a temporary target taken or
        dropped) is not a property of the field: that step does not update
        :math:`\kappa`.
        """
        q = np.asarray(point, dtype=float)
        w = np.asarray(desired, dtype=float).ravel()
        speed = float(np.sqrt(np.dot(w, w)))
        unit = w / speed if speed > 0.0 else None
        prev = self._follow
        cap = self._cap
        if prev is not None:
            u0, q0, g0 = prev
            cap = cap + self.envelope_accel * self.dt
            moved = float(np.sqrt(np.dot(q - q0, q - q0)))
            if moved > 1e-9 and unit is not None and u0 is not None and np.array_equal(goal, g0):
                du = unit - u0
                turn = float(np.sqrt(np.dot(du, du)))
                if turn > 0.0:
                    cap = min(cap, math.sqrt(self.envelope_accel * moved / turn))
        self._follow = (unit, q.copy(), np.array(goal, dtype=float))
        self._cap = cap
        if speed <= cap:
            return desired
        return desired * (cap / speed)

    # -- the ZMP rows of the support hull ------------------------------------------------
    def zmp_rows(
        self, positions: FloatArray, centroid: FloatArray
    ) -> tuple[FloatArray, FloatArray] | None:
        """Inward normals (k, 2) and depths d_e (k,) of c_o in the supports' hull.

        ``None`` for a repositioning robot or fewer than three non-collinear supports.
        Cached on the supports relative to c_o: a rigid translation keeps the hull, and
        the Euler steps of the robots and of c_o differ only by rounding (a relative
        layout within ``1e-9`` m of the cached one reuses it; the rows then err by at most
        that much, far below ``zmp_margin``).
        """
        if not self.carries:
            return None
        rel = np.asarray(positions, dtype=float) - centroid
        key = self._hull_key
        if key is None or key.shape != rel.shape or float(np.abs(rel - key).max()) > 1e-9:
            idx = convex_hull(rel)
            val = None
            if idx.size >= 3:
                try:
                    hull = ConvexPolygon(rel[idx])
                except InvalidInputError:  # a sliver: no ZMP rows (as the filter does)
                    hull = None
                if hull is not None:
                    val = (hull.inward_normals, -hull.offsets)
            self._hull_key, self._hull = rel, val
        return self._hull

    # -- step 2 without the filter: scale the acceleration into the limits ---------------
    def limit(
        self, v_prev: FloatArray, desired: FloatArray, positions: FloatArray, centroid: FloatArray
    ) -> FloatArray:
        r"""The next velocity :math:`v + s (u_{des} - v)` with the largest admissible s.

        :math:`s = \min(1, a_b / \|a\|, \min_{e: n_e^\top a > 0} r_e / n_e^\top a)` with
        :math:`r_e = (g/h)(d_e - \delta)` (``s = 0`` when some :math:`r_e < 0`).
        """
        a = (desired - v_prev) / self.dt
        na = float(np.sqrt(np.dot(a.ravel(), a.ravel())))
        s = 1.0 if na <= self.a_b else self.a_b / na
        rows = self.zmp_rows(positions, centroid)
        if rows is not None and na > 0.0:
            normals, depth = rows
            rhs = self._ratio * (depth - self.params.zmp_margin)
            proj = normals @ a
            if np.any(rhs < 0.0):
                s = 0.0
            else:
                pos = proj > 0.0
                if np.any(pos):
                    s = min(s, float(np.min(rhs[pos] / proj[pos])))
        if s >= 1.0:
            return desired
        return v_prev + s * (desired - v_prev)

    # -- step 4: what a step did -----------------------------------------------------------
    def measure(
        self, v_prev: FloatArray, command: FloatArray, positions: FloatArray, centroid: FloatArray
    ) -> tuple[float, float, float, float]:
        """(|a| m/s^2, friction use |a|/(mu g), ZMP margin m, drive use |a|/a_drive)."""
        a = (command - v_prev) / self.dt
        na = float(np.sqrt(np.dot(a.ravel(), a.ravel())))
        zmp = math.inf
        rows = self.zmp_rows(positions, centroid)
        if rows is not None:
            normals, depth = rows
            zmp = float(np.min(depth - (normals @ a) / self._ratio))
        friction = na / self._mu_g if self.carries else 0.0
        return na, friction, zmp, na / self.params.drive_accel


def limit_steps(
    traj: object,
    dynamics: DynamicsParams,
    dt: float,
    *,
    carries: bool,
    tol: float = 1e-6,
    v0: ArrayLike | None = None,
) -> dict[str, int]:
    """Steps of a run over the friction, ZMP and drive limits, kinematic or dynamic.

    The velocity applied at row k is ``command[k]`` (row -1: rest), so
    ``a_k = (command[k] - command[k-1]) / dt`` for both motion models: a kinematic run's
    instant velocity changes are counted by the same rule as a dynamic run's. Row k is
    over the friction limit when ``|a_k| > mu g`` (transport: the object slides; the
    dynamic model keeps ``eta mu g``, below it), over the drive limit
    when ``|a_k| > a_drive``, over the ZMP limit when the ZMP ``c_o - (h/g) a_k`` lies
    outside the support hull (transport; the hull of row 0, kept by the rigid
    translation). The last row of a failed or stopped run integrates nothing and is not
    counted (a stop in motion hands its velocity on; a braked stop's last row is at rest);
    ``v0`` is the velocity before row 0 (default rest; pass it for a leg that starts in
    motion);
    ``tol`` is relative (and absolute, m/s^2 and m) slack for the QP's verification.

    Parameters
    ----------
    traj
        A :class:`~mrs_convex.sim.Trajectory`.
    dynamics
        The limits to count against (the defaults for a kinematic run).
    dt
        Its time step, s.
    carries
        The command moves the object (transport) or one robot under it.

    Returns
    -------
    dict
        ``friction_steps``, ``zmp_steps``, ``drive_steps``.
    """
    cmd = np.asarray(traj.command, dtype=float)  # type: ignore[attr-defined]
    out = {"friction_steps": 0, "zmp_steps": 0, "drive_steps": 0}
    if cmd.shape[0] == 0:
        return out
    if getattr(traj, "status", None) in ("failed", "stopped"):
        cmd = cmd[:-1]
        if cmd.shape[0] == 0:
            return out
    first = np.zeros((1, cmd.shape[1])) if v0 is None else np.asarray(v0, float).reshape(1, -1)
    prev = np.vstack([first, cmd[:-1]])
    a = (cmd - prev) / dt
    na = np.sqrt(np.add.reduce(a * a, axis=1))
    out["drive_steps"] = int(np.sum(na > dynamics.drive_accel * (1 + tol) + tol))
    if carries:
        f_lim = dynamics.mu * dynamics.gravity
        out["friction_steps"] = int(np.sum(na > f_lim * (1 + tol) + tol))
        model = MotionModel(dynamics, dt, carries=True)
        pos = np.asarray(traj.positions, dtype=float)  # type: ignore[attr-defined]
        cen = np.asarray(traj.centroid, dtype=float)  # type: ignore[attr-defined]
        rows = model.zmp_rows(pos[0], cen[0])
        if rows is not None:
            normals, depth = rows
            margin = np.min(depth[None, :] - (a @ normals.T) / model._ratio, axis=1)
            out["zmp_steps"] = int(np.sum(margin < -tol))
    return out
