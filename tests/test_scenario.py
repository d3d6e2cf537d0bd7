"""Scenario files: parsing, precise errors naming the key, and ``mrs-convex simulate``."""

from __future__ import annotations

import copy
import json
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mrs_convex.cli import main
from mrs_convex.exceptions import InvalidInputError, ScenarioError
from mrs_convex.scenario import SCENARIO_KINDS, Scenario, load_scenario

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

BASE: dict[str, Any] = {
    "name": "t",
    "kind": "mission",
    "safety": False,
    "object": {"vertices": [[-3.0, -2.0], [3.0, -2.4], [3.6, 1.2], [0.0, 3.0], [-3.4, 1.6]]},
    "robots": {"count": 5},
    "obstacles": [{"label": "A", "position": [5.0, 2.6], "radius": 0.1}],
    "waypoints": [
        {"label": "I", "position": [0.0, 0.0]},
        {"label": "II", "position": [10.0, 0.0]},
    ],
    "faults": [{"robots": [2], "at_waypoint": "II"}],
    "formation": {"margin": 0.2, "seed": 3},
    "reposition": {"k_att": 5.0},
    "transport": {"rho_o": 0.9},
    "motion": {"dt": 0.004},
    "mission": {"goal_tol": 0.03},
}


def doc(**changes: Any) -> dict[str, Any]:
    """A copy of BASE with dotted-path changes (value ``...`` deletes the key)."""
    d = copy.deepcopy(BASE)
    for path, value in changes.items():
        keys = path.split("__")
        node: Any = d
        for k in keys[:-1]:
            node = node[int(k)] if k.isdigit() else node[k]
        last = int(keys[-1]) if keys[-1].isdigit() else keys[-1]
        if value is ...:
            del node[last]
        else:
            node[last] = value
    return d


