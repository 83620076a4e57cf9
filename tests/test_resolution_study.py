"""The LiDAR resolution study (xdmap.studies): lidar names and the study's config checks, the
summary and the table from hand-made inputs with known answers, its figure, the jobs
`snakemake -n resolution_study` plans on the ci config, and the study run there for real at
two tiny resolutions, checked by value."""

from __future__ import annotations

import copy

import numpy as np
import pandas as pd
import pytest

from tests.conftest import REPO
from tests.workflow_support import planned_jobs, snakemake, timeout_after
from xdmap import artifacts, labels
from xdmap import workflow as targets
from xdmap.config import ConfigError, validate_config
from xdmap.drive import RawDrive
from xdmap.metrics.panoptic import PanopticQuality
from xdmap.metrics.semantic import ConfusionMatrix
from xdmap.render.quality import quality_row
from xdmap.studies.resolution import TIMED_STEPS, TIMING, Lidar, ResolutionStudy, sensors_at, split_inputs
from xdmap.studies.resolution_table import (QUALITY, default_training, study_figure, study_tables, summarise)
from xdmap.render.labelset import load_labels
from xdmap.render.quality import CONFUSIONS, LabelQuality, load_label_quality
from xdmap.variants import TASKS

CLASSES = [labels.class_name(c) for c in labels.OBJECT_CLASSES]


# ------------------------------------------------------------------------------ names and config

def test_lidar_names_parse_into_rows_and_columns():
    assert Lidar.parse("128x1812") == Lidar(128, 1812)
    assert Lidar(64, 1024).name == "64x1024"


@pytest.mark.parametrize("name, message", [("128X1812", "expected ROWSxCOLUMNS"), ("128x", "expected ROWSxCOLUMNS"),
                                           ("032x1024", "written as 32x1024"), ("1x1024", "rows 1 outside [2, 256]"),
                                           ("32x8", "columns 8 outside [16, 8192]")])
def test_a_bad_lidar_name_is_an_error_naming_the_key_and_the_name(name, message):
    with pytest.raises(ConfigError, match="studies.resolution.lidars") as err:
        Lidar.parse(name)
    assert f"'{name}'" in str(err.value) and message in str(err.value)


def test_the_schema_rejects_a_lidar_name_that_is_not_rows_x_columns(ci_config):
    bad = copy.deepcopy(ci_config)
    bad["studies"]["resolution"]["lidars"] = ["16x256", "16by256"]
    with pytest.raises(ConfigError, match=r"studies\.resolution\.lidars\.1: '16by256' does not match"):
        validate_config(bad)


def test_the_study_of_the_ci_config(ci_config):
    study = ResolutionStudy.from_config(ci_config)
    assert study.sequence == "ci_a" and study.names == ["16x256", "32x512"]
    assert study.baseline == Lidar(16, 256) and study.variant == "xdmap_r50_f10_mc"


def _edited(config: dict, **resolution) -> dict:
    out = copy.deepcopy(config)
    out["studies"]["resolution"].update(resolution)
    return out


@pytest.mark.parametrize("edit, message", [
    ({"sequence": "ci_z"}, "studies.resolution.sequence: unknown sequence 'ci_z' (expected one of: ci_a, ci_b)"),
    ({"variant": "xdmap_r30_f2_mc"}, "studies.resolution.variant: 'xdmap_r30_f2_mc' not in labels.variants"),
    ({"lidars": ["32x512"]}, "expected the run's own sensor 16x256 (sensors.lidar) among ['32x512']"),
])
def test_the_study_checks_its_references_into_the_config(ci_config, edit, message):
    with pytest.raises(ConfigError) as err:
        ResolutionStudy.from_config(_edited(ci_config, **edit), source="ci.yaml")
    assert str(err.value).startswith("ci.yaml: ") and message in str(err.value)


def test_a_sensor_with_explicit_elevations_cannot_change_its_rows(ci_config):
    config = copy.deepcopy(ci_config)
    config["sensors"]["lidar"]["elevations_deg"] = [10.0, 0.0, -10.0]
    with pytest.raises(ConfigError, match="sensors.lidar.elevations_deg is set"):
        ResolutionStudy.from_config(config)


