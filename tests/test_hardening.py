"""Hardening: random and malformed input to every public entry point.

Each call either succeeds (and then its output is checked for sanity) or raises an
``MrsConvexError`` subclass -- never a bare ``TypeError``, ``IndexError``,
``numpy.linalg.LinAlgError``... -- and a failed command-line run leaves no partial
output files behind.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, currently_in_test_context, event, given, settings
from hypothesis import strategies as st

from mrs_convex import (
    ConvexPolygon,
    FormationParams,
    IAPFParams,
    MotionParams,
    MrsConvexError,
    Obstacle,
    SafetyParams,
)

# adversarial magnitudes (1e300) overflow inside numpy on purpose
pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")

FAST = settings(
    deadline=None,
    max_examples=100,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
MEDIUM = settings(deadline=None, max_examples=30, suppress_health_check=[HealthCheck.too_slow])
SLOW = settings(
    deadline=None,
    max_examples=20,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)

SQUARE = [[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0]]

# -- strategies ---------------------------------------------------------------------------

special = st.sampled_from([0.0, -0.0, 1e-12, -1e-12, 1e300, -1e300, math.nan, math.inf, -math.inf])
coord = st.one_of(st.floats(-50, 50, allow_nan=False), special)
point = st.tuples(coord, coord).map(list)
scalar_garbage = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**12), 10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=4),
    st.complex_numbers(max_magnitude=10),
)
garbage = st.one_of(
    scalar_garbage,
    st.lists(scalar_garbage, max_size=4),
    st.lists(st.lists(coord, max_size=3), max_size=5),
    st.dictionaries(st.text(max_size=3), scalar_garbage, max_size=3),
    st.builds(lambda a: np.asarray(a), st.lists(coord, max_size=6)),
    st.builds(lambda n: np.zeros((n, 2, 2)), st.integers(0, 3)),
)
points = st.one_of(st.lists(point, max_size=9), garbage)


def call(fn, *args, **kwargs):
    """``fn(...)``, or ``None`` if it raised a package error (anything else propagates)."""
    name = getattr(fn, "__name__", "call")
    note = event if currently_in_test_context() else (lambda _msg: None)
    try:
        out = fn(*args, **kwargs)
    except MrsConvexError as exc:
        assert str(exc), f"{type(exc).__name__} without a message"
        note(f"{name}: {type(exc).__name__}")  # --hypothesis-show-statistics
        return None
    note(f"{name}: accepted")
    return out


# -- geometry -------------------------------------------------------------------------------


@FAST
@given(points)
def test_convex_polygon(vertices):
    poly = call(ConvexPolygon, vertices)
    if poly is not None:
        assert poly.area > 0 and np.all(np.isfinite(poly.vertices))
        assert poly.contains(poly.centroid)
        assert np.all(poly.signed_distances(poly.vertices) >= -1e-9 * max(1.0, poly.diameter))


@FAST
@given(st.one_of(st.text(max_size=5), scalar_garbage), st.one_of(point, garbage), scalar_garbage)
def test_obstacle(label, position, radius):
    obs = call(Obstacle, label, position, radius)
    if obs is not None:
        assert obs.position.shape == (2,) and np.all(np.isfinite(obs.position))
        assert obs.radius >= 0 and math.isfinite(obs.radius)


# -- parameters -----------------------------------------------------------------------------

PARAMS = [FormationParams, IAPFParams, MotionParams, SafetyParams]


@FAST
@given(
    st.sampled_from(PARAMS),
    st.data(),
    st.one_of(scalar_garbage, st.floats(-10, 10), st.integers(-3, 30)),
)
def test_params_fields(cls, data, value):
    name = data.draw(st.sampled_from([f.name for f in dataclasses.fields(cls)]))
    made = call(cls, **{name: value})
    if made is not None:
        assert getattr(made, name) == value or (value != value)  # nan is never accepted
    replaced = call(cls().replace, **{name: value})
    assert (made is None) == (replaced is None)
    # unknown names are rejected by replace() with the package error
    unknown = data.draw(st.text(min_size=1, max_size=6))
    assume(unknown not in {f.name for f in dataclasses.fields(cls)})
    assert call(cls().replace, **{unknown: value}) is None


# -- formation and assignment ------------------------------------------------------------------


def _not_int(x) -> bool:
    return isinstance(x, bool) or not isinstance(x, int)


def one_broken(valid: dict, bad: dict):
    """Keyword arguments, all valid except (sometimes) one drawn from ``bad``.

    A fully valid call is drawn with probability 1 / (len(bad) + 1), so the success path
    is exercised as well as every kind of rejection, one argument at a time.
    """
    names = [None, *bad]
    return st.sampled_from(names).flatmap(
        lambda broken: st.fixed_dictionaries(
            {k: (bad[k] if k == broken else v) for k, v in valid.items()}
        )
    )


def convex(k_min=3, k_max=8, scale=(0.5, 5.0)):
    """Random convex polygons (vertices on an ellipse), as lists."""
    return st.builds(
        lambda k, r, a, phase: [
            [
                r * math.cos(phase + 2 * math.pi * i / k),
                a * r * math.sin(phase + 2 * math.pi * i / k),
            ]
            for i in range(k)
        ],
        st.integers(k_min, k_max),
        st.floats(*scale),
        st.floats(0.4, 1.0),
        st.floats(0, 2 * math.pi),
    )


@FAST
@given(convex(), st.sampled_from(["as is", "reversed", "duplicate", "collinear", "swap"]))
def test_convex_polygon_near_valid(vertices, how):
    v = list(vertices)
    if how == "reversed":
        v = v[::-1]
    elif how == "duplicate":
        v = [*v, v[0]]
    elif how == "collinear":
        v = [v[0], [(v[0][0] + v[1][0]) / 2, (v[0][1] + v[1][1]) / 2], *v[1:]]
    elif how == "swap" and len(v) >= 4:
        v[0], v[1] = v[1], v[0]
    poly = call(ConvexPolygon, v)
    if how in ("as is", "reversed"):
        assert poly is not None and poly.k == len(v)
    elif how in ("duplicate", "collinear") or (how == "swap" and len(v) >= 4):
        assert poly is None


@MEDIUM
@given(
    one_broken(
        {
            "n": st.integers(3, 8),
            "faulty": st.one_of(
                st.none(), st.lists(st.tuples(st.floats(-2, 2), st.floats(-2, 2)), max_size=2)
            ),
            "method": st.sampled_from(["scp", "slsqp"]),
            "backend": st.none(),
            "starts": st.one_of(st.none(), st.integers(1, 3)),
            "seed": st.integers(0, 5),
        },
        {
            "n": st.one_of(st.integers(-2, 2), st.integers(70, 10**6), scalar_garbage),  # > packing
            "faulty": st.one_of(st.lists(point, min_size=1, max_size=3), garbage),
            "method": st.one_of(st.text(max_size=5), scalar_garbage),
            "backend": st.one_of(st.sampled_from(["nope", "cvxpy:NOPE", "qpsolvers:"]), garbage),
            # (a huge valid count runs that many starts: see the report, not a test here)
            "starts": st.one_of(st.integers(-3, 0), scalar_garbage.filter(_not_int)),
            "seed": st.one_of(st.integers(-(10**6), -1), scalar_garbage),
        },
    )
)
def test_solve_formation(kw):
    from mrs_convex.formation import solve_formation

    n = kw.pop("n")
    res = call(solve_formation, ConvexPolygon(SQUARE), n, **kw)
    if res is not None:
        q = np.asarray(res.positions)
        assert q.shape == (int(n), 2) and np.all(np.isfinite(q))
        assert res.max_violation <= 1e-5


@MEDIUM
@given(
    one_broken(
        {"polygon": convex(scale=(1.5, 5.0)), "initial": st.none()},
        {"polygon": st.one_of(convex(scale=(0.01, 0.3)), points, garbage), "initial": points},
    )
)
def test_solve_formation_polygon_and_initial(kw):
    from mrs_convex.formation import solve_formation

    res = call(solve_formation, kw["polygon"], 3, initial=kw["initial"], starts=1)
    if res is not None:
        assert np.asarray(res.positions).shape == (3, 2)


@FAST
@given(
    st.integers(1, 6).flatmap(
        lambda n: st.tuples(
            st.lists(st.tuples(st.floats(-9, 9), st.floats(-9, 9)), min_size=n, max_size=n),
            st.lists(st.tuples(st.floats(-9, 9), st.floats(-9, 9)), min_size=n, max_size=n),
        )
    ),
    st.sampled_from([None, "current", "spots"]),
    points,
)
def test_assign_targets(pair, broken, bad):
    from mrs_convex.assignment import assign_targets

    current, spots = pair
    if broken == "current":
        current = bad
    elif broken == "spots":
        spots = bad
    a = call(assign_targets, current, spots)
    if broken is None:
        assert a is not None
    if a is not None:
        n = len(current)
        assert sorted(a.spot_of.tolist()) == list(range(n))
        assert a.targets.shape == (n, 2) and math.isfinite(a.total)


# -- motion stages --------------------------------------------------------------------------

QUICK = MotionParams(dt=0.01, max_time=1.5)


@pytest.fixture(scope="module")
def six():
    from mrs_convex.formation import solve_formation

    poly = ConvexPolygon(SQUARE)
    return poly, np.asarray(solve_formation(poly, 6, params=FormationParams(margin=0.2)).positions)


far_obstacles = st.lists(
    st.builds(
        lambda i, p: Obstacle(f"O{i}", p),
        st.integers(0, 9),
        st.tuples(st.floats(3, 6), st.floats(-3, 3)),
    ),
    max_size=3,
    unique_by=lambda o: o.label,
)
bad_obstacles = st.one_of(
    st.lists(  # anywhere, maybe on a robot, maybe repeated labels
        st.builds(
            lambda i, p: Obstacle(f"O{i}", p),
            st.integers(0, 2),
            st.tuples(st.floats(-2, 2), st.floats(-2, 2)),
        ),
        min_size=1,
        max_size=3,
    ),
    st.lists(garbage, min_size=1, max_size=2),
    garbage,
)
bad_params = st.one_of(scalar_garbage, st.just(FormationParams()), st.just(IAPFParams()))


@SLOW
@given(
    one_broken(
        {
            "positions": st.just("formation"),
            "failed": st.sampled_from([2, [1, 4], [3, 5, 6]]),
            "obstacles": far_obstacles,
            "t0": st.floats(0, 5),
            "iapf": st.none(),
            "safety": st.builds(SafetyParams, enabled=st.booleans()),
            "formation_kwargs": st.sampled_from([None, {"starts": 1}, {"seed": 2}]),
        },
        {
            "formation_kwargs": st.one_of(
                st.dictionaries(st.text(max_size=4), scalar_garbage, min_size=1, max_size=2),
                st.fixed_dictionaries({"starts": scalar_garbage.filter(_not_int)}),
                garbage,
            ),
            "positions": st.one_of(st.sampled_from(["shifted", "outside", "two"]), points),
            "failed": st.one_of(
                st.integers(-1, 9), st.lists(st.integers(-1, 9), max_size=7), garbage
            ),
            "obstacles": bad_obstacles,
            "t0": scalar_garbage,
            "iapf": bad_params,
            "safety": bad_params,
        },
    )
)
def test_reconfigure(six, kw):
    from mrs_convex.reposition import reconfigure

    poly, q = six
    pos = kw.pop("positions")
    positions = (
        {
            "formation": q,
            "shifted": q + 0.05,
            "outside": q + 3.0,
            "two": q[:2],
        }.get(pos, pos)
        if isinstance(pos, str)
        else pos
    )
    res = call(
        reconfigure,
        poly,
        positions,
        kw.pop("failed"),
        kw.pop("obstacles"),
        motion=QUICK,
        formation=FormationParams(margin=0.2),
        **kw,
    )
    if res is not None:
        assert isinstance(res.success, bool)
        assert res.success == (res.failure is None)
        assert np.all(np.isfinite(np.asarray(res.final_positions)))


@SLOW
@given(
    one_broken(
        {
            "robots": st.just("formation"),
            "goal": st.tuples(st.floats(-3, 3), st.floats(-3, 3)).map(list),
            "obstacles": far_obstacles,
            "t_stop": st.one_of(st.none(), st.floats(0.1, 2)),
            "iapf": st.none(),
            "safety": st.builds(SafetyParams, enabled=st.booleans()),
        },
        {
            "robots": st.one_of(st.sampled_from(["two", "outside", "same"]), points),
            "goal": st.one_of(point, garbage),
            "obstacles": bad_obstacles,
            "t_stop": st.one_of(st.floats(-5, -0.01), scalar_garbage),
            "iapf": bad_params,
            "safety": bad_params,
        },
    )
)
def test_transport(six, kw):
    from mrs_convex.transport import transport

    poly, q = six
    rob = kw.pop("robots")
    robots = (
        {
            "formation": q,
            "two": q[:2],
            "outside": q + 3.0,
            "same": np.repeat(q[:1], 6, axis=0),
        }.get(rob, rob)
        if isinstance(rob, str)
        else rob
    )
    res = call(transport, poly, robots, kw.pop("goal"), kw.pop("obstacles"), motion=QUICK, **kw)
    if res is not None:
        assert res.status in ("reached", "stopped", "failed")
        assert res.success == (res.status == "reached")
        assert np.all(np.isfinite(res.robots))
        # the object moves rigidly with the robots
        d = res.robots - res.centroid[:, None, :]
        np.testing.assert_allclose(d, np.broadcast_to(d[:1], d.shape), atol=1e-9)


@SLOW
@given(
    one_broken(
        {
            "waypoints": st.just([[0.0, 0.0], [1.5, 0.5]]),
            "faults": st.sampled_from([(), "one"]),
            "obstacles": far_obstacles,
            "formation_kwargs": st.sampled_from([None, {"starts": 1}]),
            "goal_tol": st.sampled_from([None, 0.05]),
            "safety": st.builds(SafetyParams, enabled=st.booleans()),
            "n_robots": st.integers(4, 6),
        },
        {
            "waypoints": st.one_of(st.lists(point, max_size=3), garbage),
            "faults": st.one_of(st.lists(garbage, min_size=1, max_size=2), garbage),
            "obstacles": bad_obstacles,
            "formation_kwargs": st.one_of(
                st.dictionaries(st.text(max_size=4), scalar_garbage, min_size=1, max_size=2),
                garbage,
            ),
            "goal_tol": scalar_garbage,
            "safety": bad_params,
            "n_robots": st.one_of(st.integers(-1, 2), st.integers(70, 10**4), scalar_garbage),
        },
    )
)
def test_run_mission(kw):
    from mrs_convex.mission import Fault, run_mission

    if isinstance(kw["faults"], str) and kw["faults"] == "one":
        kw["faults"] = [Fault((2,), at_waypoint=1)]
    res = call(
        run_mission,
        ConvexPolygon(SQUARE),
        kw.pop("waypoints"),
        motion=QUICK,
        formation=FormationParams(margin=0.2),
        **kw,
    )
    if res is not None:
        assert res.success == (res.failure is None)
        assert np.all(np.isfinite(res.final_positions))
        res.to_dict()


# -- scenarios ------------------------------------------------------------------------------

BASE_SCENARIO = {
    "name": "base",
    "kind": "mission",
    "safety": True,
    "object": {"vertices": SQUARE},
    "robots": {"count": 6},
    "obstacles": [{"label": "A", "position": [4.0, 3.0], "radius": 0.1}],
    "waypoints": [
        {"label": "I", "position": [0.0, 0.0]},
        {"label": "II", "position": [3.0, 0.0]},
        {"label": "III", "position": [6.0, 1.0]},
    ],
    "faults": [{"robots": [2, 5], "at_waypoint": "II"}],
    "formation": {"margin": 0.2, "seed": 3},
    "reposition": {"k_att": 6.0},
    "transport": {"k_att": 15.0},
    "motion": {"dt": 0.004},
    "mission": {"goal_tol": 0.05},
}


def _paths(doc, prefix=()):
    """Every (path) into a nested dict/list document."""
    yield prefix
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _paths(v, (*prefix, i))


ALL_PATHS = [p for p in _paths(BASE_SCENARIO) if p]


def _mutate(doc, path, action, value):
    doc = copy.deepcopy(doc)
    parent = doc
    for key in path[:-1]:
        parent = parent[key]
    last = path[-1]
    if action == "delete":
        del parent[last]
    elif action == "add" and isinstance(parent, dict):
        parent[f"{last}_x"] = value
    else:
        parent[last] = value
    return doc


scenario_mutation = st.tuples(
    st.sampled_from(ALL_PATHS),
    st.sampled_from(["replace", "replace", "delete", "add"]),
    st.one_of(garbage, st.integers(-3, 12), st.text(max_size=4)),
)


def test_base_scenario_is_valid():
    from mrs_convex.scenario import Scenario

    sc = Scenario.from_dict(BASE_SCENARIO)
    assert sc.n_robots == 6 and len(sc.faults) == 1


@FAST
@given(st.lists(scenario_mutation, min_size=1, max_size=3))
def test_scenario_from_dict(mutations):
    from mrs_convex.exceptions import ScenarioError
    from mrs_convex.scenario import Scenario

    doc = BASE_SCENARIO
    for path, action, value in mutations:
        try:
            doc = _mutate(doc, path, action, value)
        except (KeyError, IndexError, TypeError, ValueError):
            continue  # an earlier mutation removed or replaced the parent (or made it an array)
    try:
        sc = Scenario.from_dict(doc)
    except ScenarioError as exc:
        assert str(exc)
        event(f"from_dict: ScenarioError at {exc.key}")
        return
    event("from_dict: accepted")
    assert sc.kind in ("formation", "reconfiguration", "transport", "mission")
    assert isinstance(sc.polygon, ConvexPolygon)


@FAST
@given(st.one_of(st.binary(max_size=200), st.text(max_size=200).map(str.encode)))
def test_load_scenario_random_bytes(tmp_path_factory, data):
    from mrs_convex.scenario import load_scenario

    path = tmp_path_factory.mktemp("sc") / "random.toml"
    path.write_bytes(data)
    assert call(load_scenario, path) is None or tomllib.loads(data.decode())


def test_load_scenario_missing_file(tmp_path):
    from mrs_convex.scenario import load_scenario

    assert call(load_scenario, tmp_path / "nope.toml") is None
    assert call(load_scenario, tmp_path) is None  # a directory


# -- the command line ---------------------------------------------------------------------------


def _files(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob("*") if p.is_file()) if root.exists() else []


def _run_cli(argv, capsys):
    from mrs_convex.cli import main

    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse usage errors
        code = exc.code
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    return code, captured


def _toml(doc) -> str:
    from mrs_convex.campaign import scenario_toml

    return scenario_toml(doc)


@SLOW
@given(st.lists(scenario_mutation, min_size=1, max_size=2), st.booleans())
def test_cli_simulate_bad_scenarios_write_nothing(tmp_path_factory, capsys, mutations, truncate):
    from mrs_convex.scenario import load_scenario

    doc = BASE_SCENARIO
    for path, action, value in mutations:
        try:
            doc = _mutate(doc, path, action, value)
        except (KeyError, IndexError, TypeError, ValueError):
            continue  # an earlier mutation removed or replaced the parent (or made it an array)
    try:
        text = _toml(doc)
    except MrsConvexError:  # not expressible in TOML (nan, None...): write its repr
        text = repr(doc)
    data = text.encode()[: len(text) // 2] if truncate else text.encode()
    root = tmp_path_factory.mktemp("cli")
    src = root / "bad.toml"
    src.write_bytes(data)
    assume(call(load_scenario, src) is None)  # a still-valid file is the scenario tests' job
    out = root / "out"
    code, captured = _run_cli(["simulate", src, "--out", out, "--no-progress"], capsys)
    assert code == 2
    assert captured.err.startswith("mrs-convex simulate: error:"), captured.err
    assert _files(root) == [src], "a failed simulate left files behind"


def test_cli_solve_bad_object_writes_no_json(tmp_path, capsys):
    bad = {
        "nonconvex.json": '{"vertices": [[0,0],[2,0],[1,0.2],[2,2],[0,2]]}',
        "collinear.toml": "vertices = [[0,0],[1,0],[2,0]]",
        "text.json": "not json at all",
        "missing.toml": "other = 1",
        "nan.json": '{"vertices": [[0,0],[1,0],[NaN,1]]}',
        "strings.json": '{"vertices": [["a","b"],[1,0],[0,1]]}',
        "noext.txt": "vertices = [[0,0],[1,0],[0,1]]",
    }
    for name, text in bad.items():
        (tmp_path / name).write_text(text)
        out = tmp_path / f"{name}.out.json"
        code, captured = _run_cli(
            ["solve", tmp_path / name, "--robots", "3", "--json", out], capsys
        )
        assert code == 2, name
        assert captured.err.startswith("mrs-convex solve: error:"), (name, captured.err)
        assert not out.exists()
    # a good object with an impossible robot count: InfeasibleError, still exit 2
    (tmp_path / "ok.json").write_text('{"vertices": [[0,0],[1,0],[1,1],[0,1]]}')
    code, captured = _run_cli(
        ["solve", tmp_path / "ok.json", "--robots", "40", "--json", tmp_path / "o.json"], capsys
    )
    assert code == 2 and not (tmp_path / "o.json").exists()
    code, _ = _run_cli(["solve", tmp_path / "nothing.json", "--robots", "3"], capsys)
    assert code == 2


@pytest.mark.parametrize(
    "argv",
    [
        ["campaign", "--missions", "-3"],
        ["campaign", "--missions", "2", "--seed", "-1"],
        ["campaign", "--missions", "2", "--workers", "-1"],
        ["campaign", "--missions", "x"],
        ["campaign", "--missions", "2", "--safety", "sometimes"],
        ["campaign", "--missions", "2", "--workers", "2", "--scheduler", "tcp://x:1"],
        ["campaign"],
    ],
)
def test_cli_campaign_bad_arguments_write_nothing(tmp_path, capsys, argv):
    out = tmp_path / "camp"
    code, captured = _run_cli([*argv, "--out", out, "--no-progress"], capsys)
    assert code == 2
    assert captured.err.strip()
    assert not out.exists()


def test_cli_campaign_corrupt_results_file(tmp_path, capsys):
    (tmp_path / "results.jsonl").write_text('{"index": 0, "safety": "on"}\n{oops\n{"x": 1}\n')
    before = (tmp_path / "results.jsonl").read_bytes()
    code, captured = _run_cli(
        ["campaign", "--missions", "2", "--out", tmp_path, "--no-progress"], capsys
    )
    assert code == 2 and "line 2" in captured.err
    assert _files(tmp_path) == [tmp_path / "results.jsonl"]
    assert (tmp_path / "results.jsonl").read_bytes() == before
