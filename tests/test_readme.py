"""The README's Python example runs as written (dccp style: the README example is a test)."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"


def _block(heading: str, lang: str) -> str:
    text = README.read_text(encoding="utf-8")
    section = text.split(f"\n## {heading}\n", 1)[1].split("\n## ", 1)[0]
    match = re.search(rf"```{lang}\n(.*?)```", section, re.S)
    assert match, f"no ```{lang} block under '## {heading}'"
    return match.group(1)


def test_quick_start_runs(capsys):
    code = _block("Quick start", "python")
    exec(compile(code, "README.md#quick-start", "exec"), {})
    out = capsys.readouterr().out
    assert "objective" in out and "clearance" in out


def test_the_two_commands_are_at_the_top():
    head = README.read_text(encoding="utf-8")[:1500]
    assert 'python -m pip install -e ".[paper]" && python -m paper_repro' in head
    # the `paper` extra installs what every figure needs (fig_5_1_physics runs MuJoCo)
    pyproject = (README.parent / "pyproject.toml").read_text(encoding="utf-8")
    paper = re.search(r"^paper = \[(.*)\]$", pyproject, re.M)
    assert paper and "mrs_convex[solvers]" in paper.group(1) and "[physics]" in paper.group(1)
    assert 'python -m pip install -e ".[test]" && python -m pytest -q' in head
    ci = (README.parent / ".ci" / "run").read_text(encoding="utf-8")
    assert 'pip install --quiet -e ".[test]"' in ci and "python -m pytest -q" in ci