def test_the_default_and_paper_configs_hold_a_valid_study():
    from xdmap.config import load_config

    default = ResolutionStudy.from_config(load_config(REPO / "config" / "config.yaml"))
    assert default.names == ["32x1024", "64x1024", "128x1812"] and default.baseline == Lidar(32, 1024)
    paper = load_config(REPO / "config" / "paper.yaml")
    assert ResolutionStudy.from_config(paper).baseline == Lidar(128, 1812)
    # the paper's 3D steps come from epochs: the table then reads every sequence's split
    assert split_inputs(paper) == [f"results/{s}/split.parquet" for s in paper["sequences"]]


def test_sensors_at_replaces_rows_and_columns_only(ci_config):
    sensors = ci_config["sensors"]
    out = sensors_at(sensors, Lidar(64, 1024))
    assert out["lidar"]["rows"] == 64 and out["lidar"]["columns"] == 1024
    assert sensors["lidar"]["rows"] == 16  # the config is not touched
    rest = {k: v for k, v in out["lidar"].items() if k not in ("rows", "columns")}
    assert rest == {k: v for k, v in sensors["lidar"].items() if k not in ("rows", "columns")}
    assert {k: v for k, v in out.items() if k != "lidar"} == {k: v for k, v in sensors.items() if k != "lidar"}


def test_the_study_is_not_part_of_the_default_targets(ci_config):
    assert not [t for t in targets.final_targets(ci_config) if "resolution" in t]


# ------------------------------------------------------------------------------ training cost

def test_default_training_counts_the_models_and_steps_of_the_run(ci_config):
    training = ci_config["training"]
    runs = default_training(training, {})
    models = {task: sum(1 for t, _, _ in targets.training_runs(ci_config) if t == task) for task in TASKS}
    assert runs == {task: (models[task], training[task]["steps"]) for task in TASKS}


def test_default_training_takes_epochs_over_every_sequence_training_frames(ci_config):
    training = copy.deepcopy(ci_config["training"])
    training["semantic3d"].update(epochs=2, batch_size=3)
    splits = {"a": pd.DataFrame({"split": ["train"] * 7 + ["test"] * 2}), "b": pd.DataFrame({"split": ["train"] * 4})}
    assert default_training(training, splits)["semantic3d"][1] == 8  # ceil(2 epochs x 11 frames / 3)
    with pytest.raises(ValueError, match="training.semantic3d.epochs is set"):
        default_training(training, {})


# ------------------------------------------------------------------------------ summary and table

def _quality(pred: list[int], ref: list[int]) -> LabelQuality:
    return LabelQuality({name: ConfusionMatrix().accumulate(np.array(pred), np.array(ref)) for name in CONFUSIONS},
                        PanopticQuality())


def _map_counts() -> pd.DataFrame:
    rows = [{"sequence": "s", "class": c, "frame": frame, "truth": 4, "elements": 5, "matched": 3, "matched_any": 4}
            for c in CLASSES for frame in ("local", "global")]
    return artifacts.MAP_COUNTS.conform(pd.DataFrame(rows))


def _distance() -> pd.DataFrame:
    # bin 0 (0-10 m), 2D: 3 pole pixels right, 1 pole pixel labelled background, 2 background pixels labelled pole
    rows = [("2d", 0, 1, 1, 3), ("2d", 0, 1, 0, 1), ("2d", 0, 0, 1, 2), ("3d", 1, 3, 3, 5)]
    return artifacts.LABEL_DISTANCE.conform(pd.DataFrame(
        [{"variant": "xdmap_r50_f10_mc", "sequence": "s", "kind": k, "bin": b, "bin_m": 10.0, "ref": r, "pred": p,
          "count": n} for k, b, r, p, n in rows]))


TIMES = {"simulation": {"frames": 10, "seconds": 2.0, "cpu_seconds": 1.0},
         "lidar_scan": {"frames": 2, "seconds": 0.1, "cpu_seconds": 0.08},
         "map_fit": {"frames": 10, "seconds": 12.0, "cpu_seconds": 6.0},
         "rendering": {"frames": 8, "seconds": 0.4, "cpu_seconds": 0.2}}


def _costs(s2d: float, sp2d: float, s3d: float) -> dict:
    return {task: {"seconds_per_step": s, "peak_rss_mb": 1000.0 + s} for task, s in
            (("semantic2d", s2d), ("panoptic2d", sp2d), ("semantic3d", s3d))}


