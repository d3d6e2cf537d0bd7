"""``mrs-convex solve``: output, JSON/plot files, one-line errors with exit code 2."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mrs_convex.cli import main
from mrs_convex.formation import FormationProblem

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "objects"


def test_solve_toml_prints_and_writes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out_json = tmp_path / "f.json"
    out_png = tmp_path / "f.png"
    rc = main(
        [
            "solve", str(EXAMPLES / "heptagon.toml"), "--robots", "5", "--faulty", "0.9,0.1",
            "--starts", "3", "--json", str(out_json), "--plot", str(out_png),
        ]
    )  # fmt: skip
    assert rc == 0
    text = capsys.readouterr().out
    assert "objective (Eq. 2.1, maximised)" in text and "max constraint violation" in text
    assert "build" in text and "solve" in text and "total" in text
    data = json.loads(out_json.read_text())
    q = np.array(data["positions"])
    assert q.shape == (5, 2)
    prob = FormationProblem.create(data["object"]["vertices"], 5, faulty=[[0.9, 0.1]])
    assert prob.max_violation(q) <= 1e-6
    assert data["backend"] == "qpsolvers:daqp" and data["method"] == "scp"
    assert out_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # each printed robot row is numbered 1..n
    rows = [ln.split() for ln in text.splitlines() if ln.strip()[:1].isdigit()]
    assert [int(r[0]) for r in rows[:5]] == [1, 2, 3, 4, 5]


def test_solve_json_object_and_slsqp(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["solve", str(EXAMPLES / "fifteen_gon.json"), "-n", "6", "--method", "slsqp",
               "--starts", "2"])  # fmt: skip
    assert rc == 0
    assert "scipy:SLSQP" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("content", "suffix", "match"),
    [
        ("{not json", ".json", "not valid JSON"),
        ("vertices = [[0, 0], [1, 0]", ".toml", "not valid TOML"),
        ('{"points": [[0, 0], [1, 0], [0, 1]]}', ".json", "must define 'vertices'"),
        ('{"vertices": [[0, 0], [2, 0], [1, 0.1], [2, 2], [0, 2]]}', ".json", "not convex"),
        ('{"vertices": [[0, 0], [1, 0], [0, 1]]}', ".yaml", "must end in .json or .toml"),
        ('{"vertices": [[0, 0], [1, 0], [0, 1]]}', ".json", "too many robots"),
    ],
)
def test_bad_files_give_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str, suffix: str, match: str
) -> None:
    obj = tmp_path / f"obj{suffix}"
    obj.write_text(content)
    out_json = tmp_path / "out.json"
    rc = main(["solve", str(obj), "--robots", "12", "--json", str(out_json)])
    err = capsys.readouterr().err
    assert rc == 2
    assert match in err
    assert err.count("\n") == 1 and err.startswith("mrs-convex solve: error:")
    assert not out_json.exists()
    assert list(tmp_path.iterdir()) == [obj]  # no half-written or temporary file left


def test_missing_file_and_bad_faulty(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["solve", str(tmp_path / "nope.json"), "--robots", "4"]) == 2
    assert "cannot read object file" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["solve", str(EXAMPLES / "heptagon.toml"), "--robots", "4", "--faulty", "1;2;3"])
    assert exc.value.code == 2
    assert "expected X,Y" in capsys.readouterr().err


def test_output_directory_missing_leaves_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "no_dir" / "out.json"
    rc = main(["solve", str(EXAMPLES / "heptagon.toml"), "-n", "4", "--starts", "1",
               "--json", str(target)])  # fmt: skip
    assert rc == 2
    assert "does not exist" in capsys.readouterr().err
    assert not target.parent.exists()
