"""Integration: the whole workflow on config/ci.yaml in a temporary directory, outputs checked by
value; the README's commands from the checkout root, counted in dry runs; what an edit to one
sequence reruns."""

from __future__ import annotations

import re
import shlex
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from tests.conftest import REPO
from tests.workflow_support import FACTOR, SNAKEMAKE, command, planned_jobs, snakemake, timeout_after
from xdmap import artifacts, figures, io, labels
from xdmap import workflow as targets
from xdmap.config import load_config, validate_config
from xdmap.drive import RawDrive
from xdmap.learn import checkpoint
from xdmap.poses.quality import GOALS, pose_quality
from xdmap.poses.table import load_poses
from xdmap.render.inputs import load_inputs
from xdmap.render.labelset import load_labels
from xdmap.sim.city import City
from xdmap.sim.drive import Rig, city_from_config, trigger_times
from xdmap.sim.trajectory import drive
from xdmap.split import frames_used
from xdmap.variants import Variant

CI = load_config(REPO / "config" / "ci.yaml")
pytestmark = pytest.mark.integration


PER_SEQUENCE = ("simulate_drive", "check_drive", "detect", "estimate_poses", "pose_quality", "split", "map_quality",
                "reproject")
GLOBAL = ("effective_config", "pose_table", "split_check", "map_table", "look_alike_roc", "table1", "reprojection_table",
          "label_table", "all", "model_tables", "prediction_figures", "label_breakdown_table")


def expected_jobs(config: dict, sequences: int | None = None, cities: int | None = None,
                  label_figures: int = 1) -> dict[str, int]:
    """The DAG of a config, per rule: every sequence's chain, its city, and the global steps;
    ``sequences``/``cities`` count only so many of them (an edit's reach)."""
    S = len(config["sequences"]) if sequences is None else sequences
    C = len(config["cities"]) if cities is None else cities
    V, E = len(config["labels"]["variants"]), len(config["labels"]["export"])
    jobs = {rule: S for rule in PER_SEQUENCE}
    if config["mapping"]["scope"] == "city":  # a city's map and every sequence's view of it
        jobs.update({"fit_city_map": len(targets.map_cities(config)), "sequence_map": len(config["sequences"])})
    else:
        jobs["fit_map"] = S
    jobs["odometry"] = S * config["poses"]["chunks"]
    jobs["simulate_frames"] = S * config["simulation"]["chunks"]
    B = len(config["evaluation"]["breakdown_variants"])
    jobs.update({"render_labels": V * S, "label_quality": V * S, "export_labels": E * S, "network_inputs": 2 * S,
                 "label_breakdown": B * S,
                 "build_city": C, "plot_city": len(config["cities"]), "label_figures": label_figures})
    jobs.update({rule: 1 for rule in GLOBAL})
    # training and evaluation read every sequence: an edit anywhere retrains everything
    # a browser shows the 2D model's predictions where the browser's variant is trained: then every
    # sequence's browser follows the models
    trained = config["browser"]["variant"] in config["training"]["semantic2d"]["variants"]
    jobs["frame_browser"] = len(config["sequences"]) if trained else S
    jobs["train"] = len(targets.training_runs(config))
    jobs["evaluate"] = len(targets.model_metrics(config))
    return {rule: n for rule, n in jobs.items() if n}


@pytest.fixture(scope="module")
def run(ci_run):
    """The session's ci run (tests/conftest.py): read it, never change it."""
    return ci_run.path


def test_outputs_are_exactly_the_expected_ones(run):
    assert sorted(p.name for p in (run / "results").iterdir()) == sorted(
        ["config.yaml", "ci_a", "ci_b", "cities", "maps", "drives", "figures", "logs", "benchmarks", "split_check.json",
         "tables", "labels", "exports", "inputs", "models", "metrics", "predictions", "browser"])
    assert sorted(p.name for p in (run / "results" / "maps" / "tiny").iterdir()) == [
        "map.parquet", "map.ply", "map_rejected.parquet"]  # mapping.scope city: one map of both sequences
    assert sorted(p.name for p in (run / "results" / "browser").iterdir()) == ["ci_a", "ci_b"]
    assert not (run / "results" / "simulation").exists()  # the simulated parts are temporary
    for seq in ("ci_a", "ci_b"):
        assert sorted(p.name for p in (run / "results" / seq).iterdir()) == sorted(
            ["drive_summary.json", "detections.parquet", "odometry", "poses.parquet", "pose_quality.json",
             "split.parquet", "map.parquet", "map_quality_counts.parquet",
             "map_quality_errors.parquet", "reprojection.parquet"])
        chunks = CI["poses"]["chunks"]
        assert sorted(p.name for p in (run / "results" / seq / "odometry").iterdir()) == sorted(
            f"{i}-of-{chunks}.parquet" for i in range(1, chunks + 1))
    assert sorted(p.name for p in (run / "results" / "tables").iterdir()) == sorted(
        [f"{name}.{ext}" for name in ("pose_quality", "split", "map_quality", "reprojection", "label_quality",
                                      "label_by_distance", "label_losses", "label_loss_objects", "look_alike_roc",
                                      "look_alike_roc_curves")
         for ext in ("csv", "md")]
        + ["table1.csv", "table1.md", "table1.tex"] + [Path(p).name for p in targets.model_table_outputs()])
    assert sorted(p.name for p in (run / "results" / "figures").iterdir()) == [
        "city_tiny.png", "instance_size_vs_distance.png", "label_breakdown.png", "label_overlays.png",
        "look_alike_roc.png", "predictions.png", "predictions_bev.png", "reprojection_ci_a.png", "reprojection_ci_b.png", "split.png"]
    for task, variant, k in targets.training_runs(CI):  # the model folders hold these and no resume state
        folder = run / "results" / "models" / task / variant / f"seed{k}"
        assert sorted(p.name for p in folder.iterdir()) == ["loss.csv", "loss.png", "model.pt", "normalisation.yaml",
                                                             "train_config.yaml"]
    assert sorted(str(p.relative_to(run)) for p in (run / "results" / "metrics").rglob("*.json")) == sorted(
        targets.model_metrics(CI))
    assert sorted(p.name for p in (run / "results" / "drives").iterdir()) == ["ci_a", "ci_b"]
    assert not list((run / "results").rglob("*.tmp*")), "temporary files left behind"


def test_every_result_records_what_it_is_and_whose(run):
    for seq in ("ci_a", "ci_b"):
        assert artifacts.POSES.identity(run / "results" / seq / "poses.parquet") == {"sequence": seq}
        assert artifacts.MAP.identity(run / "results" / seq / "map.parquet", sequence=seq)
        with pytest.raises(artifacts.ArtifactError, match="field 'artifact': expected a map artifact, found 'poses'"):
            artifacts.MAP.load(run / "results" / seq / "poses.parquet")
    labels_b = load_labels(run / "results" / "labels" / "b1_r50_f10_mc" / "ci_b" / "labels.npz")
    assert (labels_b.variant, labels_b.sequence) == ("b1_r50_f10_mc", "ci_b")
    city = City.load(run / "results" / "cities" / "tiny")  # no config needed
    pd.testing.assert_frame_equal(city.objects, city_from_config("tiny", CI).objects)
    assert city.params == city_from_config("tiny", CI).params


def test_effective_config_is_the_validated_config(run):
    saved = yaml.safe_load((run / "results" / "config.yaml").read_text())
    assert saved == CI