def test_summarise_holds_label_and_map_quality_by_value():
    # pole: TP 1, FP 1 (background labelled pole), FN 1 -> IoU 1/3
    q = _quality([1, 1, 0, 0, 3], [1, 0, 1, 0, 3])
    record = summarise(Lidar(16, 256), (16, 256), "xdmap_r50_f10_mc", "s", q, _map_counts(),
                       artifacts.MAP_ERRORS.empty(), _distance(), TIMES, _costs(1, 1, 1))
    assert record["rows"] == 16 and record["columns"] == 256
    assert record["quality"]["iou2d_pole"] == pytest.approx(100 / 3)
    assert record["quality"]["iou3d_traffic_sign"] == pytest.approx(100.0)
    assert np.isnan(record["quality"]["iou2d_traffic_light"])  # absent from both sides: NaN, not 0
    assert record["quality"]["miou2d"] == pytest.approx((100 / 3 + 100) / 2)
    assert record["map"]["pole"] == {"recall": 75.0, "precision": 80.0}
    distance = pd.DataFrame(record["distance"])
    pole = distance[(distance["kind"] == "2d") & (distance["class"] == "pole") & (distance["from_m"] == 0.0)].iloc[0]
    assert pole["iou"] == pytest.approx(50.0) and pole["recall"] == pytest.approx(75.0) and pole["truth"] == 4
    sign = distance[(distance["kind"] == "3d") & (distance["class"] == "traffic_sign")].iloc[0]
    assert sign["from_m"] == 10.0 and sign["iou"] == pytest.approx(100.0)


def test_summarise_refuses_a_drive_of_another_resolution_or_a_missing_timing():
    q = _quality([0], [0])
    args = ("xdmap_r50_f10_mc", "s", q, _map_counts(), artifacts.MAP_ERRORS.empty(), _distance())
    with pytest.raises(ValueError, match="the drive's LiDAR is 32x512"):
        summarise(Lidar(16, 256), (32, 512), *args, TIMES, _costs(1, 1, 1))
    with pytest.raises(ValueError, match="timing of"):
        summarise(Lidar(16, 256), (16, 256), *args, {"simulation": TIMES["simulation"]}, _costs(1, 1, 1))


def _summary(rows: int, columns: int, offset: float, costs: dict) -> dict:
    quality = {}
    for k, m in enumerate(QUALITY):
        quality[f"miou{m}"] = offset + k
        quality.update({f"iou{m}_{c}": offset + 10 * k + j for j, c in enumerate(CLASSES)})
    distance = [{"kind": "2d", "from_m": 0.0, "class": c, "truth": 4, "iou": offset, "recall": 50.0,
                 "precision": 50.0} for c in CLASSES]
    return {"rows": rows, "columns": columns, "quality": quality,
            "map": {c: {"recall": offset + 1, "precision": offset + 2} for c in CLASSES},
            "timing": TIMES, "training": costs, "distance": distance}


def test_the_study_table_from_hand_made_summaries():
    summaries = {"32x512": _summary(32, 512, 60.0, _costs(2.0, 3.0, 4.0)),
                 "16x256": _summary(16, 256, 40.0, _costs(0.5, 1.0, 2.0))}
    runs = {"semantic2d": (2, 100), "panoptic2d": (1, 50), "semantic3d": (3, 10)}
    table, by_distance = study_tables(summaries, ["16x256", "32x512"], "16x256", runs)
    assert table["lidar"].tolist() == ["16x256", "32x512"]  # in the given order
    assert table["rows"].tolist() == [16, 32] and table["columns"].tolist() == [256, 512]
    fine = table.iloc[1]
    assert fine["miou2d_fov_undilated"] == 63.0 and fine["iou3d_traffic_sign"] == 60.0 + 50 + 2
    assert fine["map_recall_pole"] == 61.0 and fine["map_precision_traffic_sign"] == 62.0
    assert fine["sim_ms_per_frame"] == pytest.approx(200.0) and fine["scan_ms_per_frame"] == pytest.approx(50.0)
    assert fine["render_ms_per_frame"] == pytest.approx(50.0) and fine["map_fit_s"] == 12.0
    assert fine["sim_cpu_ms_per_frame"] == pytest.approx(100.0) and fine["scan_cpu_ms_per_frame"] == pytest.approx(40.0)
    assert fine["render_cpu_ms_per_frame"] == pytest.approx(25.0) and fine["map_fit_cpu_s"] == 6.0
    assert table["x_semantic2d"].tolist() == [1.0, 4.0] and table["x_semantic3d"].tolist() == [1.0, 2.0]
    assert fine["peak_mb_panoptic2d"] == 1003.0
    # 2 x 100 x 0.5 + 1 x 50 x 1.0 + 3 x 10 x 2.0 = 210 s; at 32x512: 400 + 150 + 120 = 670 s
    assert table["train_min"].tolist() == pytest.approx([210 / 60, 670 / 60])
    assert table["added_train_min"].tolist() == pytest.approx([0.0, 460 / 60])
    assert len(by_distance) == 6 and by_distance.columns[:3].tolist() == ["lidar", "rows", "columns"]
    assert by_distance.groupby("lidar")["iou"].first().to_dict() == {"16x256": 40.0, "32x512": 60.0}


