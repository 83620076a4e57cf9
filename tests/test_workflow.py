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
        ["config.yaml", "ci_a", "ci_b", "cities", "drives", "figures", "logs", "benchmarks", "split.parquet", "tables",
         "labels", "exports", "inputs"])
    for seq in ("ci_a", "ci_b"):
        assert sorted(p.name for p in (run / "results" / seq).iterdir()) == sorted(
            ["drive_summary.json", "detections.parquet", "poses.parquet", "pose_quality.json", "map.parquet",
             "map_rejected.parquet", "map.ply", "map_quality_counts.parquet", "map_quality_errors.parquet",
             "reprojection.parquet"])
    assert sorted(p.name for p in (run / "results" / "tables").iterdir()) == sorted(
        [f"{name}.{ext}" for name in ("pose_quality", "map_quality", "reprojection", "label_quality")
         for ext in ("csv", "md")]
        + ["table1.csv", "table1.md", "table1.tex"])
    assert sorted(p.name for p in (run / "results" / "figures").iterdir()) == [
        "city_tiny.png", "instance_size_vs_distance.png", "label_overlays.png", "reprojection_ci_a.png",
        "reprojection_ci_b.png", "split.png"]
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


def test_poses_match_the_truth_and_the_quality_table(run):
    import pandas as pd

    from xdmap.poses.estimate import load_poses
    from xdmap.poses.quality import pose_quality

    table = pd.read_csv(run / "results" / "tables" / "pose_quality.csv")
    assert list(table["sequence"]) == ["ci_a", "ci_b", "all"]
    for seq in ("ci_a", "ci_b"):
        poses, _ = load_poses(run / "results" / seq / "poses.parquet")
        raw = RawDrive.open(run / "results" / "drives" / seq)
        assert list(poses["frame"]) == list(raw.frames["frame"])
        q = pose_quality(RawDrive.poses_matrix(poses)[1], RawDrive.poses_matrix(raw.truth_poses())[1])
        row = table[table["sequence"] == seq].iloc[0]
        assert row["ate_aligned_trans_rmse_m"] == pytest.approx(q["ate_aligned_trans_rmse_m"], rel=1e-9)
        assert q["ate_aligned_trans_rmse_m"] < 0.05 and q["rpe_trans_rmse_m"] < 0.03 and q["ate_trans_rmse_m"] < 2.0
        assert (poses["motion"].iloc[1:] == "lidar").all()


def test_detections_sit_on_true_objects(run):
    from xdmap.detect.base import load_detections, mask_of

    for seq in ("ci_a", "ci_b"):
        detections = load_detections(run / "results" / seq / "detections.parquet")
        raw = RawDrive.open(run / "results" / "drives" / seq)
        objects = raw.truth_objects()
        label_of = np.zeros(int(objects["id"].max()) + 1, np.int64)  # ids 1, 2 (road, sidewalk): background
        label_of[objects["id"]] = objects["label"]
        assert len(detections) > 20
        on_class = []
        for _, row in detections.iterrows():
            ids = raw.camera_ids(int(row["frame"]))[mask_of(row)].astype(np.int64)
            on_class.append((label_of[ids] == row["class"]).any())
        # false positives and class confusions aside, a mask touches the object it was made from,
        # however sloppy thin masks are
        assert np.mean(on_class) > 0.8  # ci_b: 10 false positives and 3 confusions in 83 (the log)


def test_split_is_checked_and_follows_the_test_area(run):
    import pandas as pd

    from xdmap.split import check_split

    split = pd.read_parquet(run / "results" / "split.parquet")
    counts = split["split"].value_counts().to_dict()
    assert counts["train"] > 0 and counts["test"] > 0
    test = split[split["split"] == "test"]
    assert test["x"].between(120, 170).all() and test["y"].between(40, 100).all()
    assert check_split(split, 20.0)["test"] == counts["test"]
    assert split.loc[split["evaluate"], "split"].eq("test").all()
    assert int(split["evaluate"].sum()) == sum(
        len(part[part["split"] == "test"].iloc[::5]) for _, part in split.groupby("sequence"))
    image = io.load_png(run / "results" / "figures" / "split.png")
    assert image.shape[0] > 400 and image.std() > 10


