"""Sequential convex programming (SCP) for the optimal formation, Eq. 2.12 / 3.2.

Each iteration solves, for a step ``d = q - q_k`` of all robots,

.. math::

    \\min_d\\; -\\nabla f(q_k)^\\top d + \\tfrac{\\rho}{2} \\|d\\|^2
    \\quad\\text{s.t.}\\quad
    \\begin{cases}
      N (q_{k,i} + d_i) \\ge e + \\text{margin} & \\text{half-planes, Eq. 2.8 (exact)}\\\\
      u_{ab}^\\top (q_{k,a} + d_a - q_{k,b} - d_b) \\ge d_r & \\text{Eq. 2.10, linearised}\\\\
      u_{aj}^\\top (q_{k,a} + d_a - q_{sf_j}) \\ge d_r & \\text{Eq. 3.1, linearised}\\\\
      \\textstyle\\sum_i (q_{k,i} + d_i) = n\\, c_o & \\text{Eq. 2.11 (exact)}\\\\
      -\\Delta \\le d \\le \\Delta & \\text{trust region}
    \\end{cases}

with ``u`` the unit vector between the iterates. Because the norm is convex,
``||x|| >= u^T x`` for a unit ``u``: the linearised distance constraints are inner
approximations, so every solution of the subproblem is feasible for the true problem
(up to the QP solver's tolerance, which the residual check of every iterate catches).
``f`` is Eq. 2.1 (maximised); its gradient follows the current angular order, and steps
are accepted or rejected on the true objective (:func:`~.problem.formation_objective`).
``rho = max|grad f| / Delta`` ties the proximal term to the box.

Pruning: a robot moves at most ``sqrt(2) Delta`` per step, so a pair farther apart than
``d_r + 2 sqrt(2) Delta`` (a half-plane with slack above ``sqrt(2) Delta``) cannot become
active and is left out of the subproblem. That keeps n = 100 fast.

Starting points need not be feasible: the first subproblem is the projection
``min ||d||^2`` onto the convexified feasible set (no trust region), with constraint
generation for the pairs it left out. Reconfiguration (Eq. 3.2) starts from the
survivors' positions, whose mean is no longer c_o; this step restores feasibility.

Two subproblem backends with the same mathematics, named as in the package's QP
registry (:mod:`mrs_convex.qp`, shared with the safety filter):

* ``"qpsolvers:<name>"`` -- numpy matrices through :func:`qpsolvers.solve_qp`
  (``daqp``, ``quadprog``, ``osqp``, ``clarabel``, ``proxqp``, ``piqp``, ``highs``,
  ``scs``, ``ecos``; whichever are installed), or ``"direct:daqp"`` (the same matrices
  to DAQP without the wrapper). The default is ``qpsolvers:daqp`` up to
  40 robots and ``qpsolvers:piqp`` above (measured, :func:`default_backend`).
* ``"cvxpy:<SOLVER>"`` -- a cvxpy Problem built once with Parameters (DPP) and re-solved
  (``CLARABEL`` by default; ``OSQP``, ``SCS``, ``ECOS``, ``PIQP``, ``PROXQP``, ``DAQP``...).
"""

from __future__ import annotations

import functools
import logging
import math
import time
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import qp
from ..exceptions import SolverError
from .problem import FormationProblem, _value_and_gradient, formation_objective

__all__ = [
    "CvxpySubproblem",
    "QpsolversSubproblem",
    "ScpRun",
    "available_backends",
    "default_backend",
    "make_subproblem",
    "resolve_backend",
    "scp_from_start",
]

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

#: Default backend of ``method="scp"`` (measured fastest, see ``mrs-convex bench formation``):
#: dense DAQP up to :data:`LARGE_N` robots, sparse PIQP above (DAQP's dense active set
#: slows down with the 200 x ~1000 matrices of n = 100: 1.9 s vs 0.66 s a start).
DEFAULT_SCP_BACKEND = "qpsolvers:daqp"
DEFAULT_LARGE_BACKEND = "qpsolvers:piqp"
LARGE_N = 40
#: Iterates must satisfy every constraint to this tolerance (m) to be accepted.
ITERATE_TOL = 1e-7
_SQRT2 = math.sqrt(2.0)
#: Box half-width in units of the proximal step ``max|grad| / rho``.
_BOX_FACTOR = 2.0