def test_the_study_table_needs_a_summary_of_every_resolution_and_the_baseline():
    summaries = {"16x256": _summary(16, 256, 40.0, _costs(0.5, 1.0, 2.0))}
    runs = {task: (1, 1) for task in TASKS}
    with pytest.raises(ValueError, match="expected"):
        study_tables(summaries, ["16x256", "32x512"], "16x256", runs)
    with pytest.raises(ValueError, match="with the baseline 8x64"):
        study_tables(summaries, ["16x256"], "8x64", runs)


def test_the_figure_has_one_line_per_resolution_in_every_panel():
    summaries = {name: _summary(r, c, 40.0, _costs(1, 1, 1)) for name, r, c in (("16x256", 16, 256),
                                                                                  ("32x512", 32, 512))}
    _, by_distance = study_tables(summaries, ["16x256", "32x512"], "16x256", {task: (1, 1) for task in TASKS})
    fig = study_figure(by_distance, ["16x256", "32x512"])
    assert len(fig.axes) == 9
    assert all([line.get_label() for line in ax.get_lines()] == ["16x256", "32x512"] for ax in fig.axes)


# ------------------------------------------------------------------------------ the workflow

STUDY_JOBS = {"resolution_drive": 1, "resolution_map": 1, "resolution_map_quality": 1, "resolution_labels": 1,
              "resolution_label_quality": 1, "resolution_label_breakdown": 1, "resolution_training_cost": len(TASKS),
              "resolution_summary": 1}


@pytest.mark.integration
def test_a_dry_run_plans_the_study_per_resolution_and_the_main_steps_it_reads(tmp_path, ci_config):
    result = snakemake(tmp_path, "--dry-run", "resolution_study")
    assert result.returncode == 0, result.stderr[-3000:]
    n = len(ci_config["studies"]["resolution"]["lidars"])
    # the study's sequence only: its city, its main drive (the detector's camera) and its check,
    # detections, poses, split
    main = {"build_city": 1, "simulate_frames": ci_config["simulation"]["chunks"], "simulate_drive": 1,
            "check_drive": 1, "detect": 1,
            "odometry": ci_config["poses"]["chunks"], "estimate_poses": 1, "split": 1}
    expected = {**main, **{rule: k * n for rule, k in STUDY_JOBS.items()}, "resolution_table": 1,
                "resolution_study": 1}
    assert planned_jobs(result.stdout + result.stderr) == expected
    assert "seq=ci_b" not in result.stdout + result.stderr


@pytest.fixture(scope="module")
def study_run(ci_run, tmp_path_factory):
    """snakemake resolution_study on a copy of the session's ci run: the study's own jobs only."""
    import shutil

    workdir = tmp_path_factory.mktemp("resolution_study") / "work"
    shutil.copytree(ci_run.path, workdir, symlinks=True)
    result = snakemake(workdir, "resolution_study", timeout=timeout_after(ci_run.seconds),
                       basis=f"the session's ci run, {ci_run.seconds:.0f} s")
    assert result.returncode == 0, result.stderr[-4000:]
    planned = planned_jobs(result.stdout + result.stderr)
    assert set(planned) == set(STUDY_JOBS) | {"resolution_table", "resolution_study"}, planned  # nothing of the main run
    return workdir


