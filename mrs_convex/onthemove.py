r"""Reconfiguration on the move: survivors take their new spots while the object keeps
moving (beyond the thesis: Sec. 6.2, "reconfiguration ... without mission suspension").

The thesis pauses the transport at a severe fault, repositions the survivors one by one
under the still object (Sec. 3.5-3.6) and resumes (ch. 4). :func:`transition` replaces
the pause by a *transitional formation*: the object keeps moving toward its waypoint
while the survivors reposition under it. ``run_mission(..., reconfigure="on_the_move")``
runs it (``"pause"``, the thesis's sequence, stays the default of the package and of
``paper_repro``).

The model
---------
* **A failed robot** stops where it is (its drives fail) and lowers at once: it no
  longer supports the object and becomes an obstacle ``"robot k"`` *fixed in the world*.
  The object passes over it (obstacles are lower than the object, Sec. 3.3); the
  survivors must keep ``rho`` (the safety clearance, default rho_c) from it. (A stopped
  robot that kept supporting a moving object would drag it by friction; lowering is the
  only model in which the fault does not brake the object.)
* **New spots** come from Eq. 3.2 in the object's frame with the failed robots excluded
  (they do not stay under the object, so Eq. 3.1 has nothing to keep clear of), assigned
  by the Hungarian method (Eq. 3.3-3.4). Positions below are relative to c_o. (A spot
  can be unreachable where the object stops, within rho of a failed robot or obstacle
  under it there: the object then goes on to its next waypoint; at the last one, a robot
  still waiting to move is left to the still object's stage, which keeps the spots clear
  (Eq. 3.1), while a mover already pinned there stalls the transition (``STALL_TIME``),
  which then pauses; see "Waypoints on the way".)
* **Carriers and movers.** A survivor that is not repositioning moves with the object
  (no slip): it *carries*. The survivor that repositions (the *mover*) slides under the
  object without friction and still supports it (the thesis's assumption; PHYSICS.md
  item 5): it carries load but transmits no horizontal force. So the horizontal force
  that accelerates the object comes only from the carriers.
* **No slip with the carriers' load (the bound).** Let n_i >= 0 be the normalised normal
  loads (sum 1). Vertical and moment equilibrium of the object under a horizontal
  acceleration a (height h of the centre of mass, ZMP z = c_o - (h/g) a) read
  sum_i n_i p_i = z, i.e. the loads are a convex combination of the supports that
  reproduces the ZMP. With more than three supports this is indeterminate; the movers'
  share is at most

  .. math::
      \lambda^* = \max \sum_{j \in M} n_j \quad\text{s.t.}\quad n \ge 0,\ \sum_i n_i = 1,
      \ \sum_i n_i p_i \in Z,\ p_j \in B_j\ (j \in M),

  where Z is the regular K-gon circumscribing the disc of radius rho_z = h eta mu
  about c_o (every ZMP the limit below allows: |a| <= eta mu g) and B_j a box of
  half-size ``LOAD_BOX`` (the first one ahead of the mover; rows keep it inside, so the
  bound holds for every position it reaches; as it nears a face the box is renewed,
  centred on it and at least as large as its braking path, see the rates below). With
  y_j = n_j p_j the constraint p_j in B_j is linear (lo n_j <= y_j <= hi n_j), so
  lambda* is a small LP (``scipy.optimize.linprog``, :func:`mover_load_bound`). The
  carriers then hold at least (1 - lambda*) m g, their friction at most
  mu (1 - lambda*) m g, and the object cannot slip on them if

  .. math:: \|a\| \le \eta\, \mu\, g\, \phi, \qquad \phi = 1 - \lambda^*,

  (with f_i = m a n_i / sum_C n the friction each carrier needs is within its cone).
* **No yaw.** With the mover frictionless the carriers' friction must also make no yaw
  moment about the centre of mass, sum_C p_i x f_i = 0 (two carriers on one side of
  c_o cannot: the object turns; issue 16's MuJoCo missions 30, 47, 63). Each box's phi
  is therefore :func:`carry.acceleration_bound`: the largest share r such that the
  filter's friction polygon of radius eta mu g r lies in the accelerations whose
  friction forces exist in the cones mu n_i m g with that zero moment (the radial
  capacity by duality, a 2-D convex problem per load distribution), over the
  carriers' *compliant* loads (equal vertical springs under a rigid object: the loads
  of a plane, ``CARRY_LOADS``) for the ZMP in the disc of radius rho_z phi (its fixed
  point) and the mover at its box's corners, capped by 1 - lambda*. The worst case
  over every statically admissible load distribution (``carry.carry_bound(...,
  "worst")``) is 0 whenever one carrier and the mover could hold the object alone, i.e.
  in most formations; the compliant model is what MuJoCo's contacts do (module
  :mod:`mrs_convex.carry` for the derivation and what it assumes).
* **Balance (ZMP) with a moving support.** Every ZMP the object can have lies within
  rho_z phi of c_o; the mover is kept where the disc of radius
  r_d = rho_z phi + delta (delta = ``DynamicsParams.zmp_margin``) stays inside the hull
  of all supports. For each vertex z_k of the K-gon circumscribing that disc outside
  conv(others), "z_k in conv(others + p)" is a cone in p (Sec. 3.5 made exact,
  :func:`geometry.balance_halfplanes`); their intersection is convex, so a straight
  segment between two admissible positions is admissible and the rows are linear.

Control (one QP per step)
-------------------------
Decision vector x = (v, u / kappa): the object's next velocity (= the carriers') and the
mover's next velocity *relative to the object*, scaled (its world velocity is v + u).
Nominal: v_nom = F_object of Eq. 4.1-4.3 (carriers, toward the waypoint; environment
obstacles and failed robots repel), capped by the braking envelope sqrt(2 a_env d);
u_nom = the mover's IAPF (Eq. 3.11) in the object's frame (obstacles: the other
survivors, the failed robots and the environment obstacles, all relative to c_o), capped
by an envelope (and following it within ``APPROACH`` of the spot). Rows, all linear in x
(the safety filter's machinery, :meth:`SafetyFilter._run_dynamic`, its verification and
its brake fallback):

* friction polygon |a_v| <= eta mu g phi (or the drive limit when smaller); the ZMP
  rows of the hull of the current supports (:class:`~mrs_convex.barriers.ZmpLimit`);
* the mover's drive polygon on its world acceleration a_v + a_u;
* braking-aware barriers (:class:`~mrs_convex.barriers.BrakingBarrier`): carriers clear
  of environment obstacles and failed robots (world-fixed; Jacobian (g, 0)), the mover
  clear of them ((g, kappa g): its world displacement is the sum of both braking paths),
  clear of every carrier, inside the object and inside the ZMP-disc cone ((0, kappa g):
  rows in the object's frame).

* the mover inside its load box ((0, kappa I) rows);
* per block an acceleration polygon of radius ``RATE_CAP`` a_b (1.4 a_b; the friction
  polygon's radius is the smaller of the two): the braking rows are recursively feasible
  only if no block changes by more than sqrt(2) a_b dt in a step (the slack of their
  linearisation, :class:`~mrs_convex.barriers.BrakingBarrier`); the relative block could
  otherwise change by (a_drive + R_obj) dt, and the braking command then broke the next
  step's rows (status ``"brake"``, which also stops the object);
* at the step a mover hands off (it carries from then on): its drive polygon about its
  last world velocity v + u on the object's next velocity.

The transition's barrier rows are *not* direction-aware (``_Linear.direction_aware``):
they charge the whole braking path whatever the direction of motion. The direction-aware
form bounds the path's cost on the step's velocity disc by a constant whose slack is
first order in the step (about r |v| / a_b, millimetres against rows divided by dt), so
the braking command missed the next step's row and the QP fell to ``"brake"`` for a
third of the steps of the paper_repro variant (the object stopping each time); the
plain form has second-order slack and keeps the brake command feasible.

The friction, drive and ZMP limits are lowered by the QP's verification slack
(``verify_tol / dt``: a verified answer may miss a facet by ``verify_tol``).

The filter's braking policy brakes every block at one rate a_b <= min(the object's
friction inradius, the ZMP braking limit, half the drive inradius); the scale
kappa = a_drive_in / a_b - 1 makes the relative velocity brake at kappa a_b, so the
mover's world braking a_b + kappa a_b stays within its drive. When no command satisfies
every row the filter brakes both along their velocities (status ``"brake"``; never an
unchecked command).

**The rates stay fixed for a whole move.** A braking-aware row promises that braking at
*this step's* rates from the next state keeps it; if a_b or kappa a_b changed at the next
step, the promise (and the brake fallback) no longer holds. So a_b and kappa are set when
a move starts and kept until it ends: phi is the smallest bound of the boxes of
half-size ``PATH_BOX`` along the straight move (:meth:`TransitionController._bound`), the
box rows keep the mover where that phi holds, and a renewed box is accepted only if its
bound is at least phi or gives the same rates (else the mover is *held*: it stops
relative to the object, carries, and re-queues to start afresh). The cone keeps the disc
rho_z phi + delta in the support hull, so the ZMP braking limit stays above a_b. Without a
mover the object brakes at the transport leg's rate (the whole drive inradius); a larger
rate at a hand-off only shortens the braking paths. A *lower* rate at a move's start is
allowed only if straight braking at it clears every world-fixed obstacle
(:func:`brake_room`, :func:`brake_path`: the brake fallback's path); else the move waits
and the object's nominal speed is capped until it does.

The order (Sec. 3.6 generalised to a moving object)
---------------------------------------------------
One mover at a time. Survivors already on their spot (within ``goal_tol``) do not move.
The queue puts first the survivors that lie ahead of a failed robot's sweep (the failed
robot moves through the object's frame along -v; a survivor within ``rho + 0.1`` m of
that ray must leave it or the object must steer around), nearest first, then the others
in increasing thesis number. The robot at the head moves if both its current position
and its spot satisfy the ZMP-disc cone of the others (so the straight move is balanced,
the thesis's test with the dynamic margin), no other robot stands within rho_c of its
spot, and the object can brake at the move's rate (above); else it is deferred and the
next one tries (a robot waiting only for the object to slow down does not make the queue
stuck). A mover whose box could not be renewed (*held*) has a zero
nominal relative velocity: it stops relative to the object, hands off and re-queues.
The object's nominal (Eq. 4.1-4.3) repels every survivor from the world-fixed obstacles,
the mover included (the object's motion displaces it too), so the object steers the mover
around them instead of pressing it against its clearance row. A mover is done when it is within
``goal_tol`` of its spot and moves with the object (relative speed <= a_b dt); it then
carries (its velocity becomes the object's: a change of at most a_b dt, like the
kernel's final stop). The transition ends when every survivor is on its spot; the
transport leg then continues with the object's velocity (``transport(..., v0=)``).

**Waypoints on the way.** A transport leg stops at its waypoint; so does the object of a
transition, and when survivors are still to move it goes on to the next waypoint
(``transition(..., then=)``; event ``goal_reached``): the mission passes the waypoints
after the fault's leg unless a fault waits at one or at a later time, and the object
does not head to a waypoint at which a new spot would lie within the clearance of a
world-fixed obstacle (the mission's blocked-goal rule re-forms under the still object
there). Before this rule the object waited at the waypoint until the transition ended
(campaign seed 2026 mid-leg: 10 of 47 transitions, e.g. mission 1 with 6 s at rest; with
this rule the median on-the-move / pause time ratio over the transitions is 0.842, from
0.996). At rest at the *last* waypoint it may go to, no new move starts; once the
current one ends the transition ends with kind ``"at_goal"`` and the mission repositions
the robots left under the still object (event ``finish_at_rest``), with the pause's
stage (its temporary targets, no load boxes or moving-object rates); the object would
wait there anyway.

A queue in which no waiting robot may move ends the transition with kind ``"queue_stuck"``;
the mission then brakes and finishes under the still object (``pause_fallback``).

The mission (``run_mission``) falls back to the pause when the survivors alone do not
hold the ZMP disc of radius rho_z + delta, when a survivor lies in a failed robot's sweep
within the braking distance at a quarter of the drive's inradius (not for safety any
more; such transitions stall), or when straight braking at the transition's start rate
(:func:`start_rate`) from the fault would not clear a world-fixed obstacle or failed
robot. A transition that stalls (under ``STALL_GAIN`` of progress in ``STALL_TIME``, not
counting waits for the object to slow down) ends with kind ``"trapped"``; the mission
then brakes to rest and repositions the survivors under the still object.

What is not done: several movers at once, the temporary targets of Sec. 3.4 for a
trapped mover (a trapped mover stalls the transition, which then pauses),
the kinematic model (on the move needs ``dynamics``); the yaw bound assumes compliant
(equal-spring) loads and samples the mover's box at its corners (not the worst case over
static indeterminacy: robots of unequal heights or stiffness load the supports otherwise).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .assignment import assign_targets
from .balance import support_margin
from .barriers import AccelerationPolygon, Barrier, RowFamily, Rows, ZmpLimit, polygon_directions
from .carry import acceleration_bound
from .events import Event, Failure
from .exceptions import InvalidInputError
from .geometry import (
    ConvexPolygon,
    Obstacle,
    as_point,
    as_points,
    balance_halfplanes,
    convex_hull,
    obstacle_array,
)
from .iapf import robot_forces, transport_forces
from .params import (
    RECONFIGURE_MODES,
    DynamicsParams,
    FormationParams,
    IAPFParams,
    MotionParams,
    SafetyParams,
)
from .sim.loop import Command, State, simulate
from .sim.monitors import Balance, Boundary, Clearance, Monitor
from .sim.trajectory import Trajectory, Violation
from .util import (
    check_robot_ids,
    check_robot_number,
    finite_or_none,
    jsonable,
    obstacle_dict,
)

__all__ = [
    "RECONFIGURE_MODES",
    "TransitionController",
    "TransitionResult",
    "brake_path",
    "brake_room",
    "can_hold",
    "mover_load_bound",
    "start_rate",
    "transition",
    "zmp_disc_rows",
]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


#: Sides of the K-gons that enclose the ZMP disc (load bound and balance cones).
ZMP_SIDES = 8
#: Half-size of the box about the mover in which the load bound holds, m.
LOAD_BOX = 0.25
#: Half-size of the boxes along the straight move that give the move's load bound, m
#: (larger than ``LOAD_BOX``: the boxes the mover enters off the line then keep it).
PATH_BOX = 0.25
#: Room a renewed load box leaves beyond the mover's braking path, m.
BOX_MARGIN = 0.02
_TOL = 1e-9
#: The smallest load bound phi a move may start or go on with (below: queue_stuck).
PHI_MIN = 0.05
#: The acceleration polygons' radius over a_b (< sqrt(2): the braking rows' recursive
#: feasibility, :class:`~mrs_convex.barriers.BrakingBarrier`).
RATE_CAP = 1.4
#: The load model of the yaw-moment bound (carry.carry_bound): "compliant" or "worst"
#: (the worst case is 0 in most formations: a lone carrier opposite the mover).
CARRY_LOADS = "compliant"
#: Distance to the spot below which the mover's desired speed is the braking envelope, m.
APPROACH = 0.2
#: A transition whose progress (the movers' distance left, the queue) gains less than
#: ``STALL_GAIN`` m in ``STALL_TIME`` s ends as ``"trapped"`` (the mission pauses instead).
STALL_TIME = 5.0
STALL_GAIN = 0.05


# ---------------------------------------------------------------------------------------
# the bounds
# ---------------------------------------------------------------------------------------
def zmp_radius(dynamics: DynamicsParams) -> float:
    """rho_z = h eta mu: how far the ZMP can move from c_o under |a| <= eta mu g, m."""
    return dynamics.com_height * dynamics.eta * dynamics.mu


def mover_load_bound(
    others: FloatArray, boxes: Sequence[tuple[FloatArray, FloatArray]], rho_z: float
) -> float:
    r"""lambda*: the largest share of the object's weight the movers can carry (module doc).

    Parameters
    ----------
    others
        (s, 2) the carriers relative to c_o, m.
    boxes
        Per mover, (lo, hi) corners of the box its position stays in (relative), m.
    rho_z
        Radius of the disc of ZMPs about c_o, m (the K-gon circumscribes it).

    Returns
    -------
    float
        lambda* in [0, 1] (1 if the LP fails: no force can then be relied on).
    """
    from scipy.optimize import linprog  # scipy is a dependency; lazily (import time)

    s, m = others.shape[0], len(boxes)
    nv = s + 3 * m  # n_others, then per mover (n_j, y_jx, y_jy)
    cost = np.zeros(nv)
    a_eq = np.zeros((1, nv))
    a_eq[0, :s] = 1.0
    rows: list[FloatArray] = []
    rhs: list[float] = []
    for j, (lo, hi) in enumerate(boxes):
        col = s + 3 * j
        cost[col] = -1.0
        a_eq[0, col] = 1.0
        for d in range(2):  # lo n_j <= y_j <= hi n_j
            r = np.zeros(nv)
            r[col + 1 + d], r[col] = 1.0, -float(hi[d])
            rows.append(r)
            rhs.append(0.0)
            r = np.zeros(nv)
            r[col + 1 + d], r[col] = -1.0, float(lo[d])
            rows.append(r)
            rhs.append(0.0)
    for c in polygon_directions(ZMP_SIDES):  # c_k^T (sum n_i p_i) <= rho_z
        r = np.zeros(nv)
        r[:s] = others @ c
        for j in range(m):
            r[s + 3 * j + 1 : s + 3 * j + 3] = c
        rows.append(r)
        rhs.append(rho_z)
    bounds = [(0.0, None)] * s
    for _ in range(m):
        bounds += [(0.0, None), (None, None), (None, None)]
    res = linprog(
        cost, A_ub=np.array(rows), b_ub=np.array(rhs), A_eq=a_eq, b_eq=[1.0],
        bounds=bounds, method="highs",
    )  # fmt: skip
    if res.status != 0:
        return 1.0
    return float(min(1.0, max(0.0, -res.fun)))


def _disc_vertices(radius: float) -> FloatArray:
    """Vertices of the K-gon circumscribing the disc of ``radius`` about the origin."""
    k = ZMP_SIDES
    ang = 2.0 * np.pi * (np.arange(k) + 0.5) / k
    return (radius / math.cos(math.pi / k)) * np.column_stack([np.cos(ang), np.sin(ang)])


def zmp_disc_rows(others: FloatArray, radius: float, reach: float) -> tuple[FloatArray, FloatArray]:
    """Where one mover may stand so that the disc of ``radius`` about c_o stays supported.

    ``normals @ p >= offsets`` (p relative to c_o): for every vertex z_k of the K-gon
    circumscribing the disc that conv(``others``) does not hold, the two half-planes of
    :func:`geometry.balance_halfplanes` (z_k in conv(others + p)). An empty set of rows:
    the others hold the disc alone.
    """
    normals: list[FloatArray] = []
    offsets: list[FloatArray] = []
    for z in _disc_vertices(radius):
        hp = balance_halfplanes(z, others, margin=0.0, reach=reach)
        if hp is not None:
            normals.append(hp[0])
            offsets.append(hp[1])
    if not normals:
        return np.zeros((0, 2)), np.zeros(0)
    return np.concatenate(normals), np.concatenate(offsets)


def sweep_conflict(
    survivors: FloatArray,
    failed: FloatArray,
    velocity: FloatArray,
    rho: float,
    a_brake: float,
    ids: Sequence[int],
) -> tuple[int, int] | None:
    """A survivor the object would drive into a failed robot before it could stop.

    In the object's frame a failed robot f (world-fixed) moves along -v; a survivor p
    with ``|cross(p - f, v^)| < rho`` and ``0 <= -(p - f) . v^ < v^2 / (2 a_b) + rho``
    lies in its sweep within the braking distance: a carrier there collides whatever the
    object does. Returns (survivor's number, row of the failed robot) or ``None``.
    Positions relative to c_o, m; ``a_brake`` m/s^2.
    """
    speed = float(np.linalg.norm(velocity))
    if speed <= 1e-9 or failed.shape[0] == 0:
        return None
    d = velocity / speed
    reach = speed * speed / (2.0 * a_brake) + rho
    for j, f in enumerate(failed):
        r = survivors - f
        along = -(r @ d)
        perp = np.abs(r[:, 0] * d[1] - r[:, 1] * d[0])
        hit = (along >= 0.0) & (along < reach) & (perp < rho)
        if np.any(hit):
            return int(ids[int(np.flatnonzero(hit)[0])]), j
    return None


def brake_room(
    points: FloatArray, obstacles: FloatArray, velocity: FloatArray, rho: float
) -> tuple[float, int, int] | None:
    """How far ``points`` can travel straight along ``velocity`` before one comes within
    ``rho`` of an obstacle (world frame, m): ``(room, point, obstacle)`` of the first such
    contact, or ``None`` if none ever does (or the velocity is 0).

    Braking straight at any rate moves every point along v^ (the brake fallback's path);
    it stays clear iff its path length is below ``room``. A point already within ``rho``
    of an obstacle has room 0.
    """
    speed = float(np.linalg.norm(velocity))
    if points.shape[0] == 0 or obstacles.shape[0] == 0:
        return None
    r = obstacles[None, :, :] - points[:, None, :]  # (p, o, 2)
    dist2 = np.einsum("ijk,ijk->ij", r, r)
    if float(dist2.min()) < rho * rho:
        i, j = np.unravel_index(int(np.argmin(dist2)), dist2.shape)
        return 0.0, int(i), int(j)
    if speed <= 1e-12:
        return None
    d = velocity / speed
    along = r @ d
    perp2 = np.maximum(dist2 - along * along, 0.0)
    hit = (perp2 < rho * rho) & (along > 0.0)
    if not np.any(hit):
        return None
    entry = np.where(hit, along - np.sqrt(np.maximum(rho * rho - perp2, 0.0)), np.inf)
    i, j = np.unravel_index(int(np.argmin(entry)), entry.shape)
    return float(entry[i, j]), int(i), int(j)


def brake_path(speed: float, a_brake: float, dt: float, r: float = 0.0) -> float:
    """Length of a step at ``speed`` and the braking at ``a_brake`` after it, m (with the
    braking barriers' linearisation slack ``r^2 / (2 a_b)``, r the largest velocity change
    of a step)."""
    return dt * speed + (speed * speed + r * r) / (2.0 * a_brake)


def start_rate(supports: FloatArray, dynamics: DynamicsParams, tol_a: float = 0.0) -> float:
    """The object's braking rate on the move before any survivor moves, m/s^2.

    The inradius of the smaller of the friction and drive polygons (lowered by the QP's
    verification slack ``tol_a``, m/s^2) and the ZMP braking limit of the ``supports``
    (relative to c_o), as :meth:`TransitionController._rates` with phi = 1.
    """
    d = dynamics
    cos = math.cos(math.pi / d.polygon_sides)
    a_b = (min(d.friction_accel, d.drive_accel) - tol_a / cos) * cos
    depth = support_margin(np.zeros(2), supports)
    lim = (d.gravity / d.com_height) * (depth - d.zmp_margin - tol_a * d.com_height / d.gravity)
    return min(a_b, lim) if lim > 0 else a_b


def can_hold(supports: FloatArray, radius: float) -> bool:
    """Whether ``supports`` (relative to c_o) hold the disc of ``radius`` about c_o."""
    return support_margin(np.zeros(2), supports) >= radius - _TOL


# ---------------------------------------------------------------------------------------
# QP rows on x = (v, w)
# ---------------------------------------------------------------------------------------
class _Linear(Barrier):
    """Barriers with a given value h (m,) and Jacobian J (m, 4) on x = (v, w).

    ``box_factor`` (the braking rows drop a row whose h exceeds ``box_factor`` times the
    largest step-and-braking path of one block) is the largest sum of the block norms of
    a row: a row on (v, u / kappa) has block norms 1 and kappa, so its h can fall by
    (1 + kappa) such paths (a fixed 2 dropped rows that could be violated for kappa > 1).
    """

    kind = "on-the-move"
    #: the plain braking bound only (module docstring, "Rows")
    direction_aware = False

    def __init__(self, h: FloatArray, jac: FloatArray, labels: Sequence[str]) -> None:
        self.h = h
        self.jac = jac
        self.labels = list(labels)
        blocks = jac.reshape(jac.shape[0], -1, 2)
        norms = np.sqrt(np.einsum("rik,rik->ri", blocks, blocks)).sum(axis=1)
        self.box_factor = max(1.0, float(norms.max()) if norms.size else 1.0) * (1.0 + 1e-9)

    def compute_barrier(self) -> FloatArray:
        return self.h

    def compute_jacobian(self, rows: NDArray[np.intp], nv: int) -> FloatArray:
        return self.jac[rows]

    def label(self, row: int) -> str:
        return self.labels[row]


class _Given(RowFamily):
    """Limit rows computed elsewhere (``sides`` for the filter's facet generation)."""

    kind = "acceleration"

    def __init__(self, rows: Rows, sides: int = 0) -> None:
        self.rows = rows
        self.sides = sides

    def qp_rows(self, nv: int, rate: float, h_max: float) -> Rows:
        return self.rows


def _pad(rows: Rows, block: int) -> Rows:
    a = np.zeros((rows.A.shape[0], 4))
    a[:, 2 * block : 2 * block + 2] = rows.A[:, :2]
    return Rows(a, rows.b, rows.h, rows.label)


def _clear(points: FloatArray, obstacles: FloatArray, rho: float) -> tuple[FloatArray, FloatArray]:
    diff = points[:, None, :] - obstacles[None, :, :]
    dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
    g = diff / np.maximum(dist, 1e-12)[:, :, None]
    return (dist - rho).ravel(), g.reshape(-1, 2)


# ---------------------------------------------------------------------------------------
# the controller and its state source
# ---------------------------------------------------------------------------------------
@dataclass
class _Move:
    robot: int
    t_start: float
    start: FloatArray
    target: FloatArray
    phi: float
    t_end: float | None = None
    reached: bool = False

    def as_dict(self) -> dict[str, Any]:
        return {
            "robot": self.robot,
            "t_start": round(self.t_start, 6),
            "t_end": None if self.t_end is None else round(self.t_end, 6),
            "start": self.start.tolist(),
            "target": self.target.tolist(),
            "phi": self.phi,
            "reached": self.reached,
        }


class _Source:
    """The object and the survivors: c += v dt; the mover slides, p_m += u dt (x = (v, u))."""

    def __init__(self, centroid: FloatArray, rel: FloatArray, v0: FloatArray) -> None:
        self.c = np.array(centroid, dtype=float)
        self.rel = np.array(rel, dtype=float)
        self.v = np.array(v0, dtype=float)
        self.u = np.zeros(2)  # the mover's velocity relative to the object
        self.mover: int | None = None  # row of the mover

    def state(self) -> State:
        return State(self.c + self.rel, self.c.copy())

    def advance(self, command: FloatArray, dt: float) -> None:
        x = np.asarray(command, dtype=float).reshape(4)
        self.v, self.u = x[:2].copy(), x[2:].copy()
        self.c = self.c + self.v * dt
        if self.mover is not None:
            self.rel[self.mover] += self.u * dt
        else:
            self.u = np.zeros(2)


class _Progress(Monitor):
    """Fatal when the queue is stuck (kind ``queue_stuck``); the value is 0 or -1."""

    name = "queue"
    kind = "queue_stuck"

    def __init__(self, ctrl: TransitionController) -> None:
        super().__init__(0.0, fatal=True, tol=0.5)
        self.ctrl = ctrl

    def measure(self, positions: FloatArray, centroid: FloatArray) -> float:
        return -1.0 if self.ctrl.stuck else 0.0

    def explain(
        self, positions: FloatArray, centroid: FloatArray, t: float | None = None
    ) -> tuple[Any, tuple[str, ...], str]:
        blocked = "; ".join(f"robot {k}: {why}" for k, why in self.ctrl.blocked.items())
        return None, (), f"no waiting robot can reposition on the move (Sec. 3.6): {blocked}"


class _Stall(Monitor):
    """Fatal when the transition stalls (kind ``trapped``): value 0, or -1 when the
    progress measure (``TransitionController.progress``) has not fallen by
    ``STALL_GAIN`` within the last ``STALL_TIME`` s (a trapped mover, or an object held
    by the failed robots and obstacles about it)."""

    name = "progress"
    kind = "trapped"  # FAILURE_KINDS: a stall, the mission then pauses

    def __init__(self, ctrl: TransitionController) -> None:
        super().__init__(0.0, fatal=True, tol=0.5)
        self.ctrl = ctrl
        self.best = math.inf
        self.k_best = 0
        self.k = 0
        self.window = max(1, round(STALL_TIME / ctrl.dt))

    def measure(self, positions: FloatArray, centroid: FloatArray) -> float:
        self.k += 1
        p = self.ctrl.progress()
        if self.ctrl._slow is not None:  # a move waits for the object to slow: no stall
            self.best, self.k_best = p, self.k
        elif p < self.best - STALL_GAIN:
            self.best, self.k_best = p, self.k
        return -1.0 if self.k - self.k_best > self.window else 0.0

    def explain(
        self, positions: FloatArray, centroid: FloatArray, t: float | None = None
    ) -> tuple[Any, tuple[str, ...], str]:
        m = self.ctrl.src.mover
        who = "" if m is None else f" (robot {self.ctrl.robot_ids[m]} repositioning)"
        return (
            None,
            (),
            f"the on-the-move transition stalled: under {STALL_GAIN} m of progress in "
            f"{STALL_TIME} s{who}",
        )


class _AtGoal(Monitor):
    """Fatal (kind ``at_goal``) once the object is at rest at its waypoint and no survivor
    moves any more, with survivors still to reposition: the mission finishes their moves
    under the still object (the pause's stage), as the object would wait there anyway."""

    name = "at_goal"
    kind = "at_goal"

    def __init__(self, ctrl: TransitionController) -> None:
        super().__init__(0.0, fatal=True, tol=0.5)
        self.ctrl = ctrl

    def measure(self, positions: FloatArray, centroid: FloatArray) -> float:
        c = self.ctrl
        return -1.0 if c.at_goal and c.src.mover is None and c.pending else 0.0

    def explain(
        self, positions: FloatArray, centroid: FloatArray, t: float | None = None
    ) -> tuple[Any, tuple[str, ...], str]:
        left = [self.ctrl.robot_ids[i] for i in self.ctrl.pending]
        return (
            None,
            (),
            f"the object stopped at its waypoint with robots {left} still to reposition",
        )


class _PairClearance(Monitor):
    """Smallest centre distance between two survivors, m (limit rho_c)."""

    name = "robot_clearance"
    kind = "collision"

    def __init__(self, ids: Sequence[int], limit: float) -> None:
        super().__init__(limit, fatal=True, tol=1e-9)
        self.ids = list(ids)
        self.iu = np.triu_indices(len(self.ids), 1)

    def _d(self, positions: FloatArray) -> FloatArray:
        diff = positions[self.iu[0]] - positions[self.iu[1]]
        return np.sqrt(np.einsum("ij,ij->i", diff, diff))

    def measure(self, positions: FloatArray, centroid: FloatArray) -> float:
        return float(self._d(positions).min())

    def explain(
        self, positions: FloatArray, centroid: FloatArray, t: float | None = None
    ) -> tuple[Any, tuple[str, ...], str]:
        d = self._d(positions)
        k = int(np.argmin(d))
        a, b = self.ids[self.iu[0][k]], self.ids[self.iu[1][k]]
        return a, (f"robot {b}",), f"collision: robots {a} and {b} at {d[k]:.4f} m"


class TransitionController:
    """The on-the-move transition (module docstring): a ``sim.Controller``.

    ``point`` is the transition's progress (0 when every survivor is on its spot, else
    1 + the distance the current mover has left), so the kernel's reaching condition at
    the goal (0, 0) ends the run; ``command`` does the queue bookkeeping and returns the
    nominal x = (v_nom, w_nom); ``filter`` solves the QP.
    """

    robot = "mrs"
    carries_object = True

    def __init__(
        self,
        source: _Source,
        polygon_rel: ConvexPolygon,
        ids: Sequence[int],
        spots: FloatArray,
        goal: FloatArray,
        env: FloatArray,
        failed: FloatArray,
        failed_labels: Sequence[str],
        *,
        transport_iapf: IAPFParams,
        reposition_iapf: IAPFParams,
        motion: MotionParams,
        safety: SafetyParams,
        dynamics: DynamicsParams,
        t0: float,
        rho: float,
        then: Sequence[FloatArray] = (),
    ) -> None:
        self.src = source
        self.polygon = polygon_rel
        self.robot_ids = tuple(ids)
        self.spots = np.array(spots, dtype=float)
        self.goal = np.array(goal, dtype=float)
        #: the waypoints after ``goal`` the object may go on to (each after it stopped
        #: at the one before, as a transport leg does)
        self.then = [np.array(g, dtype=float) for g in then]
        #: steps at which the object reached a waypoint and headed to the next one
        self.goal_steps: list[int] = []
        self.env = env
        self.failed = failed
        self.failed_labels = list(failed_labels)
        self.world_obs = np.vstack([env, failed]) if failed.size else env
        self.tiapf, self.riapf = transport_iapf, reposition_iapf
        self.motion, self.safety, self.dyn = motion, safety, dynamics
        self.dt = motion.dt
        self.t0, self.k = float(t0), 0
        self.rho = float(rho)
        self.rho_z = zmp_radius(dynamics)
        self.reach = polygon_rel.diameter
        self.a_drive_in = dynamics.drive_accel * math.cos(math.pi / dynamics.polygon_sides)
        self.events: list[Event] = []
        self.moves: list[_Move] = []
        n = len(ids)
        todo = np.linalg.norm(self.src.rel - self.spots, axis=1) > motion.goal_tol
        self.pending = [i for i in range(n) if todo[i]]
        self.blocked: dict[int, str] = {}
        self.stuck = False
        self.phi = 1.0
        self._box: tuple[FloatArray, FloatArray] | None = None
        self.restarts = 0
        self.held = False  # the mover's box was not renewed: it stops and re-queues
        #: the object stopped at its last waypoint: no new move starts (once the current
        #: one ends, the mission finishes under the still object, kind ``at_goal``)
        self.at_goal = False
        self._bound_cache: dict[tuple[int, bytes], tuple[float, tuple[FloatArray, FloatArray]]] = {}
        # the braking rates of the current move (object a_b, relative kappa a_b): fixed
        # for a whole move so that every step's braking promise holds at the next step
        self.a_b_move: float | None = None
        self.kappa = 1.0
        self.a_b_now = math.inf  # the rate the last step's rows were built with
        #: slack of one verified QP answer as an acceleration, m/s^2 (rows tightened by it)
        self.tol_a = safety.verify_tol / motion.dt
        self._handoff: FloatArray | None = None  # the finished mover's last relative velocity
        self._handoff_rate = math.inf
        self._slow: float | None = None  # cap on the object's speed so a move can start
        self._cone: tuple[FloatArray, FloatArray] | None = None
        self.samples: list[tuple[float, ...]] = []  # per filtered step
        self._hull_key: bytes | None = None
        self._hull_val: tuple[tuple[FloatArray, FloatArray] | None, float] = (None, -math.inf)

    # -- helpers ------------------------------------------------------------------------
    @property
    def t(self) -> float:
        return self.t0 + self.k * self.dt

    def _others(self, row: int) -> FloatArray:
        return np.delete(self.src.rel, row, axis=0)

    def _radius(self, phi: float) -> float:
        return self.rho_z * phi + self.dyn.zmp_margin

    def _order(self) -> list[int]:
        """Sec. 3.6 generalised: survivors ahead of a failed robot's sweep first."""
        v = self.src.v
        sp = float(np.linalg.norm(v))
        d = v / sp if sp > 1e-9 else self.goal - self.src.c
        nd = float(np.linalg.norm(d))
        d = d / nd if nd > 1e-9 else np.array([1.0, 0.0])
        frel = self.failed - self.src.c
        key: dict[int, tuple[int, float, int]] = {}
        for i in self.pending:
            best = math.inf
            for f in frel:
                r = self.src.rel[i] - f
                along = -float(r @ d)  # the failed robot moves along -d in this frame
                perp = abs(float(r[0] * d[1] - r[1] * d[0]))
                if along >= 0 and perp < self.rho + 0.1:
                    best = min(best, along)
            key[i] = (
                (0, best, self.robot_ids[i]) if math.isfinite(best) else (1, 0.0, self.robot_ids[i])
            )
        return sorted(self.pending, key=lambda i: key[i])

    def _box_bound(
        self, row: int, centre: FloatArray, half: float = LOAD_BOX
    ) -> tuple[float, tuple[FloatArray, FloatArray]]:
        """phi for ``row`` kept in the box of half-size ``half`` about ``centre``
        (relative): 1 - lambda* lowered by the yaw moment (carry.acceleration_bound),
        and that box."""
        lo, hi = centre - half, centre + half
        others = self._others(row)
        lam = mover_load_bound(others, [(lo, hi)], self.rho_z)
        # the carriers' friction must also make no yaw moment (carry.acceleration_bound)
        phi = acceleration_bound(
            others, [(lo, hi)], self.rho_z, CARRY_LOADS, self.dyn.polygon_sides, 1.0 - lam
        )
        return phi, (lo, hi)

    def _bound(self, row: int) -> tuple[float, tuple[FloatArray, FloatArray]]:
        """phi for a move of ``row`` to its spot and the first box the mover is kept in.

        phi is the smallest bound of the boxes of half-size ``PATH_BOX`` about points at
        most ``LOAD_BOX`` apart on the straight segment to the spot (where the mover goes,
        give or take a swerve): the boxes of half-size ``LOAD_BOX`` it enters later then
        mostly keep the move's rates (:meth:`_next_box`). The first box is ahead of the
        mover (centred half a box toward the spot).
        Cached while the supports stand still (a waiting queue asks every step).
        """
        p, q = self.src.rel[row], self.spots[row]
        key = (row, self.src.rel.tobytes())
        hit = self._bound_cache.get(key)
        if hit is not None:
            return hit
        dist = float(np.linalg.norm(q - p))
        n = max(1, min(24, math.ceil(dist / LOAD_BOX)))
        ahead = (q - p) * min(1.0, 0.5 * LOAD_BOX / dist) if dist > 1e-12 else np.zeros(2)
        phi, box = self._box_bound(row, p + ahead)
        for t in np.linspace(0.0, 1.0, n + 1):
            phi = min(phi, self._box_bound(row, p + t * (q - p), PATH_BOX)[0])
        self._bound_cache = {key: (phi, box)} if len(self._bound_cache) > 64 else self._bound_cache
        self._bound_cache[key] = (phi, box)
        return phi, box

    def _box_need(self, su: float) -> float:
        """How far the mover (relative speed ``su``) may go before it stops, plus 2 cm, m:
        a step and its relative braking path at kappa a_b."""
        return (
            self.dt * (su + (self.dyn.drive_accel + self.dyn.friction_accel) * self.dt)
            + su * su / (2.0 * self.kappa * self._a_b())
            + 0.02
        )

    def _next_box(self, m: int) -> None:
        """The mover nears its box's face: a new box about it, if the move's rates hold.

        Accepted when its bound is at least the move's phi (the rows keep that phi), or
        lower but with the same braking rates (a_b and kappa: the friction rows then use
        the new phi; the cone, built for the larger disc, still covers it). Otherwise the
        box stays and its rows hold the mover (the braking promise at the move's rates
        is never broken); the mover is then ``held``: once it is at rest relative to the
        object it carries again and waits in the queue to start afresh.
        """
        p, su = self.src.rel[m], float(np.linalg.norm(self.src.u))
        # The new box must hold the mover's braking path (the one the last accepted
        # step certified: a step and su^2 / (2 kappa a_b)) in every direction, as its
        # face rows charge it whatever the direction of motion (the rows are not
        # direction-aware, _Linear): centred on the mover, half-size >= that path
        # plus BOX_MARGIN. (A box that missed it would break that promise at once.)
        half = max(LOAD_BOX, self._box_need(su) + BOX_MARGIN)
        phi, box = self._box_bound(m, p, half)
        if phi >= self.phi - 1e-12:
            self._box = box
            return
        if phi > PHI_MIN:
            a_b, kappa = self._rates(phi)
            if abs(a_b - self.a_b_move) <= 1e-12 and abs(kappa - self.kappa) <= 1e-12:  # type: ignore[operator]
                self._box, self.phi = box, phi
                return
        self.held = True

    def _limits(self, phi: float) -> tuple[float, float]:
        """Object and drive limits R, m/s^2, lowered by the QP's verification slack.

        A verified answer may miss a facet by ``verify_tol`` (m/s): the facets of limits
        lowered by ``verify_tol / (dt cos(pi/N))`` then keep the real ones.
        """
        d = self.dyn
        slack = self.tol_a / math.cos(math.pi / d.polygon_sides)
        return min(d.friction_accel * phi, d.drive_accel) - slack, d.drive_accel - slack

    def _rates(self, phi: float, moving: bool = True) -> tuple[float, float]:
        """(a_b, kappa) for a move with load bound ``phi`` (support hull: the current one).

        a_b <= the object's friction inradius, half the drive's inradius (only while a
        survivor moves) and the ZMP braking limit; the mover brakes relative to the object
        at kappa a_b = (drive inradius) - a_b, so its world braking stays within its
        drive. Without a mover the object brakes like the transport leg (the whole drive
        inradius).
        """
        cos = math.cos(math.pi / self.dyn.polygon_sides)
        r_obj, r_drv = self._limits(phi)
        a_b = min(r_obj * cos, (0.5 if moving else 1.0) * r_drv * cos)
        hull, _ = self._hull_rows()
        if hull is not None:
            lim = self._zmp(hull).braking_limit
            if lim > 0:
                a_b = min(a_b, lim)
        return a_b, max(1.0, r_drv * cos / a_b - 1.0)

    def _zmp(self, hull: tuple[FloatArray, FloatArray]) -> ZmpLimit:
        d = self.dyn
        # the margin grows by the verification slack (as a ZMP shift, (h/g) tol_a)
        margin = d.zmp_margin + self.tol_a * d.com_height / d.gravity
        return ZmpLimit(self.src.v, hull[0], hull[1], d.com_height, d.gravity, margin, self.dt)

    def _brakes_in_time(self, a_new: float) -> tuple[bool, float]:
        """Whether every survivor can stop at ``a_new`` clear of the world-fixed obstacles.

        At a move's start every survivor moves with the object (the new mover's relative
        velocity is 0): braking straight at ``a_new`` after one step moves each along v^ by
        at most :func:`brake_path` (with the linearisation slack); if that is below the
        :func:`brake_room` of every survivor the brake fallback at the new rate is safe.
        Returns (ok, the largest speed at which it would be, m/s).
        """
        room = brake_room(self.src.c + self.src.rel, self.world_obs, self.src.v, self.rho)
        if room is None:
            return True, math.inf
        sp = float(np.linalg.norm(self.src.v))
        r = self.dt * (self.dyn.drive_accel + self.dyn.friction_accel)
        ok = brake_path(sp, a_new, self.dt, r) <= room[0]
        # the speed whose path fits: dt s + (s^2 + r^2) / (2 a) = room
        a, dt = a_new, self.dt
        disc = (a * dt) ** 2 + 2.0 * a * room[0] - r * r
        vmax = max(-a * dt + math.sqrt(disc), 0.0) if disc > 0 else 0.0
        return ok, vmax

    def _start_next(self) -> None:
        self.blocked = {}
        self._slow = None
        waiting = False  # a robot waits only for the object to slow down
        for i in self._order():
            k = self.robot_ids[i]
            others = self._others(i)
            d_spot = np.linalg.norm(others - self.spots[i], axis=1)
            if d_spot.size and float(d_spot.min()) < self.riapf.rho_c:
                self.blocked[k] = "its spot is occupied (within rho_c)"
                continue
            phi, box = self._bound(i)
            if phi <= PHI_MIN:
                self.blocked[k] = f"it would carry almost all the load (phi = {phi:.3f})"
                continue
            normals, offsets = zmp_disc_rows(others, self._radius(phi), self.reach)
            ok_now = normals.shape[0] == 0 or bool(
                np.all(normals @ self.src.rel[i] >= offsets - 1e-9)
            )
            ok_to = normals.shape[0] == 0 or bool(np.all(normals @ self.spots[i] >= offsets))
            if not (ok_now and ok_to):
                self.blocked[k] = (
                    "the others would not hold the ZMP disc "
                    f"(r = {self._radius(phi):.3f} m) with it at its "
                    + ("position" if not ok_now else "spot")
                )
                self.events.append(Event("deferred", k, self.t, detail={"reason": self.blocked[k]}))
                continue
            a_new, kappa = self._rates(phi)
            if a_new < self.a_b_now - 1e-12:
                ok, vmax = self._brakes_in_time(a_new)
                if not ok:  # the braking promise of the last step was for a larger rate
                    self.blocked[k] = (
                        f"the object could not stop at its rate with it moving "
                        f"(a_b = {a_new:.3f} m/s^2): slowing to {vmax:.3f} m/s"
                    )
                    waiting = True
                    self._slow = vmax if self._slow is None else max(self._slow, vmax)
                    continue
            self.src.mover = i
            self._box = box
            self.a_b_move, self.kappa = a_new, kappa
            self._slow = None
            self.src.u = np.zeros(2)
            self.phi = phi
            self._cone = (normals, offsets)
            self.pending.remove(i)
            self.moves.append(_Move(k, self.t, self.src.rel[i].copy(), self.spots[i].copy(), phi))
            self.events.append(
                Event(
                    "reposition_start",
                    k,
                    self.t,
                    detail={
                        "start": self.src.rel[i].tolist(),
                        "target": self.spots[i].tolist(),
                        "phi": phi,
                        "object_speed": float(np.linalg.norm(self.src.v)),
                    },
                )
            )
            return
        if self.pending and not waiting:
            self.stuck = True

    def _bookkeeping(self) -> None:
        m = self.src.mover
        rest = self._a_b() * self.dt
        if (
            not self.at_goal
            and float(np.linalg.norm(self.src.v)) <= rest
            and float(np.linalg.norm(self.goal - self.src.c)) <= self.motion.goal_tol
        ):
            if self.then and not self._blocked(self.then[0]):
                # a waypoint on the way: the object goes on to the next one (the mover
                # goes on too; the transport leg would have stopped here as well)
                self.events.append(
                    Event(
                        "goal_reached",
                        "mrs",
                        self.t,
                        detail={"goal": self.goal.tolist(), "centroid": self.src.c.tolist()},
                    )
                )
                self.goal = self.then.pop(0)
                self.goal_steps.append(self.k)
            else:
                # at rest at the last waypoint it may go to (or one whose next is blocked):
                # nothing moves on any more, so the rest is the pause's (Sec. 3.5-3.6
                # under the still object, with its temporary targets and without the
                # moving object's rates and load boxes)
                self.at_goal = True
        if m is not None:
            err = float(np.linalg.norm(self.src.rel[m] - self.spots[m]))
            rel_speed = float(np.linalg.norm(self.src.u))
            done = err <= self.motion.goal_tol
            if (done or self.held) and rel_speed <= rest:
                self._handoff = self.src.u.copy()  # the hand-off step keeps its drive
                self._handoff_rate = self._a_b()
                k = self.robot_ids[m]
                self.moves[-1].t_end = self.t
                self.moves[-1].reached = done
                detail: dict[str, Any] = {"position": self.src.rel[m].tolist(), "error": err}
                if not done:
                    detail["reason"] = "held: its load box could not be renewed at the move's rates"
                self.events.append(
                    Event("reached" if done else "deferred", k, self.t, detail=detail)
                )
                if not done:  # it carries where it stopped and starts afresh later
                    self.pending.append(m)
                    self.restarts += 1
                self.held = False
                self.src.mover = None
                self.src.u = np.zeros(2)
                self.phi = 1.0
                self._cone = None
                self._box = None
                self.a_b_move = None
            elif self._box is not None:
                lo, hi = self._box
                p = self.src.rel[m]
                # renewed before its face binds: within a step and the relative braking
                # path (at kappa a_b) of a face, plus 2 cm
                step = self._box_need(float(np.linalg.norm(self.src.u)))
                if np.any(p - step < lo) or np.any(p + step > hi):
                    self._next_box(m)
        if self.src.mover is None and self.pending and not self.stuck and not self.at_goal:
            self._start_next()

    def _blocked(self, goal: FloatArray) -> bool:
        """Whether a survivor's new spot at ``goal`` lies within the clearance of a
        world-fixed obstacle or failed robot (the mission's blocked-goal rule,
        ``clear_goal``, then re-forms under the still object before that leg): the object
        does not head there on the move."""
        if not self.world_obs.size:
            return False
        keep = max(self.rho, self.tiapf.rho_c)
        at = goal + self.spots
        d = np.linalg.norm(at[:, None, :] - self.world_obs[None, :, :], axis=2)
        return bool(float(d.min()) < keep)

    def _a_b(self) -> float:
        """The object's braking rate now (the move's, else the one of phi = 1)."""
        return self.a_b_move if self.a_b_move is not None else self._rates(1.0, False)[0]

    # -- sim.Controller ---------------------------------------------------------------------
    def progress(self) -> float:
        """What is left: the pending survivors' and the mover's distances to their spots, m."""
        rows = list(self.pending) + ([] if self.src.mover is None else [self.src.mover])
        if not rows:
            return 0.0
        return float(np.linalg.norm(self.src.rel[rows] - self.spots[rows], axis=1).sum())

    def point(self, state: State) -> FloatArray:
        m = self.src.mover
        if m is None and not self.pending:
            return np.zeros(2)
        left = 0.0 if m is None else float(np.linalg.norm(self.src.rel[m] - self.spots[m]))
        return np.array([1.0 + left, 0.0])

    def command(self, state: State, goal: FloatArray) -> Command:
        self._bookkeeping()
        self.k += 1
        c = self.src.c
        m = self.src.mover
        # every survivor is displaced by the object's motion, the mover too (its world
        # velocity is v + u): Eq. 4.2 repels all of them, so the object steers the mover
        # around a world-fixed obstacle instead of pressing it against its clearance row
        qc = c + self.src.rel
        f = transport_forces(c, self.goal, qc, self.world_obs, self.tiapf)
        v_nom = f.command
        a_env = 0.5 * self._a_b()
        dist = float(np.linalg.norm(self.goal - c))
        cap = math.sqrt(2.0 * a_env * dist)
        if self._slow is not None:  # a move waits for the object to slow down
            cap = min(cap, self._slow)
        sp = float(np.linalg.norm(v_nom))
        if sp > cap:
            v_nom = v_nom * (cap / sp)
        u_rel = np.zeros(2)
        if m is not None and not self.held:
            p = self.src.rel[m]
            obs = np.vstack([self._others(m), self.world_obs - c])
            rf = robot_forces(p, self.spots[m], self.polygon, obs, self.riapf, np.zeros(2))
            u_rel = rf.command
            # relative envelope: the mover brakes relative to the object with what the
            # drive leaves beside the object's acceleration
            a_rel = 0.5 * max(self.a_drive_in - self._a_b(), self._a_b())  # half of kappa a_b
            d_m = float(np.linalg.norm(self.spots[m] - p))
            # (and no overshoot within one step: d_m / dt, else it chatters about the spot
            # faster than the done test's a_b dt when a_b is small)
            cap_m = min(math.sqrt(2.0 * a_rel * d_m), d_m / self.dt)
            su = float(np.linalg.norm(u_rel))
            if su > cap_m:
                u_rel = u_rel * (cap_m / su)
            elif d_m < APPROACH and su > 1e-12:
                # the final approach follows the envelope: the attraction k_att d falls
                # below it near the spot (an exponential tail of ~1 s per move)
                u_rel = u_rel * (cap_m / su)
        nominal = np.concatenate([v_nom, u_rel])
        return Command(nominal, nominal.copy(), {"att": f.att, "u_rel": u_rel})

    def _hull_rows(self) -> tuple[tuple[FloatArray, FloatArray] | None, float]:
        """The support hull (relative to c_o) and c_o's depth in it, cached on the supports."""
        rel = self.src.rel
        key = rel.tobytes()
        if key != self._hull_key:
            val: tuple[FloatArray, FloatArray] | None = None
            idx = convex_hull(rel)
            if idx.size >= 3:
                h = rel[idx]  # counter-clockwise (geometry.convex_hull)
                e = np.roll(h, -1, axis=0) - h
                ln = np.sqrt(np.einsum("ij,ij->i", e, e))
                if float(ln.min()) > 1e-9:
                    normals = np.column_stack([-e[:, 1], e[:, 0]]) / ln[:, None]
                    depth = -np.einsum("ij,ij->i", normals, h)  # of c_o (the origin)
                    val = (normals, depth)
            if val is not None and float(val[1].min()) >= 0.0:
                bal = float(val[1].min())
            else:
                bal = support_margin(np.zeros(2), rel)
            self._hull_key = key
            self._hull_val = (val, bal)
        return self._hull_val

    def filter(self, safety: Any, state: State, nominal: FloatArray, **dynamic: Any) -> Any:
        """One QP on x = (v, u): the object's next velocity and the mover's relative one.

        The mover's world velocity is w = v + u. Rows (all linear in x): the friction
        polygon on v (radius eta mu g phi, or the drive when smaller), the ZMP rows of the
        current support hull on v, the mover's drive polygon on v + u; braking-aware
        barriers: carriers clear of world-fixed obstacles (Jacobian (g, 0)), the mover
        clear of them ((g, g): its world displacement is the sum of both braking paths),
        clear of every carrier, inside the object and inside the ZMP-disc cone ((0, g):
        relative rows). The braking policy brakes v and u each at a_b <= the object's
        inradius, the ZMP braking limit and half the drive inradius (so the mover's world
        braking v + u stays within its drive); a step may change u by at most
        dt (a_drive + R_obj).
        """
        import time

        t_start = time.perf_counter()
        src, dyn, dt = self.src, self.dyn, self.dt
        c = src.c
        m = src.mover
        n = len(self.robot_ids)
        carriers = [i for i in range(n) if i != m]
        sides = dyn.polygon_sides
        r_obj, r_drv = self._limits(self.phi)  # lowered by the verification slack
        drv = AccelerationPolygon((src.v + src.u)[None, :], r_drv, sides, dt, "drive")
        hull, bal = self._hull_rows()
        zmp = None if hull is None else self._zmp(hull)
        if self.a_b_move is not None:
            # fixed for the whole move (the previous step's braking promise was made at
            # these rates); the cone keeps the ZMP disc of radius rho_z phi + delta
            # supported, so the ZMP braking limit is not below a_b
            a_b, kappa = self.a_b_move, self.kappa
            if zmp is not None and zmp.braking_limit < a_b - 1e-9:
                logger.warning(
                    "on the move: ZMP braking limit %.4f below the move's rate %.4f",
                    zmp.braking_limit, a_b,
                )  # fmt: skip
        else:
            a_b, kappa = self._rates(self.phi, moving=False)
        self.a_b_now = a_b
        # The second block is u / kappa: the filter's braking policy brakes every block at
        # one rate a_b, so u brakes at kappa a_b, and the mover's world braking
        # a_b + kappa a_b stays within its drive inradius.
        v_prev = np.concatenate([src.v, src.u / kappa])
        handoff = self._handoff
        self._handoff = None
        if handoff is not None:
            # the hand-off step still brakes at the finished move's rate: its world
            # braking a_b + |u| / dt <= 2 a_b stays within the drive
            a_b = min(a_b, self._handoff_rate)
            self.a_b_now = a_b
        # Recursive feasibility of the braking rows (BrakingBarrier) needs every block's
        # change in one step within r = dt R with R <= sqrt(2) a_b: the braking command
        # then satisfies the next step's rows (eps = (r^2 - (a_b dt)^2) / (2 a_b) <=
        # a_b dt^2 / 2). The relative block may change by dt (a_drive + R_obj) / kappa,
        # far above that, so both blocks get an acceleration polygon of radius
        # RATE_CAP a_b (its inradius RATE_CAP cos(pi/N) a_b >= a_b keeps braking allowed).
        rate = RATE_CAP * a_b
        obj_poly = AccelerationPolygon(src.v[None, :], min(r_obj, rate), sides, dt, "friction")
        rel_poly = AccelerationPolygon(
            (src.u / kappa)[None, :], rate, sides, dt, "relative (scaled)"
        )
        limits: list[Any] = [
            _Given(obj_poly.qp_rows(4, 0.0, 0.0), sides),
            _Given(_pad(rel_poly.qp_rows(2, 0.0, 0.0), 1)),
        ]
        drows = drv.qp_rows(2, 0.0, 0.0)
        limits.append(
            _Given(
                Rows(np.hstack([drows.A, kappa * drows.A]), drows.b, drows.h, drows.label), sides
            )
        )
        if handoff is not None:
            # the mover that just finished carries from now on: its world velocity goes
            # from v + u to the object's next velocity, within its drive
            hrows = AccelerationPolygon(
                (src.v + handoff)[None, :], r_drv, sides, dt, "hand-off drive"
            ).qp_rows(2, 0.0, 0.0)
            limits.append(_Given(_pad(hrows, 0)))
        if zmp is not None:
            limits.append(_Given(_pad(zmp.qp_rows(2, 0.0, 0.0), 0)))
        rel = src.rel
        barriers: list[Barrier] = []
        ku = kappa  # the Jacobian of the second block: d/d(u / kappa) = kappa d/du
        qc = c + rel[carriers]
        clear = math.inf
        if self.world_obs.shape[0]:
            h, g = _clear(qc, self.world_obs, self.rho)
            barriers.append(
                _Linear(
                    h,
                    np.hstack([g, np.zeros_like(g)]),
                    [f"carrier clear of obstacle {j}" for j in range(h.size)],
                )
            )
            clear = float(h.min()) + self.rho
        boundary = math.inf
        if m is not None:
            qm = c + rel[m]
            if self.world_obs.shape[0]:
                h, g = _clear(qm[None, :], self.world_obs, self.rho)
                barriers.append(
                    _Linear(
                        h,
                        np.hstack([g, ku * g]),
                        [f"mover clear of obstacle {j}" for j in range(h.size)],
                    )
                )
                clear = min(clear, float(h.min()) + self.rho)
            h, g = _clear(rel[m][None, :], rel[carriers], self.rho)
            barriers.append(
                _Linear(
                    h,
                    np.hstack([np.zeros_like(g), ku * g]),
                    [f"mover clear of carrier {j}" for j in range(h.size)],
                )
            )
            normals = self.polygon.inward_normals
            h = rel[m] @ normals.T - self.polygon.offsets - self.safety.boundary_margin
            boundary = float(h.min()) + self.safety.boundary_margin
            barriers.append(
                _Linear(
                    h,
                    np.hstack([np.zeros_like(normals), ku * normals]),
                    [f"mover keep-in edge {j}" for j in range(h.size)],
                )
            )
            if self._box is not None:  # phi holds while the mover stays in its box
                lo, hi = self._box
                eye = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
                h = np.concatenate([rel[m] - lo, hi - rel[m]])
                barriers.append(
                    _Linear(
                        h,
                        np.hstack([np.zeros_like(eye), ku * eye]),
                        [f"mover load box face {j}" for j in range(4)],
                    )
                )
            if self._cone is not None and self._cone[0].shape[0]:
                cn, co = self._cone
                h = cn @ rel[m] - co
                barriers.append(
                    _Linear(
                        h,
                        np.hstack([np.zeros_like(cn), ku * cn]),
                        [f"mover ZMP-disc cone {j}" for j in range(h.size)],
                    )
                )
        x_nom = np.asarray(nominal, dtype=float).copy()
        x_nom[2:] /= kappa
        # per step |v' - v| and |u' - u| / kappa <= dt RATE_CAP a_b (the two polygons)
        a_lim = rate
        res = safety._run_dynamic(
            x_nom, v_prev, limits, barriers, a_lim, a_b, None, (clear, boundary, bal),
            t_start, (4,),
        )  # fmt: skip
        x = np.asarray(res.command, dtype=float).copy()
        x[2:] *= kappa
        res = replace(res, command=x)
        a_v = (x[:2] - src.v) / dt
        a_w = (x[:2] + x[2:] - src.v - src.u) / dt
        na_v = math.hypot(a_v[0], a_v[1])
        na_w = math.hypot(a_w[0], a_w[1])
        if handoff is not None:
            a_h = (x[:2] - src.v - handoff) / dt
            na_w = max(na_w, math.hypot(a_h[0], a_h[1]))
        zmp_depth = math.inf if zmp is None else zmp.zmp_margin(a_v)
        self.samples.append(
            (
                self.t - self.dt,
                math.hypot(x[0], x[1]),
                self.phi,
                dyn.eta - na_v / (dyn.mu * dyn.gravity * self.phi),
                zmp_depth,
                1.0 - max(na_v, na_w) / dyn.drive_accel,
                -1.0 if m is None else float(self.robot_ids[m]),
            )
        )
        return res

    def reached_event(self, t: float, state: State, error: float, escapes: int) -> Event:
        return Event(
            "transition_end",
            "mrs",
            t,
            detail={
                "centroid": state.centroid.tolist(),
                "object_speed": float(np.linalg.norm(self.src.v)),
                "moved": [mv.robot for mv in self.moves],
            },
        )

    def failure_message(self, kind: str, state: State, escapes: int, reason: str | None) -> str:
        m = self.src.mover
        who = "" if m is None else f" (robot {self.robot_ids[m]} repositioning)"
        return (
            f"the on-the-move transition did not finish within motion.max_time = "
            f"{self.motion.max_time} s per moving survivor{who}"
        )


# ---------------------------------------------------------------------------------------
# the stage
# ---------------------------------------------------------------------------------------
@dataclass
class TransitionResult:
    """Record of one on-the-move transition.

    Attributes
    ----------
    trajectory
        The kernel's record: ``positions`` (T, n, 2) of the survivors, ``centroid``,
        ``command`` (T, 4) = (v, u), the state monitors (clearance from obstacles and
        failed robots, robot clearance, boundary, balance).
    robot_ids
        The survivors, in row order.
    failed
        The robots that failed (world-fixed obstacles).
    spots
        (n, 2) the new formation relative to c_o (Eq. 3.2), rows ``robot_ids``.
    moves
        Who moved when: robot, t_start, t_end, start / target (relative), phi.
    t_margin, speed, phi, friction_reserve, zmp_margin, drive_reserve, mover
        Per filtered step (every row but the last): time, the object's speed (m/s), the
        carriers' load bound phi, eta - |a|/(mu g phi), the ZMP depth (m), 1 - |a|/a_drive
        (object and mover), the mover's thesis number (-1: none).
    events
        transition_start, formation, assignment, reposition_start, deferred, reached,
        goal_reached (a waypoint on the way), safety_*, transition_end or failure.
    goal_steps
        Rows at which the object, at rest at a waypoint, headed on to the next one
        (``transition(..., then=)``); ``params["goals"]`` lists the waypoints.
    """

    trajectory: Trajectory
    polygon0: ConvexPolygon
    robot_ids: tuple[int, ...]
    failed: tuple[int, ...]
    spots: FloatArray
    moves: list[dict[str, Any]]
    events: list[Event]
    samples: FloatArray
    final_velocity: FloatArray
    obstacles: list[Obstacle] = field(default_factory=list)
    params: dict[str, Any] = field(default_factory=dict)
    goal_steps: list[int] = field(default_factory=list)

    @property
    def t(self) -> FloatArray:
        return self.trajectory.t

    @property
    def waypoints_passed(self) -> int:
        """How many waypoints the object reached and left during the transition."""
        return len(self.goal_steps)

    @property
    def success(self) -> bool:
        return self.trajectory.success

    @property
    def status(self) -> str:
        return "reached" if self.success else "failed"

    @property
    def failure_record(self) -> Failure | None:
        return self.trajectory.failure

    @property
    def failure(self) -> str | None:
        f = self.trajectory.failure
        return None if f is None else f.message

    @property
    def final_robots(self) -> FloatArray:
        return self.trajectory.positions[-1].copy()

    @property
    def final_positions(self) -> FloatArray:
        return self.final_robots

    @property
    def final_polygon(self) -> ConvexPolygon:
        return self.polygon0.translated(self.trajectory.centroid[-1] - self.polygon0.centroid)

    #: The mission stage kind (plots and animations caption it).
    stage_kind = "transition"
    #: No temporary targets (not done on the move yet).
    temporary_targets: tuple[Any, ...] = ()

    @property
    def centroid(self) -> FloatArray:
        """(T, 2) the object's centroid, m."""
        return self.trajectory.centroid

    @property
    def robots(self) -> FloatArray:
        """(T, n, 2) the survivors, rows ``robot_ids``, m."""
        return self.trajectory.positions

    @property
    def goals(self) -> FloatArray:
        """(k, 2) the waypoints the object may head to, in order (``goal``, ``then``), m."""
        goals = self.params.get("goals") or [self.params.get("goal", (math.nan, math.nan))]
        return np.asarray(goals, dtype=float).reshape(-1, 2)

    @property
    def real_goal(self) -> FloatArray:
        """The waypoint the object headed to at the end (2,), m."""
        return self.goals[len(self.goal_steps)]

    @property
    def goal(self) -> FloatArray:
        """(T, 2) the object's goal at every row (the waypoint it headed to), m."""
        goals = self.goals
        which = np.searchsorted(
            np.asarray(self.goal_steps, dtype=int),
            np.arange(self.trajectory.t.shape[0]),
            side="right",
        )
        return goals[which]

    def polygon_at(self, k: int) -> ConvexPolygon:
        """The object at row ``k``."""
        return self.polygon0.translated(self.trajectory.centroid[k] - self.polygon0.centroid)

    @property
    def speed(self) -> FloatArray:
        return self.samples[:, 1]

    @property
    def phi(self) -> FloatArray:
        return self.samples[:, 2]

    def margin_arrays(self) -> dict[str, FloatArray]:
        """Every margin per step (>= 0 is safe), m or fractions."""
        tr = self.trajectory
        out = {
            "friction_reserve": self.samples[:, 3],
            "zmp_margin": self.samples[:, 4],
            "drive_reserve": self.samples[:, 5],
        }
        for name in ("clearance", "robot_clearance", "boundary", "balance"):
            if name in tr.values:
                out[name] = tr.values[name] - tr.limits[name]
        return out

    @property
    def min_clearance(self) -> float:
        v = self.trajectory.values
        vals = [float(np.min(v[k])) for k in ("clearance", "robot_clearance") if k in v]
        return min(vals) if vals else math.inf

    @property
    def min_boundary_margin(self) -> float:
        return float(np.min(self.trajectory.values["boundary"]))

    @property
    def min_balance_margin(self) -> float:
        return float(np.min(self.trajectory.values["balance"]))

    def violations(self, tol: float = 1e-9) -> list[Violation]:
        """The safety monitors' violation episodes (clearance, robot clearance, boundary,
        balance); the monitors that only end the run (a stuck queue, a stall, the object
        at rest at its waypoint) are not safety margins and are left out."""
        ends = {_Progress.name, _Stall.name, _AtGoal.name}
        return [v for v in self.trajectory.violations(tol) if v.monitor not in ends]

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (the mission log's ``transition`` stage)."""
        tr = self.trajectory
        out: dict[str, Any] = {
            "kind": "transition",
            "robot_ids": list(self.robot_ids),
            "failed": list(self.failed),
            "status": self.status,
            "success": self.success,
            "failure": self.failure,
            "failure_record": None if tr.failure is None else tr.failure.as_dict(),
            "spots": self.spots,
            "moves": self.moves,
            "events": [e.as_dict() for e in self.events],
            "polygon0": self.polygon0.vertices,
            "final_polygon": self.final_polygon.vertices,
            "final_robots": self.final_robots,
            "final_velocity": self.final_velocity,
            "t": tr.t,
            "centroid": tr.centroid,
            "robots": tr.positions,
            "command": tr.command,
            "safety_status": list(tr.safety_status),
            "obstacles": [obstacle_dict(o) for o in self.obstacles],
            "params": self.params,
            "goal_steps": list(self.goal_steps),
            "margins": {
                k: [finite_or_none(float(x)) for x in v] for k, v in self.margin_arrays().items()
            },
            "speed": self.speed,
            "phi": self.phi,
        }
        return jsonable(out)


def transition(
    polygon: ConvexPolygon,
    robots: FloatArray,
    robot_ids: Sequence[int],
    failed: Sequence[int],
    goal: FloatArray,
    obstacles: Sequence[Obstacle] = (),
    *,
    v0: FloatArray | None = None,
    formation: FormationParams | None = None,
    formation_kwargs: dict[str, Any] | None = None,
    reposition: IAPFParams | None = None,
    transport_iapf: IAPFParams | None = None,
    motion: MotionParams | None = None,
    safety: SafetyParams | None = None,
    dynamics: DynamicsParams | None = None,
    t0: float = 0.0,
    spots: FloatArray | None = None,
    then: Sequence[FloatArray] = (),
) -> TransitionResult:
    """Reconfigure on the move (module docstring): the object keeps moving to ``goal``.

    Parameters
    ----------
    polygon
        The object where it is now.
    robots
        (n, 2) every robot under it now (failed ones included), rows ``robot_ids``, m.
    robot_ids
        Thesis numbers of the rows.
    failed
        The robots that fail now (they lower and stay where they are).
    goal
        The waypoint the object heads to (2,), m.
    obstacles
        Environment obstacles and robots that failed earlier (world-fixed).
    v0
        The object's velocity at the fault (2,), m/s (the carriers move with it).
    formation, formation_kwargs
        Eq. 3.2 for the survivors (no faulty spots: the failed robots are left behind).
    reposition, transport_iapf
        Table 3.1 (the mover, in the object's frame) and Table 4.1 (the object).
    motion, safety, dynamics
        ``dt``, ``goal_tol``, ``max_time`` (of the transition); the QP's clearance,
        boundary margin and backend; the friction / ZMP / drive limits (required). The
        transition may last ``motion.max_time`` per survivor that moves (the pause gives
        every move that limit).
    t0
        Mission time of the fault, s.
    spots
        (s, 2) explicit new spots (world frame at ``t0``) instead of Eq. 3.2.
    then
        Waypoints after ``goal`` (each (2,), m) the object may go on to during the
        transition: at rest at one (as a transport leg ends), it heads to the next one
        and the survivors keep repositioning (event ``goal_reached``). At rest at the
        last one with survivors still to move, the transition ends (kind ``at_goal``;
        the mission finishes under the still object).

    Returns
    -------
    TransitionResult

    Raises
    ------
    InvalidInputError
        Dynamics disabled, fewer than 3 survivors, bad spots, robots / robot_ids / failed /
        goal of the wrong shape or type, failed robots not among ``robot_ids``.
    """
    if dynamics is None or not dynamics.enabled:
        raise InvalidInputError(
            "reconfigure = 'on_the_move' needs the dynamic motion model (dynamics on): the "
            "no-slip bound uses the carriers' load"
        )
    motion = motion or MotionParams()
    safety = safety if safety is not None else SafetyParams()
    reposition = reposition or IAPFParams()
    transport_iapf = transport_iapf or IAPFParams.transport()
    formation = (formation or FormationParams()).for_reconfiguration()
    if not isinstance(polygon, ConvexPolygon):
        polygon = ConvexPolygon(polygon)
    q = as_points(robots, "robots")
    ids = list(check_robot_ids(robot_ids, q.shape[0]))
    fl = [check_robot_number(k, "failed") for k in failed]
    unknown = sorted(set(fl) - set(ids))
    if unknown:
        raise InvalidInputError(f"failed robots {unknown} are not among robot_ids {ids}")
    goal = as_point(goal, "goal")
    if isinstance(then, np.ndarray) and then.ndim == 1:
        raise InvalidInputError("then must be a sequence of (2,) waypoints, got one point")
    later = [as_point(g, f"then[{j}]") for j, g in enumerate(then)]
    survivors = [k for k in ids if k not in fl]
    if len(survivors) < 3:
        raise InvalidInputError(f"on the move needs >= 3 survivors, got {survivors}")
    c = polygon.centroid.copy()
    rows = [ids.index(k) for k in survivors]
    s_rel = q[rows] - c
    f_pos = q[[ids.index(k) for k in fl]]
    poly_rel = polygon.translated(-c)
    events: list[Event] = [
        Event(
            "transition_start",
            "mrs",
            float(t0),
            by=tuple(f"robot {k}" for k in fl),
            detail={
                "failed": fl,
                "survivors": survivors,
                "object_speed": float(np.linalg.norm(v0)) if v0 is not None else 0.0,
            },
        )
    ]
    for k in fl:
        events.append(
            Event(
                "fault",
                k,
                float(t0),
                detail={"position": q[ids.index(k)].tolist(), "model": "lowered, world-fixed"},
            )
        )
    if spots is None:
        from .formation import solve_formation

        fres = solve_formation(
            poly_rel, len(survivors), params=formation, initial=s_rel, **(formation_kwargs or {})
        )
        new = np.asarray(fres.positions, dtype=float)
        form_info: dict[str, Any] = {"objective": fres.objective, "method": fres.method}
    else:
        new = np.asarray(spots, dtype=float) - c
        if new.shape != (len(survivors), 2):
            raise InvalidInputError(f"spots must be ({len(survivors)}, 2), got {new.shape}")
        form_info = {"given": True}
    events.append(Event("formation", "mrs", float(t0), detail={"spots": new.tolist(), **form_info}))
    asg = assign_targets(s_rel, new)
    events.append(
        Event(
            "assignment",
            "mrs",
            float(t0),
            detail={
                "targets": {str(k): (asg.targets[i] + c).tolist() for i, k in enumerate(survivors)},
                "total_distance": asg.total,
            },
        )
    )
    env = obstacle_array(list(obstacles))
    fail_obs = [
        Obstacle(f"robot {k}", f_pos[j].copy(), formation.r, failed_robot=k)
        for j, k in enumerate(fl)
    ]
    src = _Source(c, s_rel, np.zeros(2) if v0 is None else np.asarray(v0, dtype=float))
    from .safety import SafetyFilter

    filt = SafetyFilter(
        safety, reposition.replace(v_max=max(reposition.v_max, transport_iapf.v_max)), motion.dt
    )
    ctrl = TransitionController(
        src, poly_rel, survivors, asg.targets, np.asarray(goal, dtype=float), env,
        f_pos.reshape(-1, 2), [o.label for o in fail_obs],
        transport_iapf=transport_iapf, reposition_iapf=reposition, motion=motion,
        safety=safety, dynamics=dynamics, t0=float(t0), rho=filt.rho, then=later,
    )  # fmt: skip
    all_obs = list(obstacles) + fail_obs
    xy = obstacle_array(all_obs)
    n = len(survivors)
    monitors: list[Monitor] = [
        Clearance(xy, [o.label for o in all_obs], range(n), survivors, reposition.rho_c),
        _PairClearance(survivors, reposition.rho_c),
        Boundary(polygon, range(n), survivors),
        Balance(np.zeros((0, 2)), range(n), survivors),
        _Progress(ctrl),
        _Stall(ctrl),
        _AtGoal(ctrl),
    ]
    # the time limit of the pause's moves is motion.max_time per robot: the same budget
    # here, motion.max_time per survivor that has to move (at least one)
    budget = motion.replace(max_time=motion.max_time * max(1, len(ctrl.pending)))
    traj = simulate(ctrl, src, budget, np.zeros(2), safety=filt, monitors=monitors, t0=float(t0))
    evs = sorted(events + ctrl.events + traj.events, key=lambda e: e.t)
    samples = np.asarray(ctrl.samples, dtype=float).reshape(-1, 7)
    result = TransitionResult(
        trajectory=traj,
        polygon0=polygon,
        robot_ids=tuple(survivors),
        failed=tuple(fl),
        spots=asg.targets.copy(),
        moves=[mv.as_dict() for mv in ctrl.moves],
        events=evs,
        samples=samples,
        final_velocity=src.v.copy(),
        obstacles=all_obs,
        params={
            "motion": motion.as_dict(),
            "safety": safety.as_dict(),
            "dynamics": dynamics.as_dict(),
            "reposition": reposition.as_dict(),
            "transport": transport_iapf.as_dict(),
            "goal": [float(x) for x in np.asarray(goal, dtype=float)],
            "goals": [[float(x) for x in g] for g in (goal, *later)],
        },
        goal_steps=list(ctrl.goal_steps),
    )
    logger.info(
        "on-the-move transition: %s after %.3f s, moved %s, min speed %.3f m/s",
        result.status, float(traj.t[-1] - traj.t[0]), [m["robot"] for m in result.moves],
        float(result.speed.min()) if result.speed.size else 0.0,
    )  # fmt: skip
    return result
