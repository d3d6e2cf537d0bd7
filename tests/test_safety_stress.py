"""Stress scenarios: the thesis IAPF alone breaks a guarantee, the filtered run keeps it.

Each test drives a minimal explicit-Euler loop ``q += dt * u`` with the force laws of
``mrs_convex.iapf`` (large time step, strong attraction, narrow edge field, obstacles close
to a corner or to the path), once raw and once through :class:`SafetyFilter`, and checks
(1) the raw run violates (leaves the object / collides / tips it), (2) the filtered run
never does and every discrete-time barrier condition ``h(q+) >= (1 - gamma) h(q)`` holds
at every step, (3) the filtered run still reaches the same goal.
"""

from __future__ import annotations

import numpy as np
import pytest

from mrs_convex import ConvexPolygon, IAPFParams, SafetyFilter, SafetyParams
from mrs_convex.geometry import balance_halfplanes, hull_margin
from mrs_convex.iapf import attractive_force, cap_speed, robot_forces, transport_forces

GOAL_TOL = 0.01
GAMMA = SafetyParams().gamma
RHO_C = IAPFParams().rho_c


def _run_mover(polygon, start, goal, obstacles, params, dt, filt=None, supports=None):
    q = np.asarray(start, float).copy()
    path = [q.copy()]
    statuses = []
    for _ in range(400):
        u = robot_forces(q, goal, polygon, obstacles, params).command
        if filt is not None:
            res = filt.filter_mover(q, u, polygon, obstacles, supports)
            statuses.append(res.status)
            u = res.command
        q = q + dt * u
        path.append(q.copy())
        if np.linalg.norm(q - goal) < GOAL_TOL:
            break
    return np.array(path), statuses


def _assert_decay(h: np.ndarray) -> None:
    """h[k+1] >= (1 - gamma) h[k] for every step (rows: steps, columns: barriers)."""
    assert np.all(h[1:] >= (1 - GAMMA) * h[:-1] - 1e-8)


# a pentagon with a corner at (4, 0); the goal sits 0.12 m above that corner's edge
PENTAGON = ConvexPolygon([[0, 0], [4, 0], [4.5, 2], [3, 3.2], [0.5, 3]])
CORNER_CASE = {
    "start": np.array([1.5, 1.5]),
    "goal": np.array([3.85, 0.12]),
    "obstacles": np.array([[3.4, 0.5]]),  # close to the corner and to the way there
    "params": IAPFParams(k_att=30.0, rho_e=0.02),  # strong attraction, narrow edge field
    "dt": 0.05,  # k_att * dt = 1.5: every Euler step overshoots
}


def test_keep_in_and_collision_stress_corner():
    c = CORNER_CASE
    raw, _ = _run_mover(PENTAGON, c["start"], c["goal"], c["obstacles"], c["params"], c["dt"])
    raw_clear = np.linalg.norm(raw - c["obstacles"][0], axis=1)
    assert np.min(PENTAGON.boundary_distance(raw)) < -0.1  # the thesis IAPF leaves the object
    assert np.min(raw_clear) < RHO_C  # ... and enters the collision range

    filt = SafetyFilter(SafetyParams(), c["params"], c["dt"])
    path, statuses = _run_mover(
        PENTAGON, c["start"], c["goal"], c["obstacles"], c["params"], c["dt"], filt
    )
    assert np.linalg.norm(path[-1] - c["goal"]) < GOAL_TOL  # same goal reached
    assert set(statuses) == {"ok"}
    edges = PENTAGON.signed_distances(path)
    clear = np.linalg.norm(path - c["obstacles"][0], axis=1)[:, None] - RHO_C
    assert np.min(edges) >= 0 and np.min(clear) >= 0
    _assert_decay(edges)
    _assert_decay(clear)


