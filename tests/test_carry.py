"""The no-slip bound with the yaw moment (mrs_convex.carry, issue 16).

The friction forces are checked by an independent LP (scipy HiGHS): the cones are the
regular K-gons inscribed in the Coulomb discs, so a force the LP finds is within the
disc, and a bound r for the disc cones gives feasibility at r cos(pi / K).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import linprog

from mrs_convex.carry import (
    acceleration_bound,
    carry_bound,
    compliant_loads,
    load_vertices,
    moment_free_capacity,
    polygon_vertex_directions,
)
from mrs_convex.exceptions import InvalidInputError
from mrs_convex.onthemove import mover_load_bound

K = 64  # sides of the LP's friction polygons
SIDES = 16  # the filter's acceleration polygon (DynamicsParams.polygon_sides)
VERT = polygon_vertex_directions(SIDES)
SHRINK = math.cos(math.pi / K)
E = np.column_stack([np.cos(2 * np.pi * np.arange(K) / K), np.sin(2 * np.pi * np.arange(K) / K)])


def _friction_lp(p: np.ndarray, n: np.ndarray, a: np.ndarray) -> bool:
    """Friction forces phi_i in n_i * K-gon with sum phi = a and sum p_i x phi_i = 0."""
    k = p.shape[0]
    nv = k * K  # beta_ik >= 0: phi_i = sum_k beta_ik e_k, sum_k beta_ik <= n_i
    a_eq = np.zeros((3, nv))
    for i in range(k):
        sl = slice(i * K, (i + 1) * K)
        a_eq[0, sl] = E[:, 0]
        a_eq[1, sl] = E[:, 1]
        a_eq[2, sl] = p[i, 0] * E[:, 1] - p[i, 1] * E[:, 0]
    a_ub = np.zeros((k, nv))
    for i in range(k):
        a_ub[i, i * K : (i + 1) * K] = 1.0
    res = linprog(
        np.zeros(nv), A_ub=a_ub, b_ub=n, A_eq=a_eq, b_eq=[a[0], a[1], 0.0],
        bounds=(0, None), method="highs",
    )  # fmt: skip
    return res.status == 0


def _radial_lp(p: np.ndarray, n: np.ndarray, d: np.ndarray) -> float:
    """max s with s d in the K-gon set A(n) (LP)."""
    k = p.shape[0]
    nv = k * K + 1
    cost = np.zeros(nv)
    cost[-1] = -1.0
    a_eq = np.zeros((3, nv))
    for i in range(k):
        sl = slice(i * K, (i + 1) * K)
        a_eq[0, sl] = E[:, 0]
        a_eq[1, sl] = E[:, 1]
        a_eq[2, sl] = p[i, 0] * E[:, 1] - p[i, 1] * E[:, 0]
    a_eq[0, -1], a_eq[1, -1] = -d[0], -d[1]
    a_ub = np.zeros((k, nv))
    for i in range(k):
        a_ub[i, i * K : (i + 1) * K] = 1.0
    res = linprog(cost, A_ub=a_ub, b_ub=n, A_eq=a_eq, b_eq=np.zeros(3), bounds=(0, None))
    assert res.status == 0
    return float(-res.fun)


def _two_carriers(x: float, y: float, u: float) -> tuple[np.ndarray, tuple, float]:
    """Carriers (x, +-y), mover at (-u, 0), ZMP at c: R = u |y| / ((x + u) |p|)."""
    car = np.array([[x, y], [x, -y]])
    box = (np.array([-u, 0.0]), np.array([-u, 0.0]))
    return car, box, u * abs(y) / ((x + u) * math.hypot(x, y))


@pytest.mark.parametrize(("x", "y", "u"), [(1.0, 1.0, 1.0), (1.0, 0.5, 1.5), (0.4, 1.2, 0.8)])
def test_two_carriers_on_one_side_closed_form(x: float, y: float, u: float) -> None:
    # loads n_1 = n_2 = u / (2 (x + u)), mover x / (x + u); a pure translation needs
    # f_1x - f_2x = (x / y) F_y: each carrier then needs |F| / 2 * |p| / |y| of friction
    car, box, closed = _two_carriers(x, y, u)
    lam = mover_load_bound(car, [box], 0.0)
    assert 1.0 - lam == pytest.approx(u / (x + u), abs=1e-9)  # today's bound
    for model in ("worst", "compliant"):
        phi = carry_bound(car, [box], 0.0, loads=model)
        assert phi == pytest.approx(closed, abs=1e-6), (model, phi, closed)
    assert closed < 0.95 * (1.0 - lam)  # the moment binds: the new bound is lower
    n = np.full(2, u / (2 * (x + u)))
    # just below the bound every direction is feasible, just above one is not
    for th in np.linspace(0.0, np.pi, 13):
        d = np.array([np.cos(th), np.sin(th)])
        assert _friction_lp(car, n, 0.999 * SHRINK * closed * d)
    assert not _friction_lp(car, n, 1.01 * closed * np.array([0.0, 1.0]))


def test_equals_the_load_share_bound_when_the_moment_does_not_bind() -> None:
    # every support a carrier, the ZMP at c: the carriers' load centre is c, so the
    # proportional friction f_i = n_i m a makes no moment: phi_c = 1 - lambda* = 1
    car = np.array([[1.0, 0.0], [-0.5, 0.8], [-0.5, -0.9], [0.2, 1.1]])
    assert carry_bound(car, [], 0.0) == pytest.approx(1.0, abs=1e-6)
    assert carry_bound(car, [], 0.0, loads="compliant") == pytest.approx(1.0, abs=1e-6)
    # a ZMP disc taken in every direction (not along -a): a small loss (0.06 m, 1 m arms)
    assert 0.97 < carry_bound(car, [], 0.06) < 1.0
    # a hexagon with a mover: under the compliant loads the moment does not bind, the
    # bound is today's 1 - lambda* (the controller's cap), well below phi_c itself
    hexa = 1.5 * np.array([[np.cos(a), np.sin(a)] for a in np.arange(6) * np.pi / 3 + 0.3])
    others, p = hexa[1:], hexa[0]
    box = (p - 0.1, p + 0.1)
    lam = mover_load_bound(others, [box], 0.056)
    assert carry_bound(others, [box], 0.056, loads="compliant", cap=1.0 - lam) == 1.0 - lam
    assert carry_bound(others, [box], 0.056, loads="compliant") > 1.0 - lam + 0.2
    # ... whereas the worst case has a vertex with one carrier opposite the mover (0)
    assert carry_bound(others, [box], 0.056, loads="worst") < 1e-6


def _random_loads(q: np.ndarray, rho: float, rng: np.random.Generator, m: int) -> np.ndarray:
    """m random points of {n >= 0, sum n = 1, c_k . sum n q in the ZMP 8-gon} (LP)."""
    dirs = np.column_stack([np.cos(np.arange(8) * np.pi / 4), np.sin(np.arange(8) * np.pi / 4)])
    a_ub = dirs @ q.T
    out = []
    while len(out) < m:
        sols = []
        for _ in range(3):
            res = linprog(
                rng.normal(size=q.shape[0]), A_ub=a_ub, b_ub=np.full(8, rho),
                A_eq=np.ones((1, q.shape[0])), b_eq=[1.0], bounds=(0, None),
            )  # fmt: skip
            if res.status == 0:
                sols.append(res.x)
        if not sols:
            return np.zeros((0, q.shape[0]))
        w = rng.dirichlet(np.full(len(sols), 0.3))
        out.append(w @ np.array(sols))
    return np.array(out)


def _polygon_points(rng: np.random.Generator, m: int) -> np.ndarray:
    """m points of the unit filter polygon: a vertex or a point on an edge (its extremes)."""
    verts = np.vstack([VERT, -VERT])
    j = rng.integers(0, verts.shape[0], m)
    w = rng.uniform(0.0, 1.0, m)[:, None]
    w[0] = 1.0  # always one vertex
    return w * verts[j] + (1 - w) * verts[(j + 1) % verts.shape[0]]


def test_sampled_loads_are_never_infeasible_below_the_bound() -> None:
    rng = np.random.default_rng(7)
    rho = 0.06
    checked = 0
    for _ in range(12):
        s = int(rng.integers(2, 5))
        ang = np.sort(rng.uniform(0, 2 * np.pi, s + 1))
        rad = rng.uniform(0.6, 1.6, s + 1)
        pts = np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
        car, pm = pts[:s], pts[s]
        half = 0.05
        box = (pm - half, pm + half)
        phi = carry_bound(car, [box], rho)
        assert phi <= 1.0 - mover_load_bound(car, [box], rho) + 1e-9
        if phi <= 1e-6:
            continue
        # the mover anywhere in its box: sample it at random positions, as a support
        for _ in range(3):
            b = pm + rng.uniform(-half, half, 2)
            q = np.vstack([car, b])
            for n in _random_loads(q, rho, rng, 4):
                for a in _polygon_points(rng, 3):
                    assert _friction_lp(car, n[:s], SHRINK * phi * a), (car, b, n, phi)
                    checked += 1
    assert checked > 100


def test_capacity_matches_the_lp() -> None:
    rng = np.random.default_rng(3)
    for _ in range(6):
        k = int(rng.integers(2, 5))
        p = rng.uniform(-1.5, 1.5, (k, 2))
        n = rng.dirichlet(np.ones(k)) * rng.uniform(0.3, 1.0)
        r = float(moment_free_capacity(p, n[None, :], SIDES)[0])
        s_k = min(_radial_lp(p, n, d) for d in VERT)
        # the K-gon cones lie between cos(pi / K) times the discs and the discs
        assert r * SHRINK - 1e-7 <= s_k <= r + 1e-7
        assert r <= n.sum() + 1e-12


def test_acceleration_bound_covers_its_own_zmp_disc() -> None:
    # the mover's box spans 0.2 m: phi is the ZMP disc's fixed point, sound both ways
    car = np.array([[2.29, 0.36], [0.0, 1.73], [-2.29, 0.36]])
    p = np.array([2.0, -0.54])
    box = (p - 0.1, p + 0.1)
    rho = 0.15 * 0.75 * 0.5
    cap = 1.0 - mover_load_bound(car, [box], rho)
    phi = acceleration_bound(car, [box], rho, "compliant", SIDES, cap)
    f_full = carry_bound(car, [box], rho, "compliant", SIDES)
    assert f_full < phi <= cap  # better than the whole disc, never above today's bound
    assert phi <= carry_bound(car, [box], rho * phi, "compliant", SIDES) + 1e-12


def test_compliant_loads_hold_below_the_bound() -> None:
    # the controller's model: loads of equal springs for a ZMP in the disc of radius
    # rho_z phi and the mover anywhere in its box
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(8):
        s = int(rng.integers(2, 5))
        ang = np.sort(rng.uniform(0, 2 * np.pi, s + 1))
        pts = 1.2 * np.column_stack([np.cos(ang), np.sin(ang)])
        car, pm = pts[:s], pts[s]
        box = (pm - 0.1, pm + 0.1)
        rho = 0.056
        cap = 1.0 - mover_load_bound(car, [box], rho)
        phi = acceleration_bound(car, [box], rho, "compliant", SIDES, cap)
        if phi <= 1e-6:
            continue
        for _ in range(6):
            b = pm + rng.uniform(-0.1, 0.1, 2)
            z = rng.uniform(-1, 1, 2)
            z *= rho * phi * rng.uniform() / max(np.linalg.norm(z), 1e-12)
            n = compliant_loads(np.vstack([car, b])[None], z[None])[0]
            if np.any(np.isnan(n)):
                continue
            for a in _polygon_points(rng, 2):
                assert _friction_lp(car, n[:s], SHRINK * phi * a), (car, b, z, phi)
                checked += 1
    assert checked > 40


def test_worst_case_vertices_cover_the_polytope() -> None:
    # every LP vertex of the load polytope (random costs) is among load_vertices' rows
    rng = np.random.default_rng(11)
    car = np.array([[1.2, 0.3], [-0.4, 1.0], [-0.7, -0.9], [0.5, -1.1]])
    box = (np.array([0.6, 0.5]), np.array([0.8, 0.7]))
    rho = 0.08
    rows = load_vertices(car, [box], rho)
    corners = np.array([[0.6, 0.5], [0.8, 0.5], [0.8, 0.7], [0.6, 0.7]])
    q = np.vstack([car, corners])
    dirs = np.column_stack([np.cos(np.arange(8) * np.pi / 4), np.sin(np.arange(8) * np.pi / 4)])
    assert np.all(rows >= -1e-12) and np.all(rows.sum(axis=1) <= 1 + 1e-9)
    assert np.all(np.count_nonzero(rows > 1e-12, axis=1) <= 3)
    for _ in range(40):
        res = linprog(
            rng.normal(size=q.shape[0]), A_ub=dirs @ q.T, b_ub=np.full(8, rho),
            A_eq=np.ones((1, q.shape[0])), b_eq=[1.0], bounds=(0, None), method="highs-ds",
        )  # fmt: skip
        assert res.status == 0
        dist = np.abs(rows - res.x[:4]).max(axis=1).min()
        assert dist < 1e-7


def test_compliant_loads_are_the_plane_distribution() -> None:
    pts = np.array([[[1.0, 0.0], [-1.0, 0.5], [-0.5, -1.0], [0.4, 1.0]]])
    z = np.array([[0.1, -0.05]])
    n = compliant_loads(pts, z)[0]
    assert n.sum() == pytest.approx(1.0) and n @ pts[0] == pytest.approx(z[0])
    # n_i = alpha + beta . p_i (all positive here): the loads lie on a plane
    a = np.column_stack([np.ones(4), pts[0]])
    coef, *_ = np.linalg.lstsq(a, n, rcond=None)
    assert a @ coef == pytest.approx(n, abs=1e-12)
    # a ZMP far to one side lifts a support off: n >= 0 with the equations still met
    z2 = np.array([[0.9, 0.0]])
    n2 = compliant_loads(pts, z2)[0]
    assert np.all(n2 >= 0) and np.any(n2 == 0) and n2 @ pts[0] == pytest.approx(z2[0])
    assert np.all(np.isnan(compliant_loads(pts, np.array([[3.0, 0.0]]))))


def test_bad_input() -> None:
    with pytest.raises(InvalidInputError):
        carry_bound(np.zeros((2, 2)), [], 0.1, loads="elastic")
    with pytest.raises(InvalidInputError):
        carry_bound(np.zeros((2, 2)), [(np.ones(2), np.zeros(2))], 0.1)
    with pytest.raises(InvalidInputError):
        moment_free_capacity(np.zeros((2, 2)), np.array([[-0.5, 0.2]]))
