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


def _killed_writer(tmp_path, kind: str):
    """A child process that starts writing tmp_path/'drive' (a folder) or 'out.npz' and is killed
    with SIGKILL before it finishes: its temporary stays behind."""
    import signal
    import subprocess
    import sys
    import time

    target = tmp_path / ("drive" if kind == "dir" else "out.npz")
    opener = "atomic_dir" if kind == "dir" else "atomic_path"
    code = (f"import time, pathlib; from xdmap import io\n"
            f"with io.{opener}(pathlib.Path({str(target)!r})) as tmp:\n"
            f"    (tmp / 'a').write_text('x') if {kind == 'dir'} else tmp.write_text('x')\n"
            f"    print('writing', flush=True); time.sleep(60)\n")
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "writing"
    child.send_signal(signal.SIGKILL)
    child.wait(timeout=10)
    time.sleep(0.05)
    return target


@pytest.mark.parametrize("kind", ["dir", "file"])
def test_a_rerun_removes_what_a_killed_writer_left_and_nothing_else(tmp_path, kind, caplog):
    target = _killed_writer(tmp_path, kind)
    left = [p for p in tmp_path.iterdir()]
    assert len(left) == 1 and left[0].name.startswith(f".{target.name}.") and ".tmp" in left[0].name
    # a temporary of a running writer (this process) and an unrelated dot file stay
    mine = tmp_path / f".{target.name}.{os.getpid()}@{io._host()}.abc.tmp"
    mine.mkdir()
    (tmp_path / f".{target.name}.notes").write_text("keep")
    opener = io.atomic_dir if kind == "dir" else io.atomic_path
    with opener(target) as tmp:
        (tmp / "a").write_text("y") if kind == "dir" else tmp.write_text("y")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([target.name, mine.name, f".{target.name}.notes"])
    assert f"removed {left[0]}, left by a writer of {target} that was killed" in caplog.text


@pytest.fixture
def small_disk(tmp_path):
    """A 256 KiB tmpfs, mounted for the test (root only: the storage faults need a real file
    system that fills up or turns read-only; skipped where none can be mounted)."""
    import subprocess

    mount = tmp_path / "disk"
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mount)], capture_output=True, text=True)
    if done.returncode:
        pytest.skip(f"no tmpfs can be mounted here ({done.stderr.strip() or done.returncode})")
    yield mount
    subprocess.run(["umount", "-l", str(mount)], check=True)


def _writers():
    import numpy as np
    import pandas as pd

    big = np.random.default_rng(0).random(100_000)  # 800 kB: more than the disk holds

    def folder(path):
        with io.atomic_dir(path) as tmp:
            io.save_npz(tmp / "part.npz", a=big)

    return {"table.parquet": lambda p: io.save_parquet(p, pd.DataFrame({"a": big})),
            "arrays.npz": lambda p: io.save_npz(p, a=big),
            "image.png": lambda p: io.save_png(p, np.random.default_rng(0).integers(0, 256, (600, 600), np.uint8)),
            "drive": folder}


@pytest.mark.parametrize("name", sorted(_writers()))
def test_a_full_disk_is_an_error_naming_the_result_and_keeps_the_previous_version(small_disk, name):
    import errno

    import numpy as np

    path = small_disk / "results" / name
    path.parent.mkdir()
    if name == "drive":
        with io.atomic_dir(path) as tmp:
            (tmp / "old.txt").write_text("previous")
        before = {p.name: p.read_bytes() for p in path.iterdir()}
    else:
        io.save_npz(path, a=np.zeros(3)) if name.endswith(".npz") else path.write_bytes(b"previous")
        before = path.read_bytes()
    with pytest.raises(OSError, match=rf"{path}: not written: the disk is full .*nothing was left under its name") as err:
        _writers()[name](path)
    assert err.value.errno == errno.ENOSPC
    assert sorted(p.name for p in path.parent.iterdir()) == [name]  # no temporary left
    assert ({p.name: p.read_bytes() for p in path.iterdir()} if name == "drive" else path.read_bytes()) == before


def test_a_results_folder_turned_read_only_mid_run_is_an_error_naming_the_result(small_disk):
    import errno
    import subprocess

    import yaml

    first, second = small_disk / "results" / "a.yaml", small_disk / "results" / "b.yaml"
    io.save_yaml(first, {"a": 1})
    subprocess.run(["mount", "-o", "remount,ro", str(small_disk)], check=True)
    try:
        with pytest.raises(OSError, match=rf"{second}: not written: the file system is read-only") as err:
            io.save_yaml(second, {"b": 2})
        assert err.value.errno == errno.EROFS
        with pytest.raises(OSError, match=rf"{small_disk}/results/new/c.yaml: not written: the file system is read-only"):
            io.save_yaml(small_disk / "results" / "new" / "c.yaml", {"c": 3})
    finally:
        subprocess.run(["mount", "-o", "remount,rw", str(small_disk)], check=True)
    assert sorted(p.name for p in first.parent.iterdir()) == ["a.yaml"] and yaml.safe_load(first.read_text()) == {"a": 1}
    io.save_yaml(second, {"b": 2})  # writable again: the next run writes
    assert yaml.safe_load(second.read_text()) == {"b": 2}


def test_a_job_stopped_by_sigterm_removes_its_temporaries_and_says_why(tmp_path):
    """SIGTERM (Snakemake's process group, a scheduler) ends a job script with logs.Stopped: the
    writer's temporary goes, no output appears, and the log's last line says why."""
    import signal
    import subprocess
    import sys
    import textwrap

    code = textwrap.dedent("""
        import sys, time
        from xdmap import io, logs
        logs.to_file(sys.argv[1])
        with io.atomic_path(sys.argv[2]) as tmp:
            tmp.write_text("partial")
            print("writing", flush=True, file=sys.__stdout__)
            time.sleep(120)
    """)
    log, out = tmp_path / "job.log", tmp_path / "out" / "result.txt"
    job = subprocess.Popen([sys.executable, "-c", code, str(log), str(out)], stdout=subprocess.PIPE, text=True)
    assert job.stdout.readline().strip() == "writing"
    job.send_signal(signal.SIGTERM)
    assert job.wait(timeout=60) == 1
    assert list(out.parent.iterdir()) == []
    assert log.read_text().strip().splitlines()[-1].startswith("stopped by SIGTERM: its temporaries are removed")
