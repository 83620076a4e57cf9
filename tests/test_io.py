"""Atomic writes: nothing half-written on failure, normal permissions on success."""

from __future__ import annotations

import os
import stat

import pytest

from xdmap import io


def test_atomic_path_leaves_nothing_on_failure_and_normal_permissions_on_success(tmp_path):
    target = tmp_path / "out.txt"
    with pytest.raises(RuntimeError):
        with io.atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("crash")
    assert list(tmp_path.iterdir()) == []
    old = os.umask(0o022)
    try:
        with io.atomic_path(target) as tmp:
            tmp.write_text("whole")
        with io.atomic_dir(tmp_path / "folder") as folder:
            (folder / "a").write_text("x")
    finally:
        os.umask(old)
    assert target.read_text() == "whole"
    assert stat.S_IMODE(target.stat().st_mode) == 0o644  # others can read results on a shared cluster
    assert stat.S_IMODE((tmp_path / "folder").stat().st_mode) == 0o755
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder", "out.txt"]