def to_toml(d: dict[str, Any]) -> str:
    """Minimal TOML writer for the documents of these tests."""

    def val(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return repr(v)

    lines, tables, arrays = [], [], []
    for k, v in d.items():
        if isinstance(v, dict):
            tables.append((k, v))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            arrays.append((k, v))
        else:
            lines.append(f"{k} = {val(v)}")
    for k, t in tables:
        lines.append(f"\n[{k}]")
        lines += [f"{kk} = {val(vv)}" for kk, vv in t.items()]
    for k, items in arrays:
        for item in items:
            lines.append(f"\n[[{k}]]")
            lines += [f"{kk} = {val(vv)}" for kk, vv in item.items()]
    return "\n".join(lines) + "\n"


# -- parsing ------------------------------------------------------------------------------


def test_base_document_parses_with_thesis_names_and_defaults() -> None:
    sc = Scenario.from_dict(BASE)
    assert sc.kind == "mission" and sc.n_robots == 5 and sc.robots is None
    assert sc.polygon.k == 5
    assert [o.label for o in sc.obstacles] == ["A"]
    assert [w.label for w in sc.waypoints] == ["I", "II"]
    # a fault "at_waypoint = 'II'" is stored as the index of II
    assert sc.faults[0].robots == (2,) and sc.faults[0].at_waypoint == 1
    # overrides by thesis name, the rest stays at the tables' values
    assert sc.reposition.k_att == 5.0 and sc.reposition.rho_o == 0.8  # Table 3.1
    assert sc.transport.rho_o == 0.9 and sc.transport.k_att == 15.0  # Table 4.1
    assert sc.formation.margin == 0.2 and sc.formation.d_r == 0.6  # Table 2.1
    assert sc.formation_kwargs == {"seed": 3}
    assert sc.motion.dt == 0.004 and sc.goal_tol == 0.03
    assert sc.safety.enabled is False


def test_safety_defaults_on_and_table_form() -> None:
    assert Scenario.from_dict(doc(safety=...)).safety.enabled is True
    sc = Scenario.from_dict(doc(safety={"enabled": True, "balance_margin": 0.05}))
    assert sc.safety.enabled and sc.safety.balance_margin == 0.05
    assert not sc.with_safety(False).safety.enabled
    assert sc.with_safety(False).safety.balance_margin == 0.05


def test_to_dict_round_trips() -> None:
    sc = Scenario.from_dict(BASE)
    again = Scenario.from_dict(sc.to_dict())
    assert again.faults == sc.faults
    assert again.reposition == sc.reposition and again.transport == sc.transport
    assert again.formation == sc.formation and again.safety == sc.safety
    np.testing.assert_allclose(again.polygon.vertices, sc.polygon.vertices)


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.toml")), ids=lambda p: p.name)
def test_every_example_loads(path: Path) -> None:
    sc = load_scenario(path)
    assert sc.kind in SCENARIO_KINDS
    assert sc.name == tomllib.loads(path.read_text())["name"]


def test_reconfiguration_kind_accepts_queue_and_targets() -> None:
    d = doc(kind="reconfiguration", waypoints=..., faults=...)
    d["robots"] = {
        "positions": [[-2, -1], [2, -1.5], [2.5, 1], [0, 2], [-2, 1]],
        "failed": [2],
    }
    d["reposition"] = {"queue": [3, 1, 4, 5], "targets": [[-1, -1], [2, 0], [0, 1.8], [-2, 0.5]]}
    sc = Scenario.from_dict(d)
    assert sc.failed == (2,) and sc.queue == (3, 1, 4, 5)
    assert sc.targets.shape == (4, 2)


def test_readme_scenario_example_is_valid() -> None:
    readme = (EXAMPLES.parent / "README.md").read_text()
    section = readme.split("## Scenario files", 1)[1]
    block = section.split("```toml\n", 1)[1].split("```", 1)[0]
    sc = Scenario.from_dict(tomllib.loads(block))
    assert sc.kind == "mission" and sc.n_robots == 8
    assert [w.label for w in sc.waypoints] == ["I", "II", "III"]
    assert sc.faults[0].robots == (3, 6) and sc.faults[0].at_waypoint == 1
    assert sc.goal_tol == 0.02 and sc.formation.margin == 0.2


# -- errors name the key, the bad value and the expectation ---------------------------------

ERRORS = [
    # (changes, key, fragments of the message)
    ({"object": ...}, "object", ["missing", "[object]"]),
    ({"object__vertices": ...}, "object.vertices", ["missing"]),
    ({"robots": ...}, "robots", ["missing", "[robots]"]),
    ({"robots__count": "six"}, "robots.count", ["'six'", "an integer"]),
    ({"robots__count": 2}, "robots.count", ["2", ">= 3"]),
    ({"robots__count": True}, "robots.count", ["True", "integer"]),
    ({"object__vertices": [[0, 0], [1, 0]]}, "object.vertices", ["at least 3"]),
    ({"object__vertices": [[0, 0], [1, "x"], [0, 1]]}, "object.vertices[1]", ["'x'"]),
    (
        {"object__vertices": [[0, 0], [4, 0], [1, 1], [0, 4]]},
        "object.vertices",
        ["convex"],
    ),
    ({"colour": "red"}, "colour", ["unknown key", "colour"]),
    ({"transport__katt": 3.0}, "transport.katt", ["unknown key", "k_att"]),
    ({"obstacles__0__size": 0.2}, "obstacles[0].size", ["unknown key"]),
    ({"obstacles__0__radius": -1}, "obstacles[0].radius", ["-1", ">= 0"]),
    ({"obstacles__0__label": "robot 3"}, "obstacles[0].label", ["reserved"]),
    ({"faults__0__robots": [9]}, "faults[0].robots[0]", ["robot 9", "does not exist", "1..5"]),
    ({"faults__0__robots": [0]}, "faults[0].robots[0]", ["0", ">= 1"]),
    ({"faults__0__at_waypoint": "IV"}, "faults[0].at_waypoint", ["'IV'", "I, II"]),
    ({"faults__0__at_waypoint": 5}, "faults[0].at_waypoint", ["5", "0..1"]),
    ({"faults__0__at_time": 1.0}, "faults[0]", ["exactly one", "both"]),
    ({"kind": "dance"}, "kind", ["'dance'", "mission"]),
    ({"safety": "yes"}, "safety", ["'yes'", "true, false"]),
    ({"reposition__rho_c": 0.9}, "reposition", ["rho_c", "rho_o"]),
    ({"reposition__k_att": "big"}, "reposition.k_att", ["'big'", "number"]),
    ({"motion__max_escapes": 1.5}, "motion.max_escapes", ["1.5", "integer"]),
    ({"waypoints": [{"position": [0, 0]}], "faults": ...}, "waypoints", ["at least 2"]),
    ({"waypoints__1__position": [1, 2, 3]}, "waypoints[1].position", ["[1, 2, 3]", "[x, y]"]),
    ({"robots__positions": [[0, 0], [1, 0], [0, 1]]}, "robots", ["exactly one"]),
    ({"mission__goal_tol": 0}, "mission.goal_tol", ["0", "> 0"]),
]


@pytest.mark.parametrize(("changes", "key", "fragments"), ERRORS, ids=[e[1] for e in ERRORS])
def test_malformed_documents_name_the_key(
    changes: dict[str, Any], key: str, fragments: list[str]
) -> None:
    with pytest.raises(ScenarioError) as info:
        Scenario.from_dict(doc(**changes))
    assert info.value.key == key
    message = str(info.value)
    assert key.split(".")[0].split("[")[0] in message
    for fragment in fragments:
        assert fragment in message, (fragment, message)
    assert isinstance(info.value, InvalidInputError)


def test_robot_outside_the_object_is_named() -> None:
    d = doc(robots={"positions": [[0, 0], [1, 0], [9, 9]]}, faults=...)
    with pytest.raises(ScenarioError) as info:
        Scenario.from_dict(d)
    assert info.value.key == "robots.positions[2]"
    assert "[9.0, 9.0]" in str(info.value)


def test_kind_specific_rules() -> None:
    with pytest.raises(ScenarioError) as info:
        Scenario.from_dict(doc(kind="formation"))
    assert info.value.key == "waypoints"  # a formation has no path
    with pytest.raises(ScenarioError) as info:
        Scenario.from_dict(doc(kind="reconfiguration", waypoints=..., faults=...))
    assert info.value.key == "robots.failed"  # nothing failed: nothing to reconfigure
    d = doc(kind="reconfiguration", waypoints=..., faults=...)
    d["robots"]["failed"] = [1]
    d["reposition"] = {"queue": [2, 3]}
    with pytest.raises(ScenarioError) as info:
        Scenario.from_dict(d)
    assert info.value.key == "reposition.queue" and "[2, 3, 4, 5]" in str(info.value)
    with pytest.raises(ScenarioError) as info:
        Scenario.from_dict(doc(reposition={"queue": [1, 2]}))
    assert info.value.key == "reposition.queue" and "not used" in str(info.value)
    d = doc()
    d["robots"]["failed"] = [1]
    with pytest.raises(ScenarioError) as info:
        Scenario.from_dict(d)
    assert info.value.key == "robots.failed" and "[[faults]]" in str(info.value)


def test_load_scenario_reports_bad_toml_and_missing_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(bad)
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "nope.toml")
    bad.write_text(to_toml(doc(robots__count="six")))
    with pytest.raises(ScenarioError) as info:
        load_scenario(bad)
    assert str(info.value).startswith("bad.toml: robots.count")