@pytest.mark.integration
def test_the_study_writes_exactly_its_outputs(study_run, ci_config):
    study = ResolutionStudy.from_config(ci_config)
    root = study_run / "results/studies/resolution"
    found = {str(p.relative_to(root)) for p in root.rglob("*") if p.is_file() and "drives" not in p.parts}
    assert sorted(p.name for p in root.glob("*/drives/*")) == ["ci_a"] * len(study.names)
    per = {"ci_a/map.parquet", "ci_a/map_rejected.parquet", "ci_a/map_quality_counts.parquet",
           "ci_a/map_quality_errors.parquet", "timing/ci_a/simulation.json", "timing/ci_a/lidar_scan.json",
           "timing/ci_a/map_fit.json", f"timing/ci_a/rendering_{study.variant}.json"}
    per |= {f"labels/{study.variant}/ci_a/{name}" for name in
            ("labels.npz", "quality.json", "breakdown_distance.parquet", "breakdown_losses.parquet")}
    per |= {f"training/{task}/{study.variant}/ci_a.json" for task in TASKS} | {f"summary/{study.variant}/ci_a.json"}
    assert found == {f"{name}/{p}" for name in study.names for p in per}
    for path in study.outputs():
        assert (study_run / path).is_file(), path


@pytest.mark.integration
def test_the_study_drives_differ_in_the_lidar_only(study_run):
    main = RawDrive.open(study_run / "results/drives/ci_a")
    drives = {name: RawDrive.open(study_run / f"results/studies/resolution/{name}/drives/ci_a")
              for name in ("16x256", "32x512")}
    assert drives["16x256"].meta.lidar.shape == (16, 256) and drives["32x512"].meta.lidar.shape == (32, 512)
    # at the run's own resolution the study's drive is the main one, scan for scan
    for frame in (0, len(main.frames) - 1):
        np.testing.assert_array_equal(drives["16x256"].scan(frame).xyz, main.scan(frame).xyz)
    # at another resolution: the same frames, the same camera and the same true camera ids
    fine = drives["32x512"]
    assert fine.frames["t"].tolist() == main.frames["t"].tolist()
    assert fine.meta.camera.K.tolist() == main.meta.camera.K.tolist()
    frame = len(main.frames) // 2
    np.testing.assert_array_equal(fine.camera_ids(frame), main.camera_ids(frame))
    assert len(fine.scan(frame).xyz) > 3 * len(main.scan(frame).xyz)


@pytest.mark.integration
def test_the_study_table_holds_what_each_resolution_measured(study_run, ci_config):
    study = ResolutionStudy.from_config(ci_config)
    table = pd.read_csv(study_run / "results/tables/resolution_study.csv")
    assert table["lidar"].tolist() == study.names
    assert table[["rows", "columns"]].values.tolist() == [[16, 256], [32, 512]]
    res = study_run / "results/studies/resolution"
    for _, row in table.iterrows():
        keys, q = load_label_quality(res / row["lidar"] / f"labels/{study.variant}/ci_a/quality.json")
        expected = quality_row(keys["variant"], keys["sequence"], q)
        for m in QUALITY:
            assert row[f"miou{m}"] == pytest.approx(expected[f"miou{m}"], nan_ok=True)
        labelled = load_labels(res / row["lidar"] / f"labels/{study.variant}/ci_a/labels.npz")
        assert labelled.semantic.shape[1:] == (row["rows"], row["columns"])
        for step in TIMED_STEPS:
            suffix = f"_{study.variant}" if step == "rendering" else ""
            record = TIMING.load(res / row["lidar"] / f"timing/ci_a/{step}{suffix}.json", lidar=row["lidar"],
                                 step=step)
            assert record["frames"] > 0 and record["seconds"] > 0 and record["cpu_seconds"] > 0
        assert 0 < row["sim_ms_per_frame"] and 0 < row["scan_ms_per_frame"] < row["sim_ms_per_frame"]
        for task in TASKS:
            assert row[f"s_per_step_{task}"] > 0 and row[f"peak_mb_{task}"] > 0
    assert table["x_semantic2d"].iloc[0] == 1.0 and table["added_train_min"].iloc[0] == 0.0
    distance = pd.read_csv(study_run / "results/tables/resolution_by_distance.csv")
    assert set(distance["lidar"]) == set(study.names) and set(distance["kind"]) == {"2d", "2d_undilated", "3d"}
    # every truth point of an object class is in one distance bin: the 3D truth counts add up
    for name in study.names:
        labelled = load_labels(res / name / f"labels/{study.variant}/ci_a/labels.npz")
        drive = RawDrive.open(res / name / "drives/ci_a")
        truth = sum(int(np.isin(drive.truth_points(int(f))["semantic"], labels.OBJECT_CLASSES).sum())
                    for f in labelled.frames)
        assert distance[(distance["lidar"] == name) & (distance["kind"] == "3d")]["truth"].sum() == truth