def test_drives_match_what_the_library_predicts(run):
    rig = Rig.from_config(CI["sensors"])
    city = city_from_config("tiny", CI)
    for seq, spec in CI["sequences"].items():
        summary = artifacts.DRIVE_SUMMARY.load(run / "results" / seq / "drive_summary.json", sequence=seq)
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


def _colour_pixels(image: np.ndarray, rgb, tol: int = 10) -> int:
    return int((np.abs(image[..., :3].astype(int) - np.array(rgb)).max(axis=-1) <= tol).sum())


def test_city_figure_shows_every_object_class(run):
    image = io.load_png(run / "results" / "figures" / "city_tiny.png")
    assert image.shape[:2] == (8 * 120, 10 * 120)
    for c in labels.OBJECT_CLASSES:
        assert _colour_pixels(image, labels.CLASSES[c][1]) > 0, labels.class_name(c)


def test_poses_match_the_truth_and_the_quality_table(run):
    table = pd.read_csv(run / "results" / "tables" / "pose_quality.csv")
    assert list(table["sequence"]) == ["ci_a", "ci_b", "all"]
    for seq in ("ci_a", "ci_b"):
        poses = load_poses(run / "results" / seq / "poses.parquet", sequence=seq).table
        raw = RawDrive.open(run / "results" / "drives" / seq)
        assert list(poses["frame"]) == list(raw.frames["frame"])
        q = pose_quality(RawDrive.poses_matrix(poses)[1], RawDrive.poses_matrix(raw.truth_poses())[1])
        row = table[table["sequence"] == seq].iloc[0]
        assert row["ate_aligned_trans_rmse_m"] == pytest.approx(q["ate_aligned_trans_rmse_m"], rel=1e-9)
        # the goals: RPE over 10 m; ATE after alignment (the GNSS bias is in the absolute error)
        assert q["rpe_trans_rmse_m"] <= GOALS["rpe_trans_rmse_m"] and q["rpe_rot_rmse_deg"] <= GOALS["rpe_rot_rmse_deg"]
        assert q["ate_aligned_trans_rmse_m"] <= GOALS["ate_trans_rmse_m"] and q["ate_trans_rmse_m"] < 2.0
        assert bool(row["rpe_trans_rmse_m_meets_goal"]) and (poses["motion"].iloc[1:] == "lidar").all()


def test_detections_sit_on_true_objects(run):
    from xdmap.detect.masks import mask_of

    for seq in ("ci_a", "ci_b"):
        detections = artifacts.DETECTIONS.load(run / "results" / seq / "detections.parquet", sequence=seq)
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
    splits = {seq: artifacts.SPLIT.load(run / "results" / seq / "split.parquet", sequence=seq) for seq in CI["sequences"]}
    split = pd.concat(list(splits.values()))
    counts = split["split"].value_counts().to_dict()
    assert counts["train"] > 0 and counts["test"] > 0
    test = split[split["split"] == "test"]
    assert test["x"].between(120, 170).all() and test["y"].between(40, 100).all()
    check = artifacts.SPLIT_CHECK.load(run / "results" / "split_check.json")
    assert {k: v for k, v in check["cities"]["tiny"].items() if k != "min_train_test_m"} == {
        **{s: counts.get(s, 0) for s in ("train", "test", "buffer")}, "evaluated": int(split["evaluate"].sum())}
    assert check["sequences"] == ["ci_a", "ci_b"] and check["min_distance_m"] == CI["split"]["buffer_m"]
    # the gap measured frame to frame, and the object leak per tau and rate in the split table
    xy = {s: split.loc[split["split"] == s, ["x", "y"]].to_numpy() for s in ("train", "test")}
    gap = np.sqrt(((xy["train"][:, None] - xy["test"][None]) ** 2).sum(-1)).min()
    assert check["cities"]["tiny"]["min_train_test_m"] == pytest.approx(gap) and gap >= CI["split"]["buffer_m"]
    table = pd.read_csv(run / "results" / "tables" / "split.csv")
    assert sorted(zip(table["range_m"], table["rate_hz"])) == sorted(
        {(float(Variant.parse(v).range_m), float(Variant.parse(v).rate_hz)) for v in CI["labels"]["variants"]})
    assert (table["objects_leaked"] <= table["objects_evaluated"]).all() and (table["objects_evaluated"] > 0).all()
    # a wider tau sees more: the leak cannot shrink from 30 to 70 m at 10 Hz
    at10 = table[table["rate_hz"] == 10.0].set_index("range_m")
    assert at10.loc[30.0, "objects_leaked"] <= at10.loc[50.0, "objects_leaked"] <= at10.loc[70.0, "objects_leaked"]
    assert split.loc[split["evaluate"], "split"].eq("test").all()
    assert int(split["evaluate"].sum()) == sum(len(p[p["split"] == "test"].iloc[::5]) for p in splits.values())
    image = io.load_png(run / "results" / "figures" / "split.png")
    for name, colour in figures.SPLIT_COLOURS.items():
        if counts.get(name):
            assert _colour_pixels(image, [int(colour[k:k + 2], 16) for k in (1, 3, 5)]) > 0, name


def test_map_elements_table1_and_reprojection(run):
    table1 = pd.read_csv(run / "results" / "tables" / "table1.csv")
    assert list(table1["sequence"]) == ["ci_a", "ci_b", "Total"]
    city = artifacts.CITY_MAP.load(run / "results" / "maps" / "tiny" / "map.parquet", city="tiny")
    assert (city["n_detections"] >= 3).all() and set(city["sequence"]) == {"ci_a", "ci_b"}
    assert not city.duplicated(["sequence", "element"]).any()
    assert not city.duplicated(["sequence", "object"]).any()  # an object has one copy per sequence at most
    for seq in ("ci_a", "ci_b"):
        m = artifacts.MAP.load(run / "results" / seq / "map.parquet", sequence=seq)
        assert list(m.columns) == artifacts.MAP.names and len(m) > 0 and m["element"].is_unique
        own = city[city["sequence"] == seq].set_index("object")
        # the view: the sequence's own elements untouched (ids the city's objects), and what only
        # the other sequence mapped, without detections
        assert set(own.index) <= set(m["element"]) <= set(city["object"])
        view = m.set_index("element")
        for k in ("x", "y", "z", "radius", "height", "n_detections"):
            np.testing.assert_array_equal(view.loc[own.index, k].to_numpy(), own[k].to_numpy())
        lent = view.loc[~view.index.isin(own.index)]
        assert all(len(d) == 0 for d in lent["detections"])
        seen = m[[len(ds) > 0 for ds in m["detections"]]]
        assert set(seen["element"]) == set(own.index)
        row = table1[table1["sequence"] == seq].iloc[0]  # Table 1 counts what the sequence mapped itself
        assert row["n_P"] == (seen["class"] == 1).sum() and row["n_TS"] == (seen["class"] == 3).sum()
        part = artifacts.SPLIT.load(run / "results" / seq / "split.parquet")
        assert row["f_train"] == (part["split"] == "train").sum() and row["f_eval"] == part["evaluate"].sum()
        errors = artifacts.MAP_ERRORS.load(run / "results" / seq / "map_quality_errors.parquet", sequence=seq)
        local = errors[errors["frame"] == "local"]
        assert len(local) > 0 and local["position_m"].max() < 0.5
        # every sign faces the way it does: ci_b's sign 128 faces away from the road, seen only from behind
        assert (local.loc[local["class"] == labels.TRAFFIC_SIGN, "facing_deg"] < 10).all()
    rejected = artifacts.CITY_REJECTED.load(run / "results" / "maps" / "tiny" / "map_rejected.parquet", city="tiny")
    assert rejected["reason"].str.len().min() > 0 and set(rejected["sequence"]) <= {"ci_a", "ci_b"}
    # the look-alike ROC judges what the maps judged: at the configured threshold its test keeps
    # exactly the maps' own elements, and rejects the candidates the maps rejected as look-alikes
    roc = pd.read_csv(run / "results" / "tables" / "look_alike_roc.csv").set_index("test")
    configured = roc.loc[CI["mapping"]["look_alike_test"]]
    assert configured["kept_real"] + configured["kept_negatives"] == (city["n_detections"] > 0).sum()
    tested = (rejected["n_visible"] >= 0).sum()
    assert configured["real"] + configured["negatives"] == (city["n_detections"] > 0).sum() + tested
    assert (city["n_visible"] > 0).all()
    back = artifacts.MAP_ERRORS.load(run / "results" / "ci_b" / "map_quality_errors.parquet")
    assert 128 in back.loc[back["frame"] == "local", "truth_instance"].tolist()
    quality = pd.read_csv(run / "results" / "tables" / "map_quality.csv")
    assert set(quality["sequence"]) == {"ci_a", "ci_b", "all"} and set(quality["frame"]) == {"local", "global"}
    signs = quality[(quality["sequence"] == "all") & (quality["frame"] == "local") & (quality["class"] == "traffic_sign")]
    assert signs["facing_within_10deg"].iloc[0] == 1.0 and signs["median_facing_deg"].iloc[0] < 5
    reprojection = pd.read_csv(run / "results" / "tables" / "reprojection.csv")
    scores = pd.concat([artifacts.REPROJECTION.load(run / "results" / s / "reprojection.parquet") for s in ("ci_a", "ci_b")])
    assert reprojection.iloc[-1]["instances"] == len(scores) > 0
    assert reprojection.iloc[-1]["iou_map"] == pytest.approx(scores["iou_map"].mean())