def test_stress_with_every_backend_is_equally_safe():
    """Same scenario through a sparse interior-point backend and the cvxpy problem."""
    c = CORNER_CASE
    for backend in ("osqp", "cvxpy"):
        filt = SafetyFilter(SafetyParams(backend=backend), c["params"], c["dt"])
        path, statuses = _run_mover(
            PENTAGON, c["start"], c["goal"], c["obstacles"], c["params"], c["dt"], filt
        )
        assert set(statuses) == {"ok"}, backend
        assert np.linalg.norm(path[-1] - c["goal"]) < GOAL_TOL, backend
        assert np.min(PENTAGON.signed_distances(path)) >= 0, backend
        assert np.min(np.linalg.norm(path - c["obstacles"][0], axis=1)) >= RHO_C, backend


def test_balance_stress_overshoot_would_tip_the_object():
    square = ConvexPolygon([[0, 0], [2, 0], [2, 2], [0, 2]])
    supports = np.array([[0.3, 0.3], [1.7, 0.3]])  # do not hold c_o = (1, 1) alone
    start, goal = np.array([0.25, 1.8]), np.array([1.55, 1.62])  # both balanced
    params, dt = IAPFParams(k_att=30.0), 0.05
    c_o = square.centroid
    assert hull_margin(c_o, np.vstack([supports, start])) > 0
    assert hull_margin(c_o, np.vstack([supports, goal])) > SafetyParams().balance_margin

    raw, _ = _run_mover(square, start, goal, supports, params, dt)
    raw_depth = [hull_margin(c_o, np.vstack([supports, p])) for p in raw]
    assert min(raw_depth) < -0.02  # the overshoot tips the object

    filt = SafetyFilter(SafetyParams(), params, dt)
    path, statuses = _run_mover(square, start, goal, supports, params, dt, filt, supports)
    assert np.linalg.norm(path[-1] - goal) < GOAL_TOL
    depth = [hull_margin(c_o, np.vstack([supports, p])) for p in path]
    assert min(depth) > 0.0 and set(statuses) == {"ok"}
    normals, offsets = balance_halfplanes(c_o, supports)
    _assert_decay(path @ normals.T - offsets)


def test_transport_stress_obstacle_beside_the_path():
    params, dt = IAPFParams.transport(), 0.1  # Table 4.1; 1 m per step at v_max
    formation = np.array([[-0.6, -0.4], [0.6, -0.4], [0.6, 0.4], [-0.6, 0.4]])
    obstacles = np.array([[2.5, 0.55]])
    goal = np.array([5.0, 0.0])

    def run(filt):
        c = np.zeros(2)
        dists = []
        for _ in range(400):
            robots = formation + c
            dists.append(np.linalg.norm(robots[:, None] - obstacles[None], axis=-1).ravel())
            v = transport_forces(c, goal, robots, obstacles, params).command
            if filt is not None:
                res = filt.filter_transport(robots, v, obstacles)
                assert res.status == "ok"
                v = res.command
            c = c + dt * v
            if np.linalg.norm(c - goal) < GOAL_TOL:
                break
        return c, np.array(dists)

    _, raw = run(None)
    assert raw.min() < RHO_C
    c_end, dists = run(SafetyFilter(SafetyParams(), params, dt))
    assert np.linalg.norm(c_end - goal) < GOAL_TOL
    assert dists.min() >= RHO_C
    _assert_decay(dists - RHO_C)