def test_map_elements_table1_and_reprojection(run):
    import pandas as pd

    from xdmap.mapping.build import MAP_COLUMNS

    split = pd.read_parquet(run / "results" / "split.parquet")
    table1 = pd.read_csv(run / "results" / "tables" / "table1.csv")
    assert list(table1["sequence"]) == ["ci_a", "ci_b", "Total"]
    for seq in ("ci_a", "ci_b"):
        m = pd.read_parquet(run / "results" / seq / "map.parquet")
        assert list(m.columns) == [*MAP_COLUMNS, "detections"] and len(m) > 0
        assert (m["n_detections"] >= 3).all() and m["element"].is_unique
        row = table1[table1["sequence"] == seq].iloc[0]
        assert row["n_P"] == (m["class"] == 1).sum() and row["n_TS"] == (m["class"] == 3).sum()
        part = split[split["sequence"] == seq]
        assert row["f_train"] == (part["split"] == "train").sum() and row["f_eval"] == part["evaluate"].sum()
        errors = pd.read_parquet(run / "results" / seq / "map_quality_errors.parquet")
        local = errors[errors["frame"] == "local"]
        assert len(local) > 0 and local["position_m"].max() < 0.5
        rejected = pd.read_parquet(run / "results" / seq / "map_rejected.parquet")
        assert rejected["reason"].str.len().min() > 0
    quality = pd.read_csv(run / "results" / "tables" / "map_quality.csv")
    assert set(quality["sequence"]) == {"ci_a", "ci_b", "all"} and set(quality["frame"]) == {"local", "global"}
    reprojection = pd.read_csv(run / "results" / "tables" / "reprojection.csv")
    scores = pd.concat([pd.read_parquet(run / "results" / s / "reprojection.parquet") for s in ("ci_a", "ci_b")])
    assert reprojection.iloc[-1]["instances"] == len(scores) > 0
    assert reprojection.iloc[-1]["iou_map"] == pytest.approx(scores["iou_map"].mean())


def test_labels_of_every_variant_and_their_quality(run):
    import pandas as pd

    from xdmap.render.sequence import frames_to_render
    from xdmap.variants import Variant

    config = load_config(REPO / "config" / "ci.yaml")
    variants = config["labels"]["variants"]
    assert sorted(p.name for p in (run / "results" / "labels").iterdir()) == sorted(variants)
    split = pd.read_parquet(run / "results" / "split.parquet")
    for name in ("xdmap_r50_f10_mc", "b2_r50_f10_mc", "xdmap_r50_f2_mc"):
        raw = RawDrive.open(run / "results" / "drives" / "ci_b")
        with np.load(run / "results" / "labels" / name / "ci_b" / "labels.npz") as data:
            frames, semantic, offsets = data["frames"], data["semantic"], data["point_offsets"]
            point_semantic = data["point_semantic"]
        assert frames.tolist() == frames_to_render(split, "ci_b", Variant.parse(name), 10.0)
        assert semantic.shape == (len(frames), 16, 256) and set(np.unique(semantic)) <= {0, 1, 2, 3, 255}
        assert offsets[-1] == len(point_semantic) == sum(len(raw.scan(int(f))) for f in frames)
        if name.startswith("b2"):
            assert (semantic[:, :, :40] == 255).all()  # the rear: outside the camera's view
        else:
            assert not (semantic == 255).any()  # XD-MAP labels all around
    export = run / "results" / "exports" / "xdmap_r50_f10_mc" / "ci_b"
    assert sorted(p.name for p in export.iterdir() if not p.name.startswith(".")) == ["coco_panoptic", "semantickitti"]
    with np.load(run / "results" / "labels" / "xdmap_r50_f10_mc" / "ci_b" / "labels.npz") as data:
        frames, offsets, point_semantic = data["frames"], data["point_offsets"], data["point_semantic"]
    labels_sk = sorted((export / "semantickitti" / "labels").iterdir())
    assert [p.stem for p in labels_sk] == [f"{f:06d}" for f in frames]
    first = np.fromfile(labels_sk[0], dtype=np.uint32)
    assert np.array_equal(first & 0xFFFF, point_semantic[offsets[0]:offsets[1]])
    for mc in ("mc", "nomc"):
        with np.load(run / "results" / "inputs" / mc / "ci_b" / "inputs.npz") as data:
            assert data["channels"].shape == (len(data["frames"]), 5, 16, 256)
            assert data["valid"].any() and (data["channels"][:, 0][data["valid"]] > 0).all()
    table = pd.read_csv(run / "results" / "tables" / "label_quality.csv")
    assert set(table["variant"]) == set(variants) and set(table["sequence"]) == {"ci_a", "ci_b", "all"}
    pooled = table[table["sequence"] == "all"].set_index("variant")
    assert pooled.loc["xdmap_r50_f10_mc", "miou3d"] > pooled.loc["xdmap_r50_f10_nomc", "miou3d"]
    assert pooled.loc["xdmap_r50_f10_mc", "miou2d"] > pooled.loc["b2_r50_f10_mc", "miou2d"]
    assert pooled.loc["xdmap_r50_f10_mc", "miou3d"] > pooled.loc["b1_r50_f10_mc", "miou3d"]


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