def _never_in_view(raw: RawDrive) -> np.ndarray:
    """[W] bool: range-image columns the camera sees at no range (min to max) on any beam, and
    neither do their neighbours; from the rig and the pinhole model (K, width, height) alone."""
    lidar, cam = raw.meta.lidar, raw.meta.camera
    ranges = np.linspace(lidar.min_range_m, lidar.max_range_m, 60)
    points = lidar.directions()[None] * ranges[:, None, None, None]  # [R,H,W,3]
    T = raw.meta.T_camera_lidar
    p = points @ T[:3, :3].T + T[:3, 3]
    z = p[..., 2]
    u = cam.K[0, 0] * p[..., 0] / np.where(z > 0, z, 1) + cam.K[0, 2]
    v = cam.K[1, 1] * p[..., 1] / np.where(z > 0, z, 1) + cam.K[1, 2]
    seen = ((z > 0) & (u >= -0.5) & (u < cam.width - 0.5) & (v >= -0.5) & (v < cam.height - 0.5)).any(axis=(0, 1))
    return ~(seen | np.roll(seen, 1) | np.roll(seen, -1))


def test_labels_of_every_variant_and_their_quality(run):
    variants = CI["labels"]["variants"]
    assert sorted(p.name for p in (run / "results" / "labels").iterdir()) == sorted(variants)
    split = artifacts.SPLIT.load(run / "results" / "ci_b" / "split.parquet")
    raw = RawDrive.open(run / "results" / "drives" / "ci_b")
    rear = _never_in_view(raw)
    assert 0.3 < rear.mean() < 0.8  # a ~100 degree camera misses most of the turn
    for name in ("xdmap_r50_f10_mc", "b2_r50_f10_mc", "xdmap_r50_f2_mc"):
        rendered = load_labels(run / "results" / "labels" / name / "ci_b" / "labels.npz", variant=name)
        assert rendered.frames.tolist() == frames_used(split, 10.0, Variant.parse(name).rate_hz)
        assert rendered.semantic.shape == (len(rendered.frames), 16, 256)
        semantic = np.stack(list(rendered.semantic))  # read frame by frame (labels.npz holds one member each)
        assert set(np.unique(semantic)) <= {0, 1, 2, 3, 255}
        assert rendered.point_offsets[-1] == sum(len(raw.scan(int(f))) for f in rendered.frames)
        if name.startswith("b2"):
            assert (semantic[:, :, rear] == 255).all()  # outside the camera's view
        else:
            assert not (semantic == 255).any()  # XD-MAP labels all around
            assert (semantic[:, :, rear] > 0).any()  # also where the camera never looked
    export = run / "results" / "exports" / "xdmap_r50_f10_mc" / "ci_b"
    assert sorted(p.name for p in export.iterdir() if not p.name.startswith(".")) == ["coco_panoptic", "semantickitti"]
    rendered = load_labels(run / "results" / "labels" / "xdmap_r50_f10_mc" / "ci_b" / "labels.npz")
    labels_sk = sorted((export / "semantickitti" / "labels").iterdir())
    assert [p.stem for p in labels_sk] == [f"{f:06d}" for f in rendered.frames]
    first = np.fromfile(labels_sk[0], dtype=np.uint32)
    assert np.array_equal(first & 0xFFFF, rendered.points(0)[0])
    for mc in ("mc", "nomc"):
        inputs = load_inputs(run / "results" / "inputs" / mc / "ci_b" / "inputs.npz", sequence="ci_b", mc=mc)
        assert inputs.channels.shape == (len(inputs.frames), 5, 16, 256) and inputs.motion_compensation == (mc == "mc")
        valid, channels = np.stack(list(inputs.valid)), np.stack(list(inputs.channels))
        assert valid.any() and (channels[:, 0][valid] > 0).all()
    table = pd.read_csv(run / "results" / "tables" / "label_quality.csv")
    assert set(table["variant"]) == set(variants) and set(table["sequence"]) == {"ci_a", "ci_b", "all"}
    pooled = table[table["sequence"] == "all"].set_index("variant")
    assert pooled.loc["xdmap_r50_f10_mc", "miou3d"] > pooled.loc["xdmap_r50_f10_nomc", "miou3d"]
    assert pooled.loc["xdmap_r50_f10_mc", "miou2d"] > pooled.loc["b2_r50_f10_mc", "miou2d"]
    assert pooled.loc["xdmap_r50_f10_mc", "miou3d"] > pooled.loc["b1_r50_f10_mc", "miou3d"]


def test_the_label_breakdown_accounts_for_every_truth_pixel_and_point(run):
    """The losses by reason plus the labelled pixels are the truth pixels of each class, and
    the truth counts by distance and by reason agree with the label-quality confusion."""
    losses = pd.read_csv(run / "results" / "tables" / "label_losses.csv")
    by_distance = pd.read_csv(run / "results" / "tables" / "label_by_distance.csv")
    quality = pd.read_csv(run / "results" / "tables" / "label_quality.csv")
    q = quality[(quality["variant"] == "xdmap_r50_f10_mc") & (quality["sequence"] == "all")].iloc[0]
    for name in ("pole", "traffic_light", "traffic_sign"):
        part = losses[(losses["variant"] == "xdmap_r50_f10_mc") & (losses["class"] == name)]
        assert np.isclose(part["pixel_share"].sum(), 100.0) and np.isclose(part["point_share"].sum(), 100.0)
        truth_px = part["pixels"].sum()
        d2 = by_distance[(by_distance["kind"] == "2d") & (by_distance["class"] == name)]
        assert d2["truth"].sum() == truth_px
        labelled = part.loc[part["reason"] == "labelled", "pixels"].iat[0]
        assert np.isclose(100 * labelled / truth_px, q[f"recall2d_{name}"], atol=1e-6)
    assert (run / "results" / "figures" / "label_breakdown.png").stat().st_size > 10_000