# -- the command line -------------------------------------------------------------------

CLI_ERRORS = [
    ({"robots": ...}, "missing table [robots]"),
    ({"robots__count": "six"}, "robots.count"),
    ({"object__vertices": [[0, 0], [4, 0], [1, 1], [0, 4]]}, "convex"),
    ({"waypoints__0__speed": 3}, "unknown key 'waypoints[0].speed'"),
    ({"faults__0__robots": [7]}, "robot 7 does not exist"),
]


@pytest.mark.parametrize(("changes", "fragment"), CLI_ERRORS, ids=[c[1] for c in CLI_ERRORS])
def test_simulate_malformed_scenario_exits_2_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], changes: dict[str, Any], fragment: str
) -> None:
    path = tmp_path / "s.toml"
    path.write_text(to_toml(doc(**changes)))
    out = tmp_path / "out"
    code = main(["simulate", str(path), "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2
    assert fragment in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_simulate_small_mission_end_to_end(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    code = main(
        [
            "simulate",
            str(EXAMPLES / "small_mission.toml"),
            "--out",
            str(out),
            "--animate",
            "--frames",
            "40",
            "--dynamics",
            "off",  # the thesis's timing: the fault acts at t = 0.4 s exactly
            "--safety",
            "off",
        ]
    )
    captured = capsys.readouterr()
    assert code == 0, captured.err
    names = sorted(p.name for p in out.iterdir())
    for expected in (
        "animation.gif",
        "forces_reposition_t_0_400_s.png",
        "forces_transport.png",
        "formation.png",
        "log.json",
        "mission.png",
        "summary.txt",
    ):
        assert expected in names
    assert not [n for n in names if n.startswith(".")]  # no temporary files left
    log = json.loads((out / "log.json").read_text())
    assert log["success"] is True and log["kind"] == "mission"
    assert log["scenario"]["safety"]["enabled"] is False  # --safety off was applied
    kinds = [s["kind"] for s in log["result"]["stages"]]
    assert kinds == ["formation", "transport", "reconfiguration", "transport"]
    faults = [e for e in log["result"]["events"] if e["kind"] == "fault"]
    assert [(e["robot"], e["t"]) for e in faults] == [(2, 0.4)]
    assert "SUCCESS" in captured.out and "fault" in captured.out
    assert "%" in captured.err  # the progress bar went to stderr
    from PIL import Image

    with Image.open(out / "animation.gif") as im:
        assert im.n_frames > 20