# Tight settings so that the returned steps verify (loose defaults leave 1e-4 violations).
_QPSOLVERS_OPTS: dict[str, dict[str, Any]] = {
    "osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 40000, "polish": True},
    "scs": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 100000},
    "clarabel": {"tol_feas": 1e-10, "tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10},
    "piqp": {"eps_abs": 1e-9, "eps_rel": 1e-9},
    "proxqp": {"eps_abs": 1e-10},
    "ecos": {"feastol": 1e-10, "abstol": 1e-10, "reltol": 1e-10},
}
_CVXPY_OPTS: dict[str, dict[str, Any]] = {
    "OSQP": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 40000, "polish": True},
    "SCS": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 100000},
    "CLARABEL": {"tol_feas": 1e-10, "tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10},
    "ECOS": {"feastol": 1e-10, "abstol": 1e-10, "reltol": 1e-10},
    "PIQP": {"eps_abs": 1e-10, "eps_rel": 1e-10},
}
# Amount (m) by which linearised inequalities are tightened, so that a solver tolerance
# does not leave a true violation (larger for the first-order solvers).
_BACKOFF = {"osqp": 1e-8, "scs": 1e-8}


# -- backend naming (the registry in mrs_convex.qp) ------------------------------------
def _qpsolvers_backends() -> tuple[str, ...]:
    return tuple(qp.available_backends(("qpsolvers",))["qpsolvers"])


def available_backends() -> dict[str, list[str]]:
    """Installed subproblem backends, :func:`mrs_convex.qp.available_backends`'s shape:
    ``{"direct": [...], "qpsolvers": [...], "cvxpy": [...]}``."""
    return qp.available_backends()


def default_backend(n_robots: int) -> str:
    """The default SCP backend for ``n_robots`` (:data:`DEFAULT_SCP_BACKEND` or, above
    :data:`LARGE_N` robots and when installed, :data:`DEFAULT_LARGE_BACKEND`)."""
    if n_robots > LARGE_N and "piqp" in _qpsolvers_backends():
        return DEFAULT_LARGE_BACKEND
    return DEFAULT_SCP_BACKEND


def resolve_backend(backend: str | None, n_robots: int = 0) -> tuple[str, str]:
    """Parse a backend name into ``(family, solver)``.

    Accepted forms: those of :func:`mrs_convex.qp.resolve_backend` --
    ``"qpsolvers:daqp"``, ``"direct:daqp"``, ``"cvxpy:CLARABEL"``, ``"cvxpy"`` (its
    default, CLARABEL), ``"qpsolvers"`` (daqp), or a bare solver name (qpsolvers first,
    then cvxpy). ``None`` gives :func:`default_backend` (``n_robots``).

    Raises
    ------
    InvalidInputError
        If the name is malformed or the solver is not installed (the message lists the
        installed ones).
    """
    if backend is None:
        backend = default_backend(n_robots)
    return qp.resolve_backend(backend)