def test_label_figures_show_the_labels_in_their_class_colours(run):
    from xdmap.render.label_figures import overlay_frame

    overlay = io.load_png(run / "results" / "figures" / "label_overlays.png")
    xdmap = load_labels(run / "results" / "labels" / "xdmap_r50_f10_mc" / "ci_a" / "labels.npz")
    shown = np.unique(xdmap.semantic[xdmap.index(overlay_frame(xdmap))])
    assert set(shown) & set(labels.OBJECT_CLASSES)
    for c in (*labels.OBJECT_CLASSES, labels.IGNORE):  # the frame's classes in their colours, the baselines' ignore
        if c in shown or c == labels.IGNORE:
            assert _colour_pixels(overlay, labels.CLASSES[c][1], tol=1) > 0, labels.class_name(c)
    sizes = io.load_png(run / "results" / "figures" / "instance_size_vs_distance.png")
    assert sizes.shape[:2] == (4 * 110, 12 * 110)


def test_rerun_has_nothing_to_do(run):
    result = snakemake(run, "--dry-run")
    assert result.returncode == 0
    assert "Nothing to be done" in result.stdout + result.stderr


def test_the_run_prints_a_progress_line_per_stage(ci_run):
    """The ci run (with ``--logger xdmap``) plans each stage with its jobs from Snakemake's job
    stats, counts them up in order and ends every stage with a done line; the last says 100%."""
    from xdmap.progress import StageProgress
    from xdmap.resources import STAGE_ORDER

    text = ci_run.log.read_text()
    stages: dict[str, int] = {}
    for rule, n in planned_jobs(text).items():
        stage = StageProgress.stage(rule)
        if stage is not None:
            stages[stage] = stages.get(stage, 0) + n
    planned = re.search(r"\] stages: (.*) jobs \((\d+) in all\)", text)
    assert planned, text[:3000]
    said = {name: int(n) for name, n in (item.rsplit(" ", 1) for item in planned.group(1).split(", "))}
    assert said == stages and int(planned.group(2)) == sum(stages.values())
    assert list(said) == [s for s in STAGE_ORDER if s in stages]  # in pipeline order
    lines = re.findall(r"^\[[\d:]+\] (\w+): (.*) · run (\d+)/(\d+) \((\d+)%\)$", text, re.M)
    assert {stage for stage, *_ in lines} == set(stages)
    for stage, n in stages.items():
        own = [what for s, what, *_ in lines if s == stage]
        assert own[-1].startswith(f"done, {n} job"), (stage, own)
        done = [int(w.split("/")[0]) for w in own[:-1]]
        assert done == sorted(done) and all(d < n for d in done), (stage, own)
    runs = [int(done) for *_, done, _, _ in lines]
    assert runs == sorted(runs) and lines[-1][2:] == (str(sum(stages.values())),) * 2 + ("100",)


def test_a_config_with_every_key_reordered_reruns_nothing(run, tmp_path):
    def reverse(node):
        if isinstance(node, dict):
            return {k: reverse(node[k]) for k in reversed(list(node))}
        return [reverse(x) for x in node] if isinstance(node, list) else node

    path = tmp_path / "reversed.yaml"
    path.write_text(yaml.safe_dump(reverse(yaml.safe_load((REPO / "config" / "ci.yaml").read_text())), sort_keys=False))
    assert path.read_text().split("\n", 1)[0] == "studies:"  # the last key of ci.yaml comes first
    result = snakemake(run, "--dry-run", config=path)
    assert result.returncode == 0 and "Nothing to be done" in result.stdout + result.stderr, result.stdout[-2000:]


def _result_hashes(workdir: Path) -> dict[str, str]:
    """sha256 of every file under results/, logs and benchmarks aside (they hold times)."""
    import hashlib
    root = workdir / "results"
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.rglob("*"))
            if p.is_file() and p.relative_to(root).parts[0] not in ("logs", "benchmarks")}


# The kill-and-resume test redoes three outputs of a copy of the ci run, one of each kind of job
# that writes in steps: ci_b's drive (two simulated parts, then the drive), one label set of ci_b,
# and one model, which reads those labels. The run is limited to them (their rules and targets),
# so that their readers, which the copy holds, stay as they are.
KILLED_VARIANT = "xdmap_r50_f10_mc"
REDONE = {"simulate_frames": "drives/ci_b", "render_labels": f"labels/{KILLED_VARIANT}/ci_b/labels.npz",
          "train": f"models/semantic2d/{KILLED_VARIANT}/seed0"}
KILL_POINTS = {  # what shows that the run is at each point: a drive's part being written, labels, a model's resume state
    "simulate_frames": lambda r: any((r / "simulation/ci_b").glob(".*-of-*.tmp")),
    "render_labels": lambda r: (r / f"logs/render_labels/{KILLED_VARIANT}/ci_b.log").is_file(),
    "train": lambda r: (r / REDONE["train"] / "resume.pt").is_file(),
}


def test_killed_three_times_then_resumed_equals_a_clean_run_byte_for_byte(ci_run, tmp_path):
    """On a copy of the ci run without ci_b's drive, one of its label sets and one model: kill -9
    of the whole run (Snakemake and its jobs) while a part of the drive is written and while the
    labels are rendered, and SIGTERM to it while the model trains (the job says so in its log,
    leaves no temporary, and Snakemake exits and unlocks by itself); each time --unlock and resume
    with --rerun-incomplete. Every output then equals the clean run's byte for byte (the three redone
    in new processes), and nothing temporary is left. Then the pose rule runs again and gives
    the same bytes."""
    import os
    import shutil
    import signal
    import time

    work = tmp_path / "work"
    shutil.copytree(ci_run.path, work, symlinks=True)
    for name in REDONE.values():
        path = work / "results" / name
        shutil.rmtree(path) if path.is_dir() else path.unlink()
    shutil.rmtree(work / "results/logs")  # a job's log shows that it started (KILL_POINTS)
    limit = timeout_after(ci_run.seconds)
    basis = f"the session's ci run, {ci_run.seconds:.0f} s"
    resume = ["--rerun-incomplete", "--allowed-rules", *REDONE, "simulate_drive", "--",
              f"results/{REDONE['simulate_frames']}", f"results/{REDONE['render_labels']}",
              f"results/{REDONE['train']}/model.pt"]
    for point, reached in KILL_POINTS.items():
        job = subprocess.Popen(command(work, *resume), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               start_new_session=True)
        deadline = time.monotonic() + limit
        while not reached(work / "results"):
            assert job.poll() is None, f"the run ended before {point}"
            assert time.monotonic() < deadline, f"the run did not reach {point} in {limit:.0f} s ({basis} x {FACTOR:g})"
            time.sleep(0.05)
        if point == "train":  # a scheduler's or a terminal's stop: SIGTERM to the whole group
            os.killpg(job.pid, signal.SIGTERM)
            assert job.wait(timeout=limit) != 0  # Snakemake sees its job fail and exits by itself
            log = (work / "results/logs/train/semantic2d" / KILLED_VARIANT / "seed0.log").read_text()
            assert "stopped by SIGTERM: its temporaries are removed" in log
            assert not list((work / "results").rglob("*.tmp*")) and not (work / ".snakemake/locks").exists()
        else:
            os.killpg(job.pid, signal.SIGKILL)
            job.wait(timeout=60)
        assert subprocess.run(command(work, "--unlock"), capture_output=True).returncode == 0
    final = snakemake(work, *resume, timeout=limit, basis=basis)
    assert final.returncode == 0, final.stderr[-4000:]
    assert {m.group(1) for m in re.finditer(r"(?:local)?rule (\w+):", final.stdout + final.stderr)} <= set(REDONE) | {
        "simulate_drive"}
    assert not list((work / "results").rglob("*.tmp*")) and not list((work / "results").rglob("resume.pt"))
    clean, resumed = _result_hashes(ci_run.path), _result_hashes(work)
    assert sorted(resumed) == sorted(clean)
    assert [name for name in clean if clean[name] != resumed[name]] == []
    again = snakemake(work, "--forcerun", "estimate_poses", "--allowed-rules", "estimate_poses", "--",
                      "results/ci_a/poses.parquet", "results/ci_b/poses.parquet", timeout=limit, basis=basis)
    assert again.returncode == 0 and "estimate_poses" in again.stdout + again.stderr, again.stderr[-3000:]
    assert {k: v for k, v in _result_hashes(work).items() if k.endswith("poses.parquet")} == {
        k: v for k, v in clean.items() if k.endswith("poses.parquet")}