def test_multi_mover_stress_crossing_paths():
    poly = ConvexPolygon([[0, 0], [4, 0], [4, 3], [0, 3]])
    params, dt = IAPFParams(), 0.05
    starts = np.array([[0.5, 1.5], [3.5, 1.6], [2.0, 0.4]])
    goals = np.array([[3.5, 1.5], [0.5, 1.4], [2.0, 2.6]])
    iu = np.triu_indices(3, 1)

    def run(filt):
        Q = starts.copy()
        gaps = []
        for _ in range(400):
            gaps.append(np.linalg.norm(Q[iu[0]] - Q[iu[1]], axis=1))
            U = np.array([cap_speed(attractive_force(Q[i], goals[i], 2.0), 10.0) for i in range(3)])
            if filt is not None:
                res = filt.filter_movers(Q, U, poly, np.zeros((0, 2)))
                assert res.status == "ok"
                U = res.command
            Q = Q + dt * U
            if np.all(np.linalg.norm(Q - goals, axis=1) < GOAL_TOL):
                break
        return Q, np.array(gaps)

    _, raw = run(None)
    assert raw.min() < RHO_C
    Q, gaps = run(SafetyFilter(SafetyParams(), params, dt))
    assert np.all(np.linalg.norm(Q - goals, axis=1) < GOAL_TOL)
    assert gaps.min() >= RHO_C
    _assert_decay(gaps - RHO_C)


@pytest.mark.parametrize("dt", [0.002, 0.02])
def test_filter_is_a_no_op_on_the_thesis_nominal_run(dt):
    """Far from every barrier, the filter must not change the thesis's behaviour."""
    square = ConvexPolygon([[0, 0], [4, 0], [4, 4], [0, 4]])
    params = IAPFParams()
    filt = SafetyFilter(SafetyParams(), params, dt)
    raw, _ = _run_mover(square, [1.0, 1.0], np.array([3.0, 2.5]), np.zeros((0, 2)), params, dt)
    path, _ = _run_mover(
        square, [1.0, 1.0], np.array([3.0, 2.5]), np.zeros((0, 2)), params, dt, filt
    )
    np.testing.assert_allclose(path, raw)


# -- through the real stage loops ---------------------------------------------------------
def test_transport_stage_fails_raw_and_succeeds_filtered():
    from mrs_convex import MotionParams, Obstacle
    from mrs_convex.transport import transport

    poly = ConvexPolygon([[-0.8, -0.6], [0.8, -0.6], [0.8, 0.6], [-0.8, 0.6]])
    robots = np.array([[-0.6, -0.4], [0.6, -0.4], [0.6, 0.4], [-0.6, 0.4]])
    obstacles = [Obstacle("A", np.array([2.5, 0.55]))]
    motion = MotionParams(dt=0.1)  # Table 4.1 IAPF, 1 m per step at v_max
    raw = transport(poly, robots, [5.0, 0.0], obstacles, motion=motion)
    assert not raw.success and "collision" in raw.failure
    assert raw.min_clearance < RHO_C
    safe = transport(poly, robots, [5.0, 0.0], obstacles, motion=motion, safety=SafetyParams())
    assert safe.success and safe.failure is None
    assert safe.min_clearance >= RHO_C
    assert any(safe.safety_changed)
    assert [e.kind for e in safe.events][-1] == "goal_reached"


def test_reconfigure_stage_fails_raw_and_succeeds_filtered():
    from mrs_convex import MotionParams, Obstacle
    from mrs_convex.reposition import reconfigure

    positions = np.array([[1.0, 1.0], [3.0, 0.8], [3.2, 2.3], [1.2, 2.4], [2.2, 1.6]])
    targets = np.array([[3.85, 0.12], [3.4, 2.5], [1.0, 2.5], [0.8, 0.6]])  # one by a corner
    obstacles = [Obstacle("A", np.array([3.4, 0.5]))]
    kw = {
        "iapf": CORNER_CASE["params"],
        "motion": MotionParams(dt=CORNER_CASE["dt"]),
        "targets": targets,
    }
    raw = reconfigure(PENTAGON, positions, [5], obstacles, **kw)
    assert not raw.success and "collided with A" in raw.failure
    safe = reconfigure(PENTAGON, positions, [5], obstacles, safety=SafetyParams(), **kw)
    assert safe.success and safe.failure is None
    assert sum(e.kind == "reached" for e in safe.events) == 4
    assert safe.min_clearance >= RHO_C and safe.min_boundary_margin >= 0
    assert safe.min_balance_margin > 0
