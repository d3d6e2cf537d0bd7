"""Tests of mrs_convex.planning: exact free space, the complete planner, proofs of no path."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.ndimage import label as nd_label
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from mrs_convex.exceptions import InvalidInputError
from mrs_convex.geometry import ConvexPolygon, Obstacle
from mrs_convex.iapf import choose_temporary_target, robot_forces
from mrs_convex.params import IAPFParams, MotionParams
from mrs_convex.planning import (
    FreeSpace,
    PlannerParams,
    WaypointFollower,
    plan_path,
    plan_robot_escape,
    plan_transport_escape,
    robot_free_space,
    separating_wall,
    transport_free_space,
)

# -- the case of issue 15 ----------------------------------------------------------------
OBJECT = ConvexPolygon([[5.2, 0.3], [2.4, 4.5], [-2.6, 4.2], [-5, -0.2], [-2.3, -4.4], [2.7, -4.1]])
#: What robot 3 avoids at its trap: C, B, E, failed robot 1, robot 2 (arrived), 4, 5, 6.
OBS = np.array(
    [[-1.25, 0.5], [-1.25, -0.45], [-1.25, 1.45], [3, 2], [0, 3.2], [-3, -2], [0, -3.2], [3, -2]],
    dtype=float,
)
LABELS = ["C", "B", "E", "robot 1", "robot 2", "robot 4", "robot 5", "robot 6"]
TRAP = np.array([-1.7539107813236121, 0.5])
TARGET = np.array([0.5, 0.5])
RHO_C = IAPFParams().rho_c


def chain_clearance(space: FreeSpace, start, waypoints) -> float:
    """Exact smallest margin of the polyline start -> waypoints against the hard space."""
    pts = np.vstack([start, waypoints])
    return min(space.segment_clearance(a, b) for a, b in itertools.pairwise(pts))


def test_issue_case_thesis_rule_has_no_candidate_but_the_planner_finds_a_way():
    iapf = IAPFParams()
    choice = choose_temporary_target(TRAP, TARGET, OBJECT, OBS, iapf)
    assert choice.target is None and "no feasible temporary target" in choice.reason
    plan = plan_robot_escape(TRAP, TARGET, OBJECT, OBS, LABELS, rho_c=RHO_C)
    assert plan.status == "path"
    assert plan.passes == ("C",)
    np.testing.assert_allclose(plan.waypoints[-1], TARGET)
    space = robot_free_space(OBJECT, OBS, LABELS, rho_c=RHO_C)
    # every chord between successive temporary targets keeps clearance - sagitta >= 0.025 m
    assert chain_clearance(space, TRAP, plan.waypoints) >= 0.5 * plan.clearance - 1e-9
    assert plan.clearance == PlannerParams().clearance
    # shortest: at least the straight distance, and shorter than going around B or E too
    assert np.linalg.norm(TARGET - TRAP) < plan.length < 2.6
    assert sum(p.length for p in plan.pieces) == pytest.approx(plan.length, rel=1e-9)


def test_issue_case_iapf_follows_the_waypoints_to_the_target():
    """Successive temporary targets with the thesis force law (Eq. 3.11) reach the target."""
    iapf, motion = IAPFParams(), MotionParams()
    plan = plan_robot_escape(TRAP, TARGET, OBJECT, OBS, LABELS, rho_c=RHO_C)
    follower = WaypointFollower(plan.waypoints, motion.temp_tol)
    q = TRAP.copy()
    steps, min_clear = 0, math.inf
    while steps < 5000:
        goal = follower.target(q)
        if follower.on_last and np.linalg.norm(goal - q) <= motion.goal_tol:
            break
        q = q + motion.dt * robot_forces(q, goal, OBJECT, OBS, iapf).command
        min_clear = min(min_clear, float(np.min(np.linalg.norm(OBS - q, axis=1))))
        steps += 1
    assert np.linalg.norm(q - TARGET) <= motion.goal_tol
    assert follower.index == len(plan.waypoints) - 1
    assert min_clear > iapf.rho_c
    assert steps * motion.dt < 3.0


def test_enclosed_target_is_no_path_naming_the_obstacles():
    ring = TARGET + 0.33 * np.array(
        [[math.cos(a), math.sin(a)] for a in (math.pi / 2, math.pi * 7 / 6, math.pi * 11 / 6)]
    )
    obs = np.vstack([ring, OBS[3:]])
    labels = ["C", "B", "E", *LABELS[3:]]
    plan = plan_robot_escape(TRAP, TARGET, OBJECT, obs, labels, rho_c=RHO_C)
    assert plan.status == "no_path"
    assert sorted(plan.blocking) == ["B", "C", "E"]
    assert plan.encloses == "goal" and plan.bounds == ()
    assert plan.explain("robot 3") == "no path: robot 3's target is enclosed by B, C, E"
    assert plan.wall is not None and plan.wall.winding_start == 0
    assert abs(plan.wall.winding_goal) == 1
    # the proof does not depend on the planner: the wall alone says so
    space = robot_free_space(OBJECT, obs, labels, rho_c=RHO_C)
    wall = separating_wall(space, TRAP, TARGET, clearance=plan.clearance)
    assert wall is not None and sorted(wall.discs) == ["B", "C", "E"]
    # the start enclosed instead
    back = plan_robot_escape(TARGET, TRAP, OBJECT, obs, labels, rho_c=RHO_C)
    assert back.status == "no_path" and back.encloses == "start"
    assert back.explain("robot 3") == "no path: robot 3's position is enclosed by B, C, E"


def test_wall_across_the_object_with_its_boundary_separates():
    square = ConvexPolygon([[0, 0], [4, 0], [4, 4], [0, 4]])
    wall_obs = np.array([[x, 2.0] for x in np.arange(0.2, 4.0, 0.5)])
    labels = [f"W{j}" for j in range(len(wall_obs))]
    plan = plan_robot_escape([2, 1], [2, 3], square, wall_obs, labels, rho_c=0.3)
    assert plan.status == "no_path" and plan.encloses == "separates"
    assert set(plan.blocking) == set(labels)
    assert any(b.startswith("object edge") for b in plan.bounds)
    assert "object boundary separate robot 7's position from its target" in plan.explain("robot 7")
    # without the end discs the wall does not reach both edges: a way exists
    open_plan = plan_robot_escape([2, 1], [2, 3], square, wall_obs[1:], labels[1:], rho_c=0.3)
    assert open_plan.status == "path"
    space = robot_free_space(square, wall_obs[1:], labels[1:], rho_c=0.3)
    assert chain_clearance(space, [2, 1], open_plan.waypoints) >= 0


def test_narrow_gap_uses_the_fallback_clearance():
    square = ConvexPolygon([[0, 0], [4, 0], [4, 4], [0, 4]])
    # two discs 0.62 apart (gap 0.02 beyond 2 rho_c) touching the two side edges
    obs = np.array([[-0.3, 2.0], [1.7, 2.0], [2.32, 2.0], [4.3, 2.0]])
    obs = np.array([[x, 2.0] for x in (0.0, 0.55, 1.1, 1.65, 2.27, 2.82, 3.37, 3.92)])
    labels = [f"W{j}" for j in range(len(obs))]
    params = PlannerParams(boundary_clearance=0.0)
    plan = plan_robot_escape([2, 1], [2, 3], square, obs, labels, rho_c=0.3, params=params)
    assert plan.status == "path"
    assert plan.clearance == params.min_clearance
    assert plan.stats["passes"] == 2
    space = robot_free_space(square, obs, labels, rho_c=0.3)
    assert chain_clearance(space, [2, 1], plan.waypoints) >= 0
    # with the gap closed, no path: proved with the fallback clearance
    obs2 = obs.copy()
    obs2[4:] -= [0.03, 0]
    closed = plan_robot_escape([2, 1], [2, 3], square, obs2, labels, rho_c=0.3, params=params)
    assert closed.status == "no_path" and closed.clearance == params.min_clearance


def test_goal_inside_an_obstacle_and_bad_input():
    plan = plan_robot_escape(TRAP, [-1.25, 0.6], OBJECT, OBS, LABELS, rho_c=RHO_C)
    assert plan.status == "no_path" and plan.blocking == ("C",)
    assert (
        plan.explain("robot 3") == "no path: robot 3's target lies inside the collision range of C"
    )
    outside = plan_robot_escape(TRAP, [9, 9], OBJECT, OBS, LABELS, rho_c=RHO_C)
    assert outside.status == "no_path" and outside.bounds[0].startswith("object edge")
    with pytest.raises(InvalidInputError, match="collision range of B"):
        plan_robot_escape([-1.25, -0.4], TARGET, OBJECT, OBS, LABELS, rho_c=RHO_C)
    with pytest.raises(InvalidInputError, match="min_clearance"):
        PlannerParams(clearance=0.01, min_clearance=0.02)
    with pytest.raises(InvalidInputError, match="sagitta"):
        PlannerParams(sagitta=0.01)
    with pytest.raises(InvalidInputError, match="labels"):
        robot_free_space(OBJECT, OBS, LABELS[:3], rho_c=RHO_C)
    with pytest.raises(InvalidInputError, match="rho_c"):
        robot_free_space(OBJECT, OBS, LABELS, rho_c=-1)
    with pytest.raises(InvalidInputError, match="do not bound"):
        FreeSpace(np.zeros((0, 2)), np.zeros(0), (), np.array([[1.0, 0.0]]), np.zeros(1))
    same = plan_path(robot_free_space(OBJECT, OBS, LABELS, rho_c=RHO_C), TRAP, TRAP)
    assert same.status == "path" and same.length == 0.0


def test_obstacle_objects_and_balance_cone_are_part_of_the_free_space():
    obstacles = [Obstacle(lab, p) for lab, p in zip(LABELS[:3], OBS[:3], strict=True)]
    space = robot_free_space(OBJECT, obstacles, rho_c=RHO_C)
    assert space.labels == ("C", "B", "E")
    # supports that hold c_o only with the mover on the right: the cone cuts the left off
    supports = np.array([[3.0, 2.0], [3.0, -2.0]])
    cone = robot_free_space(OBJECT, obstacles, rho_c=RHO_C, supports=supports)
    assert cone.bound_labels[-2:] == ("balance cone", "balance cone")
    assert bool(cone.contains([[-2.0, 0.0]])[0]) is True
    assert bool(cone.contains([[4.0, 0.0]])[0]) is False
    plan = plan_path(cone, [-0.8, 0.5], [-3.5, 0.5])
    assert plan.status == "path" and plan.passes
    assert chain_clearance(cone, [-0.8, 0.5], plan.waypoints) >= 0
    # a target the mover could only reach by tipping the object
    tip = plan_path(cone, [-0.8, 0.0], [-2.0, 3.0])
    assert tip.status == "no_path" and tip.bounds == ("balance cone",)


# -- the rigid MRS: configuration space of the centroid ----------------------------------


@settings(max_examples=60, deadline=None)
@given(
    robots=st.lists(st.tuples(st.floats(-2, 2), st.floats(-2, 2)), min_size=1, max_size=5),
    obstacles=st.lists(st.tuples(st.floats(-4, 4), st.floats(-4, 4)), min_size=1, max_size=6),
    probe=st.tuples(st.floats(-4, 4), st.floats(-4, 4)),
)
def test_transport_cspace_is_exact_for_translation(robots, obstacles, probe):
    q = np.array(robots)
    o = np.array(obstacles)
    c = q.mean(axis=0)
    space = transport_free_space(c, q, o, rho_c=0.3)
    p = np.array(probe)
    moved = q + (p - c)  # every robot translated with the centroid
    clearance = np.min(np.linalg.norm(moved[:, None, :] - o[None, :, :], axis=-1)) - 0.3
    assert space.clearance(p)[0] == pytest.approx(clearance, abs=1e-9)


def test_transport_plan_keeps_every_robot_clear():
    robots = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    c = robots.mean(axis=0)
    obstacles = np.array([[3.0, 0.0], [3.0, 0.5], [3.0, -0.9], [5.5, 1.2]])
    labels = ["A", "B", "D", "robot 5"]
    goal = np.array([7.0, 0.0])
    plan = plan_transport_escape(
        c, goal, robots, obstacles, labels, rho_c=0.3, robot_ids=[1, 2, 3, 4]
    )
    assert plan.status == "path" and plan.frame == "centroid"
    assert all("(robot" in p for p in plan.passes)
    pts = np.vstack([c, plan.waypoints])
    for a, b in itertools.pairwise(pts):
        for t in np.linspace(0, 1, 200):
            cen = a + t * (b - a)
            rob = robots + (cen - c)
            d = np.linalg.norm(rob[:, None, :] - obstacles[None, :, :], axis=-1)
            assert d.min() >= 0.3 + 0.5 * plan.clearance - 1e-9
    # a goal where a robot would stand on an obstacle
    bad = plan_transport_escape(c, [2.0, 1.0], robots, obstacles, labels, rho_c=0.3)
    assert bad.status == "no_path" and bad.blocking == ("A (robot 4)",)


# -- random instances against a grid reference -------------------------------------------

CLEAR = 0.02  # single pass: clearance == min_clearance, no boundary clearance
PARAMS = PlannerParams(
    clearance=CLEAR, min_clearance=CLEAR, boundary_clearance=0.0, min_boundary_clearance=0.0
)


def _inflated(space: FreeSpace, by: float, bclear: float = 0.0) -> FreeSpace:
    return FreeSpace(
        space.centres,
        space.radii + by,
        space.labels,
        space.normals,
        space.offsets + bclear,
        space.bound_labels,
    )


def _grid(space: FreeSpace, s, g, h: float):
    """Cell centres of a grid of pitch h over the region the paths can use."""
    if space.bounded:
        from mrs_convex.planning import _halfplane_polygon

        poly = _halfplane_polygon(space.normals, space.offsets, 10.0)
        lo, hi = poly.min(axis=0) - h, poly.max(axis=0) + h
    else:
        pts = np.vstack(
            [space.centres + space.radii[:, None], space.centres - space.radii[:, None]]
        )
        pts = np.vstack([pts, s, g])
        lo, hi = pts.min(axis=0) - 6 * h, pts.max(axis=0) + 6 * h
    xs = np.arange(lo[0], hi[0] + h, h)
    ys = np.arange(lo[1], hi[1] + h, h)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    return np.column_stack([X.ravel(), Y.ravel()]), X.shape


def _grid_connected_liberal(space: FreeSpace, s, g, h: float) -> bool:
    """8-connected flood fill with obstacles deflated by h: connected if F connects s, g."""
    cells, shape = _grid(space, s, g, h)
    free = (_inflated(space, -h, -h).clearance(cells) >= 0).reshape(shape)
    lab, _ = nd_label(free, structure=np.ones((3, 3)))
    lo = cells.reshape(*shape, 2)[0, 0]
    idx_s = tuple(np.round((np.asarray(s) - lo) / h).astype(int))
    idx_g = tuple(np.round((np.asarray(g) - lo) / h).astype(int))
    return lab[idx_s] != 0 and lab[idx_s] == lab[idx_g]


_MOVES = [(1, 0), (0, 1), (1, 1), (1, -1), (2, 1), (1, 2), (2, -1), (1, -2)]


def _grid_shortest_conservative(space: FreeSpace, s, g, h: float) -> float:
    """16-connected grid shortest path among cells with clearance >= h*sqrt(5)/2.

    Every grid edge is then free, so the result (inf if none) is the length of a real
    free path: an upper bound of the shortest path.
    """
    cells, shape = _grid(space, s, g, h)
    need = h * math.sqrt(5) / 2
    free = (space.clearance(cells) >= need).reshape(shape)
    nx, ny = shape
    ids = np.arange(nx * ny).reshape(shape)
    us, vs, ws = [], [], []
    for dx, dy in _MOVES:
        xa = slice(max(0, -dx), nx - max(0, dx))
        ya = slice(max(0, -dy), ny - max(0, dy))
        xb = slice(max(0, dx), nx - max(0, -dx))
        yb = slice(max(0, dy), ny - max(0, -dy))
        ok = free[xa, ya] & free[xb, yb]
        us.append(ids[xa, ya][ok])
        vs.append(ids[xb, yb][ok])
        ws.append(np.full(int(ok.sum()), h * math.hypot(dx, dy)))
    n = nx * ny
    # s and g join every free cell within 2h whose segment to them is free
    fcells = np.flatnonzero(free.ravel())
    for node, p in ((n, s), (n + 1, g)):
        near = fcells[np.linalg.norm(cells[fcells] - p, axis=1) <= 2 * h]
        for c in near:
            if space.segment_clearance(p, cells[c]) >= 0:
                us.append(np.array([node]))
                vs.append(np.array([c]))
                ws.append(np.array([float(np.linalg.norm(cells[c] - p))]))
    u = np.concatenate(us)
    v = np.concatenate(vs)
    w = np.concatenate(ws)
    mat = coo_matrix((w, (u, v)), shape=(n + 2, n + 2)).tocsr()
    d = dijkstra(mat, directed=False, indices=n)
    return float(d[n + 1])


@st.composite
def instances(draw):
    bounded = draw(st.booleans())
    if bounded:
        k = draw(st.integers(3, 7))
        rad = draw(st.floats(2.0, 3.5))
        rot = draw(st.floats(0, 2 * math.pi))
        ang = rot + np.arange(k) * 2 * math.pi / k
        poly = ConvexPolygon(np.column_stack([rad * np.cos(ang), rad * np.sin(ang)]))
        normals, offsets = poly.inward_normals, poly.offsets
    else:
        normals, offsets = np.zeros((0, 2)), np.zeros(0)
    m = draw(st.integers(0, 9))
    centres = np.array(
        draw(
            st.lists(st.tuples(st.floats(-2.5, 2.5), st.floats(-2.5, 2.5)), min_size=m, max_size=m)
        )
    ).reshape(-1, 2)
    radii = np.array(draw(st.lists(st.floats(0.15, 0.7), min_size=m, max_size=m)))
    s = np.array(draw(st.tuples(st.floats(-2.5, 2.5), st.floats(-2.5, 2.5))))
    g = np.array(draw(st.tuples(st.floats(-2.5, 2.5), st.floats(-2.5, 2.5))))
    if draw(st.booleans()):
        # a ring of discs around s or g that closes or leaves gaps (f ~ 1 is the threshold)
        k = draw(st.integers(4, 9))
        rho = draw(st.floats(0.6, 1.2))
        f = draw(st.floats(0.85, 1.3))
        jitter = np.array(draw(st.lists(st.floats(-0.15, 0.15), min_size=k, max_size=k)))
        ang = np.arange(k) * 2 * math.pi / k + jitter
        ctr = g if draw(st.booleans()) else s
        ring = ctr + rho * np.column_stack([np.cos(ang), np.sin(ang)])
        centres = np.vstack([centres, ring])
        radii = np.concatenate([radii, np.full(k, rho * math.sin(math.pi / k) * f - CLEAR)])
    space = FreeSpace(centres, radii, tuple(f"D{j}" for j in range(len(radii))), normals, offsets)
    return space, s, g


H = 0.03


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(instances())
def test_random_instances_against_the_grid(inst):
    space, s, g = inst
    margin = CLEAR + 3 * H  # s, g well inside: no relaxation, grid cells reach them
    assume(space.clearance(np.vstack([s, g])).min() > margin)
    plan = plan_path(space, s, g, PARAMS)
    assert plan.status in ("path", "no_path")  # never "failed" on random instances
    inflated = _inflated(space, CLEAR)
    if plan.status == "path":
        # the chords between temporary targets clear every true disc by clearance -
        # sagitta and stay inside (the boundary clearance is 0 here: chords may touch it)
        discs = FreeSpace(space.centres, space.radii, space.labels, np.zeros((0, 2)), np.zeros(0))
        assert chain_clearance(discs, s, plan.waypoints) >= 0.5 * CLEAR - 1e-9
        if space.bounded:
            assert space.bound_clearance(plan.waypoints).min() >= -1e-9
        # the geometric path lies in the inflated free space
        for pc in plan.pieces:
            if pc.kind == "segment":
                assert inflated.segment_clearance(pc.start, pc.end) >= -1e-7
            else:
                th = pc.theta0 + pc.dtheta * np.linspace(0, 1, 50)
                pts = pc.centre + pc.radius * np.column_stack([np.cos(th), np.sin(th)])
                assert inflated.clearance(pts).min() >= -1e-7
        assert plan.length >= np.linalg.norm(g - s) - 1e-9
        # sound: F connects s and g, so the liberal grid does too
        assert _grid_connected_liberal(inflated, s, g, H)
        # shortest: no longer than a real free grid path
        grid_len = _grid_shortest_conservative(inflated, s, g, H)
        assert plan.length <= grid_len + 1e-6
    else:
        # sound: no path, so not even the conservative grid connects s and g
        assert not math.isfinite(_grid_shortest_conservative(inflated, s, g, H))
        wall = plan.wall
        assert wall is not None and wall.winding_start != wall.winding_goal
        # the wall is made of obstacle material (inside a disc or outside the container)
        poly = wall.polygon
        closed = np.vstack([poly, poly[:1]])
        for a, b in itertools.pairwise(closed):
            pts = a + np.linspace(0, 1, 40)[:, None] * (b - a)
            assert inflated.clearance(pts).max() < 0


# -- benchmark and README ----------------------------------------------------------------


def test_bench_plan_rows_and_table():
    from mrs_convex import bench

    report = bench.run("plan", sizes=[6], instances=2)
    rows = report["rows"]
    assert {r["method"] for r in rows} == {"robot", "transport"}
    for r in rows:
        assert r["kind"] == "plan" and r["n"] == 6 and r["instances"] == 2
        assert sum(r["status"].values()) == 2 and r["status"]["failed"] == 0
        assert r["time"]["min"] <= r["time"]["median"] <= r["time"]["max"]
    assert {r["discs"] for r in rows} == {6 + 5, 6 * 5}
    table = bench.format_table(report)
    assert "plan      robot" in table and "plan      transport" in table


def test_readme_planned_escape_example_runs(capsys):
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "README.md").read_text(encoding="utf-8")
    section = text.split('\n## Planned escapes (`escape = "planned"`)\n', 1)[1]
    code = re.search(r"```python\n(.*?)```", section.split("\n## ", 1)[0], re.S).group(1)
    exec(compile(code, "README.md#planned-escapes", "exec"), {})
    out = capsys.readouterr().out
    assert "path 2.416 ('C',)" in out
    assert "no path: robot 3's target is enclosed by B, C, E" in out
    assert "thesis False no_escape" in out and "planned True None" in out


def test_start_and_goal_inside_the_clearance_band():
    """A trap closer than rho_c + clearance to an obstacle: the discs are relaxed."""
    start = OBS[0] + [0.301, 0.0]  # 1 mm outside C's collision range
    goal = OBS[2] + [0.0, 0.302]  # 2 mm outside E's, beyond it
    plan = plan_robot_escape(start, goal, OBJECT, OBS, LABELS, rho_c=RHO_C)
    assert plan.status == "path"
    space = robot_free_space(OBJECT, OBS, LABELS, rho_c=RHO_C)
    assert chain_clearance(space, start, plan.waypoints) >= -1e-6


@settings(max_examples=80, deadline=None)
@given(instances(), st.floats(0.0, 0.06), st.floats(0.0, 1.0))
def test_random_queries_near_obstacles_give_valid_paths_or_walls(inst, dist, frac):
    """Starts and goals anywhere free (also within the clearance band of a disc)."""
    space, s, g = inst
    if space.n_discs:
        # move the goal next to a disc, `dist` outside its collision range
        j = int(frac * (space.n_discs - 1))
        u = g - space.centres[j]
        nu = float(np.linalg.norm(u))
        assume(nu > 1e-6)
        g = space.centres[j] + u / nu * (space.radii[j] + dist)
    assume(space.clearance(np.vstack([s, g])).min() >= 0)
    plan = plan_path(space, s, g)
    assert plan.status in ("path", "no_path")
    if plan.status == "path":
        assert chain_clearance(space, s, plan.waypoints) >= -1e-6
        np.testing.assert_allclose(plan.waypoints[-1], g, atol=1e-12)
    elif plan.wall is not None:
        assert plan.wall.winding_start != plan.wall.winding_goal


@pytest.mark.parametrize(("overlap", "status"), [(5e-9, "failed"), (5e-8, "no_path")])
def test_overlap_within_the_tolerance_band_is_failed_not_no_path(overlap, status):
    """Discs overlapping by less than the proof's tolerance (20 tol) block the planner
    (more than 2 tol) but prove nothing: the plan says "failed", never a false no path."""
    square = ConvexPolygon([[0, 0], [4, 0], [4, 4], [0, 4]])
    params = PlannerParams(
        clearance=0.01, min_clearance=0.01, boundary_clearance=0.0, min_boundary_clearance=0.0
    )
    r = 0.3 + params.clearance
    xs = -0.2 + np.arange(8) * (2 * r - overlap)
    obs = np.column_stack([xs, np.full(8, 2.0)])
    plan = plan_robot_escape([2, 1], [2, 3], square, obs, [f"W{j}" for j in range(8)],
                             rho_c=0.3, params=params)  # fmt: skip
    assert plan.status == status
    if status == "failed":
        assert plan.explain().startswith("planner failed: the tangent graph has no path")
    else:
        assert plan.encloses == "separates" and plan.wall is not None


def test_transport_goal_enclosed_in_cspace_and_plans_are_json():
    import json

    robots = np.array([[1.0, 0.0], [-1.0, 1.0], [-1.0, -1.0]])
    c = robots.mean(axis=0)
    goal = c + np.array([6.0, 0.0])
    spot = robots[0] + (goal - c)  # where robot 1 would stand at the goal
    ring = spot + 0.33 * np.array([[0, 1], [-0.866, -0.5], [0.866, -0.5]])
    plan = plan_transport_escape(c, goal, robots, ring, ["A", "B", "D"], rho_c=0.3)
    assert plan.status == "no_path" and plan.encloses == "goal"
    assert plan.explain() == (
        "no path: the goal is enclosed by A (robot 1), B (robot 1), D (robot 1)"
    )
    for p in (plan, plan_robot_escape(TRAP, TARGET, OBJECT, OBS, LABELS, rho_c=RHO_C)):
        back = json.loads(json.dumps(p.as_dict()))
        assert back["status"] == p.status and len(back["waypoints"]) == len(p.waypoints)


def test_full_clearance_disc_gets_inscribed_chords_despite_rounding():
    # (0.2 + 0.02) - 0.2 == 0.01999999999999999 < 0.02: the full-clearance disc once looked
    # relaxed and got circumscribed chords, whose vertices stand outside the inflated
    # circle and so may cut into a neighbour's clearance (found by the grid test above)
    disc = np.array([[0.0, 0.0]]), np.array([0.2]), ("D0",)
    space = FreeSpace(*disc, np.zeros((0, 2)), np.zeros(0))
    plan = plan_path(space, np.array([-1.0, 0.0]), np.array([1.0, 0.0]), PARAMS)
    assert plan.status == "path" and len(plan.waypoints) >= 3
    on_arc = np.linalg.norm(plan.waypoints[:-1], axis=1)
    np.testing.assert_allclose(on_arc, 0.2 + CLEAR, atol=1e-12)
