"""Atomic output: the destination appears whole, readable by others, or not at all."""

from __future__ import annotations

import stat

import pytest

from mrs_convex.fileio import atomic_path, write_atomic


def test_write_atomic_text_and_bytes(tmp_path):
    p = write_atomic(tmp_path / "a.json", '{"x": 1}\n')
    assert p.read_text() == '{"x": 1}\n'
    assert stat.S_IMODE(p.stat().st_mode) == 0o644  # mkstemp alone would leave 0600
    write_atomic(p, b"\x00\x01")
    assert p.read_bytes() == b"\x00\x01"
    assert sorted(q.name for q in tmp_path.iterdir()) == ["a.json"]  # no temp left over


def test_failure_leaves_no_file_and_keeps_the_old_one(tmp_path):
    dest = tmp_path / "fig.png"
    with pytest.raises(RuntimeError), atomic_path(dest) as tmp:
        tmp.write_bytes(b"half")
        raise RuntimeError("drawing failed")
    assert list(tmp_path.iterdir()) == []
    dest.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(dest) as tmp:
        tmp.write_text("new, half")
        raise RuntimeError("again")
    assert dest.read_text() == "old" and list(tmp_path.iterdir()) == [dest]