# -- the linearised subproblem -----------------------------------------------------------
@functools.lru_cache(maxsize=64)
def _pair_index(n: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    ia, ib = np.triu_indices(n, 1)
    ia, ib = ia.astype(np.intp), ib.astype(np.intp)
    ia.setflags(write=False)
    ib.setflags(write=False)
    return ia, ib


def _unit(diff: FloatArray, dist: FloatArray, seed_index: Any) -> FloatArray:
    """Unit vectors ``diff / dist``; coincident points get a deterministic direction.

    ``seed_index`` gives each row's index for the direction of a coincident pair: an int
    array, or a callable returning it (evaluated only when some pair coincides).
    """
    ok = dist > 1e-12
    if ok.all():  # the usual case: one division (the same values as the masked one)
        return diff / dist[:, None]
    out = np.empty_like(diff)
    out[ok] = diff[ok] / dist[ok, None]
    idx = seed_index() if callable(seed_index) else seed_index
    ang = 2.399963 * idx[~ok]  # golden angle: distinct directions
    out[~ok] = np.column_stack([np.cos(ang), np.sin(ang)])
    return out


@functools.lru_cache(maxsize=64)
def _faulty_index(n: int, m: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Robot and faulty-robot index of every (robot, faulty) pair, robot-major."""
    fa = np.repeat(np.arange(n), m)
    fj = np.tile(np.arange(m), n)
    fa.setflags(write=False)
    fj.setflags(write=False)
    return fa, fj


@dataclass
class Linearization:
    """The subproblem's constraints at an iterate, as ``rows . d <= h`` blocks.

    ``pairs`` / ``faulty`` / ``walls`` hold the indices kept after pruning.
    """

    pair_a: NDArray[np.intp]
    pair_b: NDArray[np.intp]
    pair_u: FloatArray  # (p, 2) unit vectors q_a - q_b
    pair_h: FloatArray  # (p,) D_ab - d_r  (u.(d_a - d_b) >= -h)
    flt_a: NDArray[np.intp]
    flt_j: NDArray[np.intp]
    flt_u: FloatArray  # (r, 2) unit vectors q_a - q_sf_j
    flt_h: FloatArray  # (r,) D_aj - d_r  (u.d_a >= -h)
    wall_a: NDArray[np.intp]
    wall_j: NDArray[np.intp]
    wall_n: FloatArray  # (s, 2) inward normals
    wall_h: FloatArray  # (s,) slack  (n.d_a >= -h)
    centroid_rhs: FloatArray  # (2,) n c_o - sum q_k  (sum d = rhs)


def linearize(problem: FormationProblem, q: FloatArray, radius: float | None) -> Linearization:
    """Linearised constraints (Eq. 2.8, 2.10, 3.1, 2.11) at ``q``, pruned for ``radius``.

    Parameters
    ----------
    radius
        Largest distance a robot can move in this step (``sqrt(2) Delta``); constraints
        that cannot become active within it are dropped. ``None`` keeps everything.
    """
    n = problem.n
    d_r = problem.params.d_r
    ia, ib = _pair_index(n)
    diff = q[ia] - q[ib]
    dist = np.sqrt(np.vecdot(diff, diff))
    if radius is None:
        ia_k, ib_k, pu = ia, ib, _unit(diff, dist, lambda: np.arange(ia.shape[0]))
        ph = dist - d_r
    else:
        ph = dist - d_r
        keep = ph <= 2 * radius + 1e-12
        if keep.all():
            ia_k, ib_k, pu = ia, ib, _unit(diff, dist, lambda: np.flatnonzero(keep))
        else:
            ia_k, ib_k, ph = ia[keep], ib[keep], ph[keep]
            pu = _unit(diff[keep], dist[keep], lambda: np.flatnonzero(keep))
    m = problem.faulty.shape[0]
    if m:
        fa, fj = _faulty_index(n, m)
        fdiff = (q[:, None, :] - problem.faulty[None, :, :]).reshape(-1, 2)  # = q[fa] - f[fj]
        fdist = np.sqrt(np.vecdot(fdiff, fdiff))
        fh = fdist - d_r
        if radius is None:
            fu = _unit(fdiff, fdist, lambda: np.arange(fa.shape[0]))
        else:
            fk = fh <= radius + 1e-12
            fu = _unit(fdiff[fk], fdist[fk], lambda: np.flatnonzero(fk))
            fa, fj, fh = fa[fk], fj[fk], fh[fk]
    else:
        fa, fj, fu, fh = _NO_INDEX, _NO_INDEX, _NO_ROWS, _NO_VALUES
    slack = q @ problem.normals.T - problem.offsets  # (n, k), >= 0 inside (Eq. 2.8)
    if radius is None:
        wa, wj = np.nonzero(np.ones_like(slack, bool))
    else:
        wa, wj = np.nonzero(slack <= radius + 1e-12)
    return Linearization(
        pair_a=ia_k,
        pair_b=ib_k,
        pair_u=pu,
        pair_h=ph,
        flt_a=fa,
        flt_j=fj,
        flt_u=fu,
        flt_h=fh,
        wall_a=wa,
        wall_j=wj,
        wall_n=problem.normals[wj],
        wall_h=slack[wa, wj],
        centroid_rhs=n * problem.centroid - q.sum(axis=0),
    )


_NO_INDEX = np.zeros(0, np.intp)
_NO_ROWS = np.zeros((0, 2))
_NO_VALUES = np.zeros(0)
for _a in (_NO_INDEX, _NO_ROWS, _NO_VALUES):
    _a.setflags(write=False)


@dataclass
class StepTimes:
    """Accumulated seconds of a subproblem backend."""

    build: float = 0.0
    solve: float = 0.0
    calls: int = 0
    errors: int = 0  # calls in which the backend raised


class QpsolversSubproblem:
    """The SCP subproblem as numpy matrices, solved by :func:`qpsolvers.solve_qp`.

    Parameters
    ----------
    problem
        The formation instance.
    solver
        A qpsolvers solver name (``qpsolvers.available_solvers``).
    family
        ``"qpsolvers"`` or ``"direct"`` (a registry family taking numpy matrices).
    """

    def __init__(self, problem: FormationProblem, solver: str, family: str = "qpsolvers") -> None:
        self.problem = problem
        self.solver = solver
        self.family = family
        self.name = f"{family}:{solver}"
        opts = _QPSOLVERS_OPTS.get(solver, {}) if family == "qpsolvers" else None
        self._backend = qp.make_backend(self.name, opts)
        self.times = StepTimes()
        self.backoff = _BACKOFF.get(solver, 1e-10)
        self.last_error: str | None = None
        self.last_exception: BaseException | None = None
        #: qpsolvers:daqp: the arrays qpsolvers' DAQP interface would build, passed to DAQP
        #: directly (:meth:`_solve_daqp`; same call, same answer, without the wrapper).
        self._daqp = None
        if family == "qpsolvers" and solver == "daqp":
            import daqp

            self._daqp = daqp
            nv = 2 * problem.n
            self._eq = np.zeros((2, nv))  # Eq. 2.11: sum_i d_i = rhs
            self._eq[0, 0::2] = 1.0
            self._eq[1, 1::2] = 1.0
            self._H = np.zeros((nv, nv))

    def solve(
        self, lin: Linearization, grad: FloatArray, rho: float, delta: float | None
    ) -> FloatArray | None:
        """One subproblem: returns the (n, 2) step, or ``None`` if the backend failed."""
        if self._daqp is not None:
            return self._solve_daqp(lin, grad, rho, delta)
        t0 = time.perf_counter()
        n = self.problem.n
        nv = 2 * n
        p = lin.pair_a.shape[0]
        r_f = lin.flt_a.shape[0]
        r_w = lin.wall_a.shape[0]
        nrow = p + r_f + r_w
        # rows of "G d <= h": -u.(d_a - d_b) <= D - d_r (Eq. 2.10), -u.d_a <= D - d_r
        # (Eq. 3.1), -n_j.d_a <= slack (Eq. 2.8)
        ridx = np.arange(nrow)
        a_idx = np.concatenate([lin.pair_a, lin.flt_a, lin.wall_a])
        u_all = np.vstack([lin.pair_u, lin.flt_u, lin.wall_n])
        rows = np.concatenate([ridx, ridx, ridx[:p], ridx[:p]])
        cols = np.concatenate([2 * a_idx, 2 * a_idx + 1, 2 * lin.pair_b, 2 * lin.pair_b + 1])
        vals = np.concatenate([-u_all[:, 0], -u_all[:, 1], lin.pair_u[:, 0], lin.pair_u[:, 1]])
        h_vec = np.concatenate([lin.pair_h, lin.flt_h, lin.wall_h]) - self.backoff
        a_mat = np.zeros((2, nv))
        a_mat[0, 0::2] = 1.0
        a_mat[1, 1::2] = 1.0
        q_vec = -grad.reshape(-1)
        lb = ub = None
        if delta is not None:
            lb = np.full(nv, -delta)
            ub = np.full(nv, delta)
        if self._backend.dense:
            g_mat = np.zeros((nrow, nv))
            np.add.at(g_mat, (rows, cols), vals)
            p_mat = np.eye(nv) * rho
        else:
            import scipy.sparse as sp

            g_mat = sp.csc_matrix((vals, (rows, cols)), shape=(nrow, nv))
            p_mat = sp.identity(nv, format="csc") * rho
            a_mat = sp.csc_matrix(a_mat)
        if nrow == 0:
            g_mat, h_vec = None, None
        t1 = time.perf_counter()
        self.times.build += t1 - t0
        problem = qp.QPProblem(p_mat, q_vec, g_mat, h_vec, a_mat, lin.centroid_rhs, lb, ub)
        x = None
        try:
            x = self._backend.solve(problem).x
        except SolverError as exc:  # backend errors vary by solver; reported via last_error
            cause = exc.__cause__ if exc.__cause__ is not None else exc
            self.last_error = f"{type(cause).__name__}: {cause}"
            self.last_exception = cause
            self.times.errors += 1
        finally:
            self.times.solve += time.perf_counter() - t1
            self.times.calls += 1
        if x is None or not np.all(np.isfinite(x)):
            self.last_error = self.last_error or "no solution returned"
            return None
        return np.asarray(x, dtype=float).reshape(n, 2)

    def _solve_daqp(
        self, lin: Linearization, grad: FloatArray, rho: float, delta: float | None
    ) -> FloatArray | None:
        """:meth:`solve` for ``qpsolvers:daqp`` without the wrapper.

        The arrays are those ``qpsolvers.solvers.daqp_.daqp_solve_problem`` builds from the
        matrices of :meth:`solve` (``blower <= [d; G d; A d] <= bupper``, simple bounds
        first, equality rows sensed 5 with ``blower = -1e30``, DAQP's default settings),
        written in place: the same call to DAQP, so the same step, bit for bit (checked on
        the campaign's formation solves and in ``tests/test_formation.py``).
        """
        t0 = time.perf_counter()
        n = self.problem.n
        nv = 2 * n
        p = lin.pair_a.shape[0]
        r_f = lin.flt_a.shape[0]
        nrow = p + r_f + lin.wall_a.shape[0]
        ms = 0 if delta is None else nv
        mtot = ms + nrow + 2
        # C = [G; A]: G's rows -u.(d_a - d_b) (Eq. 2.10), -u.d_a (Eq. 3.1), -n_j.d_a (Eq. 2.8)
        C = np.zeros((nrow + 2, nv))
        if nrow:
            ridx = np.arange(nrow)
            a_idx = np.concatenate([lin.pair_a, lin.flt_a, lin.wall_a])
            u_all = np.concatenate([lin.pair_u, lin.flt_u, lin.wall_n])
            # row r, columns 2a and 2a + 1 of robot a: C viewed as (rows, robot, xy)
            C3 = C[:nrow].reshape(nrow, n, 2)
            C3[ridx, a_idx] = -u_all
            if p:
                C3[ridx[:p], lin.pair_b] = lin.pair_u
        C[nrow:] = self._eq
        bupper = np.empty(mtot)
        blower = np.full(mtot, -1e30)
        if ms:
            bupper[:ms] = delta
            blower[:ms] = -delta
        # the right-hand sides of Eq. 2.10, 3.1, 2.8 (each minus the back-off), Eq. 2.11
        bupper[ms : ms + nrow] = np.concatenate([lin.pair_h, lin.flt_h, lin.wall_h]) - self.backoff
        bupper[ms + nrow :] = lin.centroid_rhs
        sense = np.zeros(mtot, dtype=np.intc)
        sense[ms + nrow :] = 5
        H = self._H  # = np.eye(nv) * rho (DAQP copies its inputs)
        H.flat[:: nv + 1] = rho
        f = -grad.reshape(-1)
        t1 = time.perf_counter()
        self.times.build += t1 - t0
        x = None
        try:
            x, _, flag, _ = self._daqp.solve(H, f, C, bupper, blower, sense, primal_start=None)
        except Exception as exc:  # DAQP raises plain errors on malformed data
            self.last_error = f"{type(exc).__name__}: {exc}"
            self.last_exception = exc
            self.times.errors += 1
            x, flag = None, 0
        finally:
            self.times.solve += time.perf_counter() - t1
            self.times.calls += 1
        if flag <= 0:
            x = None
        if x is None or not np.all(np.isfinite(x)):
            self.last_error = self.last_error or "no solution returned"
            return None
        return np.asarray(x, dtype=float).reshape(n, 2)


class CvxpySubproblem:
    """The SCP subproblem as one cvxpy Problem with Parameters (DPP), built once.

    All pairs, faulty pairs and half-planes are present; pruned ones are switched off by
    setting their coefficients to 0 and their right-hand side to 1 (``0 >= -1``).
    The proximal term is ``rho * sum_squares(D)`` with ``D`` the step variable and
    ``rho`` a non-negative Parameter (DPP; ``rho * sum_squares(Q - Qk)`` would not be), and
    the trust region is two-sided bounds (``cp.abs(D) <= Delta`` is much slower).

    Parameters
    ----------
    problem
        The formation instance.
    solver
        A cvxpy solver name (``cvxpy.installed_solvers()``).
    """

    family = "cvxpy"

    def __init__(self, problem: FormationProblem, solver: str) -> None:
        import cvxpy as cp

        t0 = time.perf_counter()
        self.problem = problem
        self.solver = solver
        self.name = f"cvxpy:{solver}"
        self.times = StepTimes()
        self.last_error: str | None = None
        self.last_exception: BaseException | None = None
        n = problem.n
        m = problem.faulty.shape[0]
        k = problem.normals.shape[0]
        self._ia, self._ib = _pair_index(n)
        npair = self._ia.shape[0]
        self.d = cp.Variable((n, 2), name="step")
        self.g = cp.Parameter((n, 2), name="grad")
        self.rho = cp.Parameter(nonneg=True, name="rho")
        self.delta = cp.Parameter(nonneg=True, name="delta")
        self.c_rhs = cp.Parameter(2, name="centroid_rhs")
        self.wall_h = cp.Parameter((n, k), name="wall_slack")
        dx, dy = self.d[:, 0], self.d[:, 1]
        cons = [cp.sum(self.d, axis=0) == self.c_rhs, self.d <= self.delta, self.d >= -self.delta]
        cons.append(self.d @ problem.normals.T >= -self.wall_h)  # Eq. 2.8 (exact, shifted)
        if npair:
            self.pux = cp.Parameter(npair, name="pair_ux")
            self.puy = cp.Parameter(npair, name="pair_uy")
            self.ph = cp.Parameter(npair, name="pair_h")
            cons.append(
                cp.multiply(self.pux, dx[self._ia] - dx[self._ib])
                + cp.multiply(self.puy, dy[self._ia] - dy[self._ib])
                >= -self.ph
            )  # Eq. 2.10 linearised
        self._fa = np.repeat(np.arange(n), m)
        if m:
            self.fux = cp.Parameter(n * m, name="faulty_ux")
            self.fuy = cp.Parameter(n * m, name="faulty_uy")
            self.fh = cp.Parameter(n * m, name="faulty_h")
            cons.append(
                cp.multiply(self.fux, dx[self._fa]) + cp.multiply(self.fuy, dy[self._fa])
                >= -self.fh
            )  # Eq. 3.1 linearised
        obj = cp.Minimize(-cp.sum(cp.multiply(self.g, self.d)) + self.rho * cp.sum_squares(self.d))
        self.prob = cp.Problem(obj, cons)
        if not self.prob.is_dcp(dpp=True):  # pragma: no cover - guarded by tests
            raise SolverError("the cvxpy subproblem is not DPP", backend=self.name)
        self.times.build += time.perf_counter() - t0

    def solve(
        self, lin: Linearization, grad: FloatArray, rho: float, delta: float | None
    ) -> FloatArray | None:
        """One subproblem: returns the (n, 2) step, or ``None`` if the backend failed."""
        problem = self.problem
        n = problem.n
        big = 1e3 * (problem.polygon.diameter + 1.0)
        self.g.value = grad
        self.rho.value = 0.5 * rho
        self.delta.value = big if delta is None else delta
        self.c_rhs.value = lin.centroid_rhs
        wall = np.full((n, problem.normals.shape[0]), big)  # pruned walls: never active
        wall[lin.wall_a, lin.wall_j] = lin.wall_h
        self.wall_h.value = wall
        if self._ia.shape[0]:
            ux = np.zeros(self._ia.shape[0])
            uy = np.zeros_like(ux)
            hh = np.ones_like(ux)  # pruned pairs: 0 >= -1
            slot = _pair_slot(n, lin.pair_a, lin.pair_b)
            ux[slot], uy[slot], hh[slot] = lin.pair_u[:, 0], lin.pair_u[:, 1], lin.pair_h
            self.pux.value, self.puy.value, self.ph.value = ux, uy, hh
        m = problem.faulty.shape[0]
        if m:
            fux = np.zeros(n * m)
            fuy = np.zeros_like(fux)
            fh = np.ones_like(fux)
            slot = lin.flt_a * m + lin.flt_j
            fux[slot], fuy[slot], fh[slot] = lin.flt_u[:, 0], lin.flt_u[:, 1], lin.flt_h
            self.fux.value, self.fuy.value, self.fh.value = fux, fuy, fh
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                opts = dict(_CVXPY_OPTS.get(self.solver, {}))
                self.prob.solve(solver=self.solver, warm_start=self.solver != "OSQP", **opts)
        except Exception as exc:  # solver interfaces raise anything (e.g. TypeError: PROXQP)
            self.last_error = f"{type(exc).__name__}: {exc}"
            self.last_exception = exc
            self.times.errors += 1
            return None
        finally:
            wall_t = time.perf_counter() - t0
            stats = getattr(self.prob, "solver_stats", None)
            st = getattr(stats, "solve_time", None) if stats is not None else None
            comp = getattr(self.prob, "compilation_time", None)
            if st is None or not math.isfinite(st):
                st = max(wall_t - (comp or 0.0), 0.0)
            st = min(st, wall_t)
            self.times.solve += st
            self.times.build += wall_t - st  # compile / parameter update / unpacking
            self.times.calls += 1
        if self.prob.status not in ("optimal", "optimal_inaccurate") or self.d.value is None:
            self.last_error = f"status {self.prob.status}"
            return None
        return np.asarray(self.d.value, dtype=float)


def _pair_slot(n: int, a: NDArray[np.intp], b: NDArray[np.intp]) -> NDArray[np.intp]:
    """Position of the pair (a, b), a < b, in ``np.triu_indices(n, 1)`` order."""
    return a * n - a * (a + 1) // 2 + (b - a - 1)


def make_subproblem(
    problem: FormationProblem, backend: str | None
) -> QpsolversSubproblem | CvxpySubproblem:
    """Build the subproblem backend named by ``backend`` (see :func:`resolve_backend`)."""
    family, solver = resolve_backend(backend, problem.n)
    if family in ("qpsolvers", "direct"):
        return QpsolversSubproblem(problem, solver, family)
    try:
        return CvxpySubproblem(problem, solver)
    except SolverError:
        raise
    except Exception as exc:  # cvxpy construction errors are backend failures
        raise SolverError(
            f"cannot build the cvxpy subproblem: {exc}", backend=f"cvxpy:{solver}"
        ) from exc


# -- the SCP iteration ---------------------------------------------------------------------
@dataclass
class ScpRun:
    """Outcome of SCP from one start.

    Attributes
    ----------
    positions
        (n, 2) final iterate (feasible when ``feasible``), or ``None`` if restoration failed.
    objective
        Eq. 2.1 at ``positions`` (maximised), or ``nan``.
    iterations
        Subproblems solved (restoration included).
    status
        ``"optimal"``, ``"max_iter"``, ``"restoration_failed: ..."``.
    feasible
        Whether ``positions`` passed the residual check.
    """

    positions: FloatArray | None
    objective: float
    iterations: int
    status: str
    feasible: bool


def _violation(problem: FormationProblem, q: FloatArray) -> float:
    return problem.max_violation(q)


def _step_violation(
    problem: FormationProblem, q: FloatArray, step: FloatArray, lin: Linearization, delta: float
) -> float:
    """Largest true violation at ``q = q_k + step``, checking only what the step can break.

    Pairs pruned from ``lin`` are provably clear when the step respects the box; if it
    does not (solver tolerance), the full residual is computed instead.
    """
    if float(np.abs(step).max()) > delta * (1 + 1e-6) + 1e-12:
        return problem.max_violation(q)
    d_r = problem.params.d_r
    off = np.add.reduce(q, axis=0) / q.shape[0] - problem.centroid  # = q.mean(axis=0) - c_o
    worst = math.sqrt(off.dot(off))  # Eq. 2.11 (= np.linalg.norm)
    slack = q @ problem.normals.T - problem.offsets  # Eq. 2.8
    worst = max(worst, -float(slack.min()))
    if lin.pair_a.shape[0]:
        dv = q[lin.pair_a] - q[lin.pair_b]
        worst = max(worst, d_r - math.sqrt(np.vecdot(dv, dv).min()))
    if problem.faulty.shape[0]:
        df = q[:, None, :] - problem.faulty[None, :, :]
        worst = max(worst, d_r - math.sqrt(np.vecdot(df, df).min()))
    return max(worst, 0.0)


def _polish_centroid(problem: FormationProblem, q: FloatArray) -> FloatArray:
    """Remove the solver's round-off from Eq. 2.11 by a rigid shift (tiny by construction)."""
    shift = problem.centroid - np.add.reduce(q, axis=0) / q.shape[0]  # c_o - q.mean(axis=0)
    return q + shift if math.sqrt(shift.dot(shift)) < 1e-6 else q  # |shift| (np.linalg.norm)


def restore_feasibility(
    problem: FormationProblem, q0: FloatArray, sub: QpsolversSubproblem | CvxpySubproblem
) -> tuple[FloatArray | None, int]:
    """Project ``q0`` onto the convexified feasible set (one QP, plus constraint generation).

    ``min ||d||^2`` subject to the constraints of Eq. 2.8, 2.10, 3.1, 2.11 linearised at
    ``q0`` (inner approximations: the projection is truly feasible). Pairs far apart at
    ``q0`` are left out at first; any that the projection brought too close are added and
    the QP is solved again.

    Returns
    -------
    positions, qp_count
        The feasible positions (or ``None`` if the QP failed or stayed infeasible).
    """
    d_r = problem.params.d_r
    shift = float(np.linalg.norm(problem.centroid - q0.mean(axis=0)))
    radius = max(d_r, 2.0 * shift)
    q = q0
    calls = 0
    for _ in range(8):
        lin = linearize(problem, q0, radius)
        step = sub.solve(lin, np.zeros_like(q0), 1.0, None)
        calls += 1
        if step is None:
            return None, calls
        q = _polish_centroid(problem, q0 + step)
        viol = _violation(problem, q)
        if viol <= ITERATE_TOL:
            return q, calls
        radius *= 4.0
        if radius > 4 * problem.polygon.diameter + 4 * d_r:
            break
    return None, calls


def scp_from_start(
    problem: FormationProblem,
    q0: FloatArray,
    sub: QpsolversSubproblem | CvxpySubproblem,
    *,
    max_iter: int = 300,
    ftol: float = 1e-9,
) -> ScpRun:
    """Run SCP (module docstring) from ``q0`` until the trust region collapses.

    Parameters
    ----------
    problem
        The instance (Eq. 2.12 / 3.2).
    q0
        (n, 2) start; need not be feasible (restored first).
    sub
        Subproblem backend from :func:`make_subproblem`.
    max_iter
        Largest number of subproblems.
    ftol
        Relative tolerance: stop when the linear model predicts an improvement below
        ``ftol * (1 + |f|)`` from a full-size step, or the trust region is below
        ``ftol`` times the object's diameter.
    """
    q, calls = restore_feasibility(problem, np.asarray(q0, dtype=float), sub)
    if q is None:
        return ScpRun(None, math.nan, calls, f"restoration_failed: {sub.last_error}", False)
    scale = problem.polygon.diameter
    w = problem.params.w
    c = problem.centroid
    f, grad = _value_and_gradient(q, c, w)
    status = "max_iter"
    rho: float | None = None
    fails = 0
    while calls < max_iter:
        gmax = float(np.abs(grad).max())
        if gmax < 1e-14:
            status = "optimal"
            break
        if rho is None:
            rho = gmax / (0.5 * problem.params.d_r)  # first step: at most d_r / 2
        # Box trust region (never tighter than the proximal step's natural size), which
        # also bounds how far a robot moves -> pruning radius sqrt(2) * delta.
        delta = min(_BOX_FACTOR * gmax / rho, 0.25 * scale)
        lin = linearize(problem, q, _SQRT2 * delta)
        step = sub.solve(lin, grad, rho, delta)
        calls += 1
        if step is None:
            fails += 1
            rho *= 4.0
            if fails > 12:
                status = f"backend_failed: {sub.last_error}"
                break
            continue
        pred = float((grad * step).sum())  # linear-model gain of the step
        if pred <= ftol * (1.0 + abs(f)):
            status = "optimal"  # gradient mapping ~ 0: KKT point of the linearisation
            break
        q_new = _polish_centroid(problem, q + step)
        f_new, g_new = _value_and_gradient(q_new, c, w)
        gain = f_new - f
        if gain > 0 and _step_violation(problem, q_new, step, lin, delta) <= ITERATE_TOL:
            q, f, grad, fails = q_new, f_new, g_new, 0
            ratio = gain / pred
            if ratio > 0.75:
                rho *= 0.5
            elif ratio < 0.25:
                rho *= 2.0
        else:
            rho *= 4.0
            fails += 1
        if delta < ftol * scale:
            status = "optimal"
            break
    f = formation_objective(q, c, w)
    return ScpRun(q, f, calls, status, True)