def test_a_second_snakemake_on_a_running_directory_is_refused_and_the_first_goes_on(tmp_path):
    """Two runs on one results folder would write the same files: the second is refused at once
    (Snakemake's lock on the outputs), naming the lock, and the first is not disturbed."""
    import os
    import signal
    import time

    first = subprocess.Popen(command(tmp_path), stdout=subprocess.DEVNULL,  # the whole ci run: minutes
                             stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + timeout_after(60.0)
        while not list((tmp_path / ".snakemake/locks").glob("*.lock")):
            assert first.poll() is None and time.monotonic() < deadline, "the first run never took its lock"
            time.sleep(0.05)
        second = snakemake(tmp_path, "results/drives/ci_a", timeout=timeout_after(60.0),
                           basis="60 s for a run to start and meet the lock")
        # refused either way, touching none of the first's files: at the lock, or, on a loaded
        # machine where the first is already writing what the second needs, as incomplete files
        # (Snakemake checks those before it takes the lock)
        said = second.stdout + second.stderr
        assert second.returncode != 0 and ("Directory cannot be locked" in said or "Incomplete files:" in said), said[-2000:]
        assert first.poll() is None  # still running
    finally:
        os.killpg(first.pid, signal.SIGTERM)
        first.wait(timeout=300)

# of ci_a, what its city's map reaches: its map view and all that reads it (quality, reprojection,
# labels and what reads them), and its frame browser; not its drive, detections, poses or inputs
# (the label figures, of ci_a's labels, rerun too; they are no job of one sequence)
REACHED_BY_THE_CITY_MAP = {"sequence_map", "map_quality", "reproject", "render_labels", "label_quality",
                           "export_labels", "label_breakdown", "frame_browser"}


def _edit_ci_b(run, tmp_path, scope: str):
    edited = yaml.safe_load((REPO / "config" / "ci.yaml").read_text())
    edited["sequences"]["ci_b"]["speed_mps"] = 11
    edited["mapping"]["scope"] = scope
    path = tmp_path / "edited.yaml"
    path.write_text(yaml.safe_dump(edited, sort_keys=True))  # every key reordered too: that reruns nothing
    result = snakemake(run, "--dry-run", config=path)
    assert result.returncode == 0, result.stderr[-3000:]
    jobs = re.split(r"\n(?=(?:local)?rule \w+:)", result.stdout + result.stderr)
    of_a = {re.match(r"(?:local)?rule (\w+):", job).group(1) for job in jobs if "seq=ci_a" in job}
    return planned_jobs(result.stdout + result.stderr), of_a, validate_config(edited)


def test_an_edit_to_one_sequence_reaches_every_sequence_of_its_city_through_the_city_map(run, tmp_path):
    jobs, of_a, config = _edit_ci_b(run, tmp_path, "city")
    assert of_a == REACHED_BY_THE_CITY_MAP
    # ci_b's chain, the city map, ci_a's part of what reads it, and the steps over every sequence
    expected = expected_jobs(config, sequences=1, cities=0, label_figures=1)  # the city map: all its views
    V, E = len(config["labels"]["variants"]), len(config["labels"]["export"])
    B = len(config["evaluation"]["breakdown_variants"])
    for rule, n in {"map_quality": 1, "reproject": 1, "render_labels": V, "label_quality": V, "export_labels": E,
                    "label_breakdown": B}.items():
        expected[rule] += n  # ci_a's readers of its map view
    assert jobs == {rule: n for rule, n in expected.items() if n}


def test_an_edit_to_one_sequence_reruns_its_chain_and_the_global_steps_only_per_sequence(run, tmp_path):
    """mapping.scope sequence: ci_b's own map; the run's city-scope outputs count as stale, so only
    the DAG's shape is compared: ci_b's chain and the global steps, of ci_a its map and its readers."""
    jobs, of_a, config = _edit_ci_b(run, tmp_path, "sequence")
    assert "fit_city_map" not in jobs and "sequence_map" not in jobs and jobs["fit_map"] == 2
    assert of_a == {"fit_map"} | REACHED_BY_THE_CITY_MAP - {"sequence_map"}


def _readme_command(pattern: str) -> str:
    """The one command of the README's shell blocks that matches ``pattern``."""
    blocks = re.findall(r"```sh\n(.*?)```", (REPO / "README.md").read_text(), re.S)
    lines = [line.split("#")[0].strip() for block in blocks for line in block.splitlines()]
    found = [line for line in lines if re.fullmatch(pattern, line)]
    assert len(found) == 1, f"README: expected one command matching {pattern!r}, found {found}"
    return found[0]


@pytest.mark.parametrize("pattern, config", [(r"\.venv/bin/snakemake --cores 2", "config.yaml"),
                                             (r"\.venv/bin/snakemake --cores 2 --configfile config/ci.yaml", "ci.yaml")])
def test_the_readme_commands_run_their_config_alone(pattern, config):
    """From the checkout root, exactly as the README writes them (planned as a dry run of the
    whole DAG): the default config alone, and another config alone, not merged onto it."""
    command = shlex.split(_readme_command(pattern))
    if not (REPO / command[0]).exists():
        command[0] = str(SNAKEMAKE)
    result = subprocess.run([*command, "--dry-run", "--forceall"], cwd=REPO, capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    assert planned_jobs(result.stdout + result.stderr) == expected_jobs(load_config(REPO / "config" / config))


def test_a_drive_that_fails_its_check_gets_no_detections_or_poses(tmp_path):
    """check_drive gates its drive: a drive whose drive.yaml names another sequence than the
    config's fails the check, and neither detect nor estimate_poses runs on it."""
    work = tmp_path / "work"
    assert snakemake(work, "results/drives/ci_a").returncode == 0
    meta = work / "results" / "drives" / "ci_a" / "drive.yaml"
    meta.write_text(meta.read_text().replace("sequence: ci_a", "sequence: renamed"))
    result = snakemake(work, "--keep-going", "results/ci_a/poses.parquet", "results/ci_a/detections.parquet")
    assert result.returncode != 0
    log = (work / "results" / "logs" / "check_drive" / "ci_a.log").read_text()
    assert "drive.yaml: field 'sequence': expected 'ci_a', the name the config gives this drive, found 'renamed'" in log
    assert not (work / "results" / "ci_a").exists() or not any((work / "results" / "ci_a").iterdir())
    assert not (work / "results" / "logs" / "detect").exists() and not (work / "results" / "logs" / "estimate_poses").exists()


def test_a_snakemake_call_past_its_timeout_fails_saying_why(tmp_path):
    """A run past its limit fails its test with what took how long and how to allow more."""
    with pytest.raises(pytest.fail.Exception, match=rf"snakemake --dry-run in .* took longer than 0 s "
                                                    rf"\({FACTOR:g} x the ci run's test\); set XDMAP_TEST_TIMEOUT_FACTOR"):
        snakemake(tmp_path, "--dry-run", timeout=0.01, basis="the ci run's test")


def test_config_typo_stops_the_workflow_before_any_job(tmp_path):
    bad = yaml.safe_load((REPO / "config" / "ci.yaml").read_text())
    bad["sensors"]["camera"]["widht"] = 100
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(bad))
    result = snakemake(tmp_path / "work", config=path)
    assert result.returncode != 0
    assert "sensors.camera.widht: unknown key" in result.stdout + result.stderr
    assert not (tmp_path / "work" / "results").exists()


def test_a_yte_template_config_is_refused_before_any_job(tmp_path):
    """Snakemake evaluates a template's ?-expressions as it loads the file (the marker shows the code
    ran, which no check can prevent); the workflow then refuses the file by name and runs no job."""
    config = yaml.safe_load((REPO / "config" / "ci.yaml").read_text())
    marker = tmp_path / "ran"
    text = "__use_yte__: true\n" + yaml.safe_dump(config, sort_keys=False).replace(
        f"seed: {config['seed']}", f"seed: ?__import__('os').system('touch {marker}') + {config['seed']}", 1)
    path = tmp_path / "template.yaml"
    path.write_text(text)
    result = snakemake(tmp_path / "work", config=path)
    assert result.returncode != 0 and marker.exists()
    assert f"{path}: field '__use_yte__': expected a plain YAML config" in result.stdout + result.stderr
    assert not (tmp_path / "work" / "results").exists()


# ------------------------------------------------------------------------------------------ models

def test_models_record_their_training(run):
    for task, variant, k in targets.training_runs(CI):
        folder = run / "results" / "models" / task / variant / f"seed{k}"
        cfg = yaml.safe_load((folder / "train_config.yaml").read_text())
        section = CI["training"][task]
        assert (cfg["task"], cfg["variant"], cfg["seed_index"]) == (task, variant, k)
        assert cfg["train"]["steps"] == section["steps"] and cfg["model"] == section["model"]
        assert cfg["device"] == "cpu" and cfg["training_frames"] > 0
        curve = pd.read_csv(folder / "loss.csv")
        assert curve["step"].tolist() == list(range(1, section["steps"] + 1)) and np.isfinite(curve["loss"]).all()
        norm = yaml.safe_load((folder / "normalisation.yaml").read_text())
        assert norm["channels"] == ["range", "x", "y", "z", "intensity"] and min(norm["std"]) > 0
    # fixed steps across rates: the 2 Hz variant trains on fewer distinct frames, as many steps
    f10 = yaml.safe_load((run / "results/models/semantic2d/xdmap_r50_f10_mc/seed0/train_config.yaml").read_text())
    f2 = yaml.safe_load((run / "results/models/semantic2d/xdmap_r50_f2_mc/seed0/train_config.yaml").read_text())
    assert f2["training_frames"] < f10["training_frames"] and f2["train"]["steps"] == f10["train"]["steps"]
    # seeds differ, variants of one seed start alike (common random numbers)
    a = yaml.safe_load((run / "results/models/semantic3d/b2_r50_f10_mc/seed0/train_config.yaml").read_text())
    b = yaml.safe_load((run / "results/models/semantic3d/b2_r50_f10_mc/seed1/train_config.yaml").read_text())
    c = yaml.safe_load((run / "results/models/semantic3d/xdmap_r50_f10_mc/seed0/train_config.yaml").read_text())
    assert a["seed"] != b["seed"] and a["seed"] == c["seed"]


def test_tables_2_and_3_hold_the_papers_rows_with_ours_and_the_papers_values(run):
    from xdmap.learn.experiments import paper_table

    for name, paper_name, metrics in (("table2", "table2_2d", ("IoU_Po", "IoU_TL", "IoU_TS", "mIoU", "SQ_th", "RQ_th",
                                                                    "PQ_th")),
                                      ("table3", "table3_3d", ("IoU_Po", "IoU_TL", "IoU_TS", "mIoU"))):
        paper = paper_table(paper_name)
        for suffix in ("", "_protocol"):
            table = pd.read_csv(run / "results" / "tables" / f"{name}{suffix}.csv")
            assert len(table) == len(paper)
            assert table[["method", "range_m", "rate_hz", "motion_comp"]].equals(
                paper[["method", "range_m", "rate_hz", "motion_comp"]])
            for m in metrics:
                assert table[f"paper_{m}"].tolist() == paper[m].tolist()
                defined = table[m].dropna()  # NaN only where a class is absent from both sides (or no TP, for SQ)
                assert ((defined >= 0) & (defined <= 100)).all(), (name, suffix, m)
            assert table["mIoU"].notna().all() and (name == "table3" or table["PQ_th"].notna().all())
            assert set(table["seeds"]) <= {1, 2}
            assert (run / "results" / "tables" / f"{name}{suffix}.tex").read_text().count(r"\\") == len(paper) + 1
        # a table's value is the seed mean of its metrics file
        row = table[table["variant"] == "xdmap_r50_f10_mc"].iloc[0]
        task = "semantic3d" if name == "table3" else "semantic2d"
        m, ref = checkpoint.load_model_metrics(run / "results" / "metrics" / task / "xdmap_r50_f10_mc.json")
        assert ref == "xdmap_r50_f10_mc"
        assert row["mIoU"] == pytest.approx(m.summary["protocol"]["mIoU"]["mean"], abs=1e-9)
        assert len(m.summary["truth"]["mIoU"]["seeds"]) == 2
    claims = pd.read_csv(run / "results" / "tables" / "claims.csv")
    assert set(claims["verdict"]) <= {"reproduced", "refuted", "inconclusive", "not measurable"}
    # a claim is not measurable exactly when one of its models predicts nothing of a class the
    # test frames hold (or all its terms score 0); the toy models of ci often do
    from xdmap.learn.experiments import METRICS, claims_list, silent_classes
    from xdmap.metrics.scores import scores

    for claim, row in zip(claims_list(), claims.itertuples()):
        metric = METRICS[claim.metric][1]
        per = [checkpoint.load_model_metrics(run / "results" / "metrics" / t / f"{v}.json")[0].counts["truth"]
               for _, t, v in claim.terms]
        silent = any(silent_classes(c, metric) for counts in per for c in counts)
        zero = all(not scores(c)[metric] > 0 for counts in per for c in counts)
        assert (row.verdict == "not measurable") == (silent or zero), (row.claim, row.metric, row.why)
        if silent:
            assert " predicts no " in row.why
    assert set(claims["metric"]) == {"2D mIoU", "PQ_th", "3D mIoU"} and len(claims) == 26
    much = claims[claims["claim"].str.startswith("XD-MAP >>")]
    assert much["paper_delta"].round(1).tolist() == [19.5, 19.5, 32.3]


def test_a_metric_recomputed_from_the_saved_predictions(run):
    """2D from the COCO panoptic PNGs and 3D from the SemanticKITTI .label files, against the truth,
    as the metrics files score them."""
    from xdmap.learn import predictions
    from xdmap.metrics.semantic import ConfusionMatrix
    from xdmap.motion import scan_at_reference
    from xdmap.render.range_image import project_points

    for task in ("semantic2d", "semantic3d"):
        m, _ = checkpoint.load_model_metrics(run / "results" / "metrics" / task / "xdmap_r50_f10_mc.json")
        cm = ConfusionMatrix()
        for seq in ("ci_a", "ci_b"):
            folder = run / "results" / "predictions" / task / "xdmap_r50_f10_mc" / "seed0" / seq
            split = artifacts.SPLIT.load(run / "results" / seq / "split.parquet")
            evaluated = split.loc[split["evaluate"], "frame"].tolist()
            if not evaluated:
                assert not folder.exists()
                continue
            raw = RawDrive.open(run / "results" / "drives" / seq)
            track = load_poses(run / "results" / seq / "poses.parquet").track
            preds = predictions.read_2d(folder) if task == "semantic2d" else predictions.read_3d(folder)
            assert sorted(preds) == evaluated
            for frame, pred in preds.items():
                truth = raw.truth_points(frame)["semantic"]
                if task == "semantic2d":
                    proj = project_points(scan_at_reference(raw, frame, track, True), raw.meta.lidar)
                    cm.accumulate(pred[0][proj.valid], truth[proj.index[proj.valid]])
                else:
                    cm.accumulate(pred, truth)
        assert 100 * cm.miou() == pytest.approx(m.summary["truth"]["mIoU"]["seeds"][0], abs=1e-9)


def test_predictions_equal_to_the_reference_score_100(run):
    from xdmap.learn.jobs import load_sequences
    from xdmap.learn.run import evaluate_models
    from xdmap.metrics.scores import scores
    from xdmap.motion import scan_at_reference
    from xdmap.render.range_image import project_points

    paths = targets.evaluation_inputs(CI, "panoptic2d", "xdmap_r50_f10_mc")
    seqs = load_sequences(*([run / p for p in paths[k]] for k in ("inputs", "labels", "splits", "drives", "poses")))

    class Oracle:
        """Predicts the truth (or the reference labels) of the scan it is given, found by its channels."""

        def __init__(self, use_truth: bool):
            self.use_truth = use_truth

        def predict(self, channels, valid, inference=None, diagnostics=None):  # RangeModel.predict's signature
            for s in seqs:
                for k, f in enumerate(s.inputs.frames):
                    if np.array_equal(s.inputs.channels[k].astype(np.float32), channels):
                        proj = project_points(scan_at_reference(s.drive, int(f), s.track, True), s.drive.meta.lidar)
                        if self.use_truth:
                            t = s.drive.truth_points(int(f))
                            sem, inst = t["semantic"], t["instance"]
                        else:
                            sem, inst = s.labels.points(s.labels.index(int(f)))
                        return (np.where(proj.valid, sem[proj.index], 0).astype(np.uint8),
                                np.where(proj.valid, inst[proj.index], 0).astype(np.int32))
            raise AssertionError("unknown frame")

    for use_truth, ref in ((True, "truth"), (False, "protocol")):
        counts, _ = evaluate_models("panoptic2d", True, [Oracle(use_truth)], seqs)
        s = scores(counts[ref][0])
        assert s["mIoU"] == 100 and s["PQ_th"] == 100 and s["SQ_th"] == 100, (ref, s)
        assert len(counts[ref][0].frames) == sum(int(x.split["evaluate"].sum()) for x in seqs)


def test_the_learning_curves_reuse_the_main_models_and_score_each_budget(run, tmp_path):
    """snakemake learning_curves on a copy of the ci run: it trains only the budgets other than 1
    (budget 1 is the main run's seed-0 model), and the table holds each point's steps and its
    score, budget 1's equal to the main run's seed 0."""
    import shutil

    from xdmap.metrics.scores import scores
    from xdmap.studies.learning_curves import LearningCurves

    work = tmp_path / "work"
    shutil.copytree(run, work, symlinks=True)
    curves = LearningCurves.from_config(CI)
    plan = snakemake(work, "--dry-run", "learning_curves")
    assert plan.returncode == 0, plan.stderr[-3000:]
    assert planned_jobs(plan.stdout + plan.stderr) == {
        "learning_curve_train": len(curves.trained()), "learning_curve_evaluate": len(curves.metrics()),
        "learning_curves": 1}
    result = snakemake(work, "learning_curves")
    assert result.returncode == 0, result.stderr[-4000:]
    table = pd.read_csv(work / "results/tables/learning_curves.csv")
    section = CI["training"]["semantic2d"]
    assert len(table) == len(curves.tasks) * len(curves.variants) * len(curves.budgets) == 4
    assert sorted(zip(table["variant"], table["budget"], table["steps"])) == sorted(
        (v, b, int(round(section["steps"] * b))) for v in curves.variants for b in (0.5, 1.0))
    assert (table["metric"] == "mIoU").all() and table["score"].between(0, 100).all()
    for variant in curves.variants:
        main, _ = checkpoint.load_model_metrics(work / f"results/metrics/semantic2d/{variant}.json")
        x1 = table[(table["variant"] == variant) & (table["budget"] == 1.0)]["score"].item()
        assert x1 == pytest.approx(scores(main.counts["truth"][0])["mIoU"], abs=0.051)  # the table's 1 decimal
    ordering = pd.read_csv(work / "results/tables/learning_curves_ordering.csv")
    assert ordering["budget"].tolist() == [0.5, 1.0] and set(ordering.columns) >= {"holds", *curves.variants}
    image = io.load_png(work / "results/figures/learning_curves.png")
    assert image.shape[0] > 200 and len(np.unique(image.reshape(-1, image.shape[-1]), axis=0)) > 20  # drawn
    assert not (work / "results/studies/learning_curves/predictions").exists()  # temporary


def test_the_recipe_probe_trains_without_the_holdout_and_scores_its_training_frames(run):
    from xdmap.learn.probe import run_probe

    out = run_probe(run / "results", "semantic2d", "xdmap_r50_f10_mc", "ci_b", [("steps", 3)], every=4)
    split = artifacts.load_tables(artifacts.SPLIT, [run / "results/ci_a/split.parquet"])["ci_a"]
    labels_a = load_labels(run / "results/labels/xdmap_r50_f10_mc/ci_a/labels.npz")
    trained = sorted(set(split.loc[split["split"] == "train", "frame"]) & set(labels_a.frames.tolist()))
    assert out["steps"] == 3 and out["frames_trained"] == len(trained)  # ci_a's training frames alone
    assert out["frames_scored"] > 0 and 0 <= out["mIoU"] <= 100 and out["set"] == {"steps": 3}


def test_training_is_deterministic(run, tmp_path):
    """Training one model again from the run's inputs gives the run's weights exactly."""
    import torch

    from xdmap.learn.jobs import train_job

    task, variant = "semantic3d", "xdmap_r50_f10_mc"
    paths = {k: [run / p for p in v] for k, v in targets.training_inputs(CI, variant).items()}
    out = {name: str(tmp_path / f"m.{name}") for name in ("model", "normalisation", "config", "curve_csv")}
    out["curve_png"] = str(tmp_path / "loss.png")
    train_job(task, variant, 0, training=CI["training"], master_seed=CI["seed"], inputs=paths["inputs"],
              labels=paths["labels"], splits=paths["splits"], drives=paths["drives"], poses=paths["poses"], out=out)
    again = torch.load(out["model"], weights_only=False)["state_dict"]
    saved = torch.load(run / "results/models" / task / variant / "seed0/model.pt", weights_only=False)["state_dict"]
    assert again.keys() == saved.keys() and all(torch.equal(again[k], saved[k]) for k in saved)



def test_a_batch_larger_than_the_training_set_draws_with_replacement_and_says_so(run, tmp_path, caplog):
    """Batches draw frames with replacement, so a batch larger than the training set is valid: the
    run trains, and the log says that every batch repeats frames."""
    import copy
    import logging

    from xdmap.learn.jobs import train_job

    task, variant = "semantic2d", "xdmap_r50_f10_mc"
    training = copy.deepcopy(CI["training"])
    training[task].update(steps=1, batch_size=150)
    paths = {k: [run / p for p in v] for k, v in targets.training_inputs(CI, variant).items()}
    out = {name: str(tmp_path / f"m.{name}") for name in ("model", "normalisation", "config", "curve_csv")}
    out["curve_png"] = str(tmp_path / "loss.png")
    with caplog.at_level(logging.WARNING):
        train_job(task, variant, 0, training=training, master_seed=CI["seed"], inputs=paths["inputs"],
                  labels=paths["labels"], splits=paths["splits"], drives=paths["drives"], poses=paths["poses"], out=out)
    record = yaml.safe_load(Path(out["config"]).read_text())
    assert record["train"]["batch_size"] == 150 and record["training_frames"] < 150
    assert (f"batch 150 is larger than the {record['training_frames']} training frames: batches draw frames with "
            "replacement") in caplog.text

# ------------------------------------------------------------------------------ the frame browser

def test_the_frame_browser_of_the_ci_run_works_in_a_real_browser_offline(run):
    check_browser(run, "ci_b")


def check_browser(run: Path, seq: str) -> None:
    """Debian's chromium, headless, with the network off (offline, and any request that is not a
    file of the page refused): the page opens with no console error; switching off a layer and
    moving a frame change the DOM and screenshot pixels that must change; hovering reads a pixel."""
    import json

    import cv2
    from playwright.sync_api import sync_playwright

    from tests.browser_support import chromium

    folder = run / "results" / "browser" / seq
    index = json.loads((folder / "index.js").read_text().split("=", 1)[1].rstrip().rstrip(";"))
    split = artifacts.SPLIT.load(run / "results" / seq / "split.parquet")
    evaluated = set(split.loc[split["evaluate"], "frame"].astype(int))
    shown = [f["frame"] for f in index["frames"]]
    assert evaluated <= set(shown) and len(shown) == len(evaluated | set(shown))
    assert index["layers"] == ["range", "intensity", "truth", "xdmap", "b1", "b2", "prediction", "camera"]
    size = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
    first = index["frames"][0]["frame"]
    tile = io.load_png(folder / "tiles" / f"{first:06d}" / "xdmap.png")
    rows, cols = np.nonzero(tile[..., 3] == 255)  # pixels the XD-MAP labels give an object class
    assert len(rows) > 0
    H, W = index["shape"]
    blocked, errors = [], []

    def shot(page) -> np.ndarray:
        return cv2.imdecode(np.frombuffer(page.screenshot(), np.uint8), cv2.IMREAD_COLOR)

    def shown_after(page, count: int) -> None:
        page.wait_for_function(f"Number(document.body.dataset.shown || 0) > {count}", timeout=20000)

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium(), args=["--no-sandbox"])
        context = browser.new_context(viewport={"width": 1400, "height": 1000}, offline=True)
        context.route("**/*", lambda route: route.continue_() if route.request.url.startswith("file://")
                      else (blocked.append(route.request.url), route.abort()))
        page = context.new_page()
        page.on("console", lambda message: errors.append(message.text) if message.type == "error" else None)
        page.on("pageerror", lambda error: errors.append(str(error)))
        page.goto((folder / "index.html").as_uri())
        shown_after(page, 0)
        assert page.get_attribute("body", "data-frame") == str(first)
        assert page.get_attribute("#slider", "max") == str(len(shown) - 1)
        box = page.locator("#stack").bounding_box()
        x = box["x"] + (cols[0] + 0.5) / W * box["width"]
        y = box["y"] + (rows[0] + 0.5) / H * box["height"]
        before = shot(page)
        page.uncheck("#layer-xdmap")
        shown_after(page, 1)
        without = shot(page)
        assert page.locator("#tile-xdmap").get_attribute("class") == "hidden"
        assert not np.array_equal(before[int(y), int(x)], without[int(y), int(x)])  # the label's colour went
        page.check("#layer-xdmap")
        shown_after(page, 2)
        page.mouse.move(x, y)
        hover = page.text_content("#hover")
        assert "range" in hover and "XD-MAP" in hover and "truth" in hover
        page.keyboard.press("ArrowRight")
        shown_after(page, 3)
        assert page.get_attribute("body", "data-frame") == str(shown[1])
        next_ms = float(page.get_attribute("body", "data-switch-ms"))
        assert page.locator("#tile-range").get_attribute("src").endswith(f"{shown[1]:06d}/range.png")
        assert not np.array_equal(shot(page), before)  # the range image and the bird's-eye view moved on
        page.keyboard.press("ArrowLeft")
        shown_after(page, 4)
        assert page.get_attribute("body", "data-frame") == str(first)
        back_ms = float(page.get_attribute("body", "data-switch-ms"))
        browser.close()
    assert errors == [] and blocked == []
    print(f"frame browser {seq}: {len(shown)} frames, {size / 1e6:.1f} MB; next frame shown in {next_ms:.0f} ms, "
          f"back in {back_ms:.0f} ms")


def test_the_report_links_every_sequences_frame_browser(run, tmp_path):
    """snakemake --report report.zip (a report that holds folders is a zip): each browser's page
    is in it, and the report's page links it."""
    import zipfile

    report = tmp_path / "report.zip"
    result = snakemake(run, "--report", str(report))
    assert result.returncode == 0, result.stderr[-3000:]
    with zipfile.ZipFile(report) as zf:
        names = zf.namelist()
        html = zf.read("report/report.html").decode()
    pages = sorted(n for n in names if n.endswith("/index.html") and "/data/raw/" in n)
    assert len(pages) == len(CI["sequences"])
    for page in pages:
        folder = page.rsplit("/", 1)[0]
        assert any(n.startswith(folder + "/tiles/") for n in names) and folder + "/index.js" in names
        assert page.removeprefix("report/") in html
