"""Integration: the whole workflow on config/ci.yaml in a temporary directory, outputs checked by value."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from tests.conftest import REPO
from xdmap import io
from xdmap.config import load_config
from xdmap.drive import RawDrive
from xdmap.sim.drive import Rig, city_from_config, trigger_times
from xdmap.sim.trajectory import drive

SNAKEMAKE = Path(sys.executable).with_name("snakemake")
pytestmark = pytest.mark.integration


def _snakemake(workdir: Path, *args: str, config: Path = REPO / "config" / "ci.yaml") -> subprocess.CompletedProcess:
    cmd = [str(SNAKEMAKE), "--snakefile", str(REPO / "Snakefile"), "--directory", str(workdir),
           "--configfile", str(config), "--cores", "2", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=900)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    workdir = tmp_path_factory.mktemp("ci_run")
    result = _snakemake(workdir)
    assert result.returncode == 0, result.stderr[-4000:]
    return workdir


def test_outputs_are_exactly_the_expected_ones(run):
    assert sorted(p.name for p in (run / "results").iterdir()) == sorted(
        ["config.yaml", "ci_a", "ci_b", "cities", "drives", "figures", "logs", "benchmarks"])
    assert sorted(p.name for p in (run / "results" / "drives").iterdir()) == ["ci_a", "ci_b"]
    assert not list((run / "results").rglob("*.tmp*")), "temporary files left behind"


def test_effective_config_is_the_validated_config(run):
    saved = yaml.safe_load((run / "results" / "config.yaml").read_text())
    assert saved == load_config(REPO / "config" / "ci.yaml")


def test_drives_match_what_the_library_predicts(run):
    config = load_config(REPO / "config" / "ci.yaml")
    rig = Rig.from_config(config["sensors"])
    city = city_from_config("tiny", config)
    for seq, spec in config["sequences"].items():
        summary = json.loads((run / "results" / seq / "drive_summary.json").read_text())
        trajectory = drive(city, [tuple(r) for r in spec["route"]], spec["speed_mps"])
        expected_times = trigger_times(trajectory, rig)
        assert summary["n_frames"] == len(expected_times) > 20
        raw = RawDrive.open(run / "results" / "drives" / seq)
        assert np.allclose(raw.frames["t"], expected_times)
        assert summary["n_points"] == sum(len(raw.scan(f)) for f in raw.frames["frame"])
        assert summary["length_m"] == pytest.approx(trajectory.length, rel=0.15)  # GNSS path: noise adds length
        poses = raw.truth_poses()
        assert np.allclose(poses[["x", "y"]].to_numpy(), trajectory.poses(expected_times)[:, :2, 3])
        assert raw.meta.lidar.shape == (16, 256) and (raw.meta.camera.width, raw.meta.camera.height) == (192, 72)


def test_city_objects_and_figure(run):
    config = load_config(REPO / "config" / "ci.yaml")
    city = city_from_config("tiny", config)
    import pandas as pd

    stored = pd.read_parquet(run / "results" / "cities" / "tiny" / "objects.parquet")
    pd.testing.assert_frame_equal(stored, city.objects)
    image = io.load_png(run / "results" / "figures" / "city_tiny.png")
    assert image.shape[0] > 400 and image.shape[1] > 400 and image.std() > 10


def test_rerun_has_nothing_to_do(run):
    result = _snakemake(run, "--dry-run")
    assert result.returncode == 0
    assert "Nothing to be done" in result.stdout + result.stderr


def test_config_typo_stops_the_workflow_before_any_job(tmp_path):
    bad = yaml.safe_load((REPO / "config" / "ci.yaml").read_text())
    bad["sensors"]["camera"]["widht"] = 100
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(bad))
    result = _snakemake(tmp_path / "work", config=path)
    assert result.returncode != 0
    assert "sensors.camera.widht: unknown key" in result.stdout + result.stderr
    assert not (tmp_path / "work" / "results").exists()
