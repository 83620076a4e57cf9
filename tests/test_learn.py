"""Training data, augmentations, the training loop (resume after a kill), scores with bootstrap
intervals, and the tables and claims: known answers and properties."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from xdmap import labels
from xdmap.geometry.spherical import SphericalLidar
from xdmap.learn import experiments
from xdmap.learn.data import (AugmentParams, PointSample, RangeSample, RangeSet, TrainingDataError, augment_points,
                              augment_range, channel_statistics, crop_range, training_frames)
from xdmap.learn.train import TrainParams, fit, lr_factor
from xdmap.metrics.panoptic import PanopticQuality
from xdmap.metrics.scores import FrameCounts, combination, scores, seed_summary
from xdmap.metrics.semantic import ConfusionMatrix
from xdmap.render.inputs import NetworkInputs
from xdmap.render.labelset import SequenceLabels
from xdmap.render.range_image import network_inputs

LIDAR = SphericalLidar.uniform(16, 15, -25, 64, 0.1, 100, 1)


def _scan(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    az = rng.uniform(-np.pi, np.pi, n)
    el = np.radians(rng.uniform(-24, 14, n))
    r = rng.uniform(3, 60, n)
    return np.stack([r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az), r * np.sin(el)], axis=1)


def _sample(seed: int) -> RangeSample:
    xyz = _scan(3000, seed)
    ch, valid = network_inputs(xyz, np.linspace(0, 1, len(xyz)), LIDAR)
    sem = np.where(valid, (np.arange(valid.size).reshape(valid.shape) % 4), labels.IGNORE).astype(np.uint8)
    return RangeSample(ch, valid, sem, np.where(valid, 7, 0).astype(np.int64))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), yaw=st.booleans(), mirror=st.booleans())
def test_range_augmentation_keeps_every_pixel_where_its_point_projects(seed, yaw, mirror):
    """After a roll (with the points turned alike) and a mirror, each valid pixel's x, y still lie in
    that pixel's column: the image and its points move together, across the seam too."""
    s = _sample(seed % 7)
    out = augment_range(s, np.random.default_rng(seed), AugmentParams(yaw=yaw, mirror=mirror, point_dropout=0.0))
    assert out.valid.sum() == s.valid.sum()
    rows, cols = np.nonzero(out.valid)
    az = np.arctan2(out.channels[2][out.valid], out.channels[1][out.valid])
    col_of_point = np.floor((np.pi - az) / (2 * np.pi) * LIDAR.columns).astype(int) % LIDAR.columns
    assert np.array_equal(col_of_point, cols)
    # range, z and intensity travel with their pixel; labels too
    assert np.allclose(np.sort(out.channels[0][out.valid]), np.sort(s.channels[0][s.valid]))
    assert np.array_equal(np.sort(out.semantic[out.valid]), np.sort(s.semantic[s.valid]))
    assert (out.semantic[~out.valid] == labels.IGNORE).all()


def test_range_point_dropout_turns_returns_into_ignored_no_returns():
    s = _sample(1)
    out = augment_range(s, np.random.default_rng(0), AugmentParams(yaw=False, mirror=False, point_dropout=0.5))
    dropped = s.valid & ~out.valid
    assert 0.4 < dropped.sum() / s.valid.sum() < 0.6
    assert (out.channels[:, dropped] == 0).all() and (out.semantic[dropped] == labels.IGNORE).all()
    assert not (out.valid & ~s.valid).any()


def _crop_sample(w: int = 64) -> RangeSample:
    sem = np.zeros((4, w), np.uint8)
    sem[:, 40:] = labels.IGNORE  # outside the camera's view
    sem[2, 10] = labels.POLE  # one pole pixel among 120 background ones
    channels = np.arange(5 * 4 * w, dtype=np.float32).reshape(5, 4, w)
    return RangeSample(channels, np.ones((4, w), bool), sem, np.where(sem == labels.POLE, 3, 0).astype(np.int64))


def test_crops_are_centred_on_a_labelled_pixel_of_a_class_drawn_uniformly():
    sample = _crop_sample()
    centres = []
    for seed in range(400):
        crop = crop_range(sample, np.random.default_rng(seed), 16)
        assert crop.semantic.shape == (4, 16) and crop.channels.shape == (5, 4, 16)
        first = int(crop.channels[0, 0, 0])  # channel 0, row 0 holds the column index
        cols = (first + np.arange(16)) % 64
        np.testing.assert_array_equal(crop.channels[0, 0], cols)  # contiguous, wrapping at the seam
        np.testing.assert_array_equal(crop.semantic, sample.semantic[:, cols])
        np.testing.assert_array_equal(crop.instance, sample.instance[:, cols])
        centre = int(cols[8])
        assert sample.semantic[:, centre].min() != labels.IGNORE  # a labelled column
        centres.append(centre)
    on_pole = np.mean(np.array(centres) == 10)
    assert 0.4 < on_pole < 0.6  # pole or background, each half the time
    assert crop_range(sample, np.random.default_rng(0), 64) is sample
    blank = RangeSample(sample.channels, sample.valid, np.full_like(sample.semantic, labels.IGNORE), sample.instance)
    assert crop_range(blank, np.random.default_rng(0), 16).semantic.shape == (4, 16)


def test_point_augmentation_is_a_rigid_yaw_or_mirror_and_drops_points():
    xyz = _scan(2000, 3).astype(np.float32)
    s = PointSample(xyz, np.ones(len(xyz), np.float32), np.full(len(xyz), 1, np.uint8))
    out = augment_points(s, np.random.default_rng(5), AugmentParams(True, True, 0.0))
    assert np.allclose(np.linalg.norm(out.xyz[:, :2], axis=1), np.linalg.norm(xyz[:, :2], axis=1), atol=1e-4)
    assert np.allclose(out.xyz[:, 2], xyz[:, 2])
    d = np.linalg.norm(xyz[:1, :2] - xyz[1:, :2], axis=1)  # distances between points are kept
    assert np.allclose(np.linalg.norm(out.xyz[:1, :2] - out.xyz[1:, :2], axis=1), d, atol=1e-3)
    dropped = augment_points(s, np.random.default_rng(5), AugmentParams(False, False, 0.25))
    assert 0.2 < 1 - len(dropped.xyz) / len(xyz) < 0.3 and len(dropped.semantic) == len(dropped.xyz)


def _inputs(seq: str, frames, H=2, W=3, value=None) -> NetworkInputs:
    F = len(frames)
    ch = np.zeros((F, 5, H, W), np.float16)
    for k in range(F):
        ch[k] = np.arange(5)[:, None, None] + (k if value is None else value)
    valid = np.ones((F, H, W), bool)
    valid[:, 0, 0] = False
    return NetworkInputs(seq, True, np.array(frames, np.int64), ch, valid)


def test_channel_statistics_are_over_valid_pixels_of_the_training_frames_only():
    ins = _inputs("s", [0, 1, 2])
    ins.channels[:, :, 0, 0] = 1000  # no return: must not count
    norm = channel_statistics([(ins, np.array([0, 2]))])
    # frames 0 and 2: channel c holds c + 0 and c + 2 on 5 valid pixels each: mean c + 1, std 1
    assert np.allclose(norm.mean, np.arange(5) + 1.0) and np.allclose(norm.std, 1.0)
    out = norm.apply(ins.channels[0].astype(np.float32), ins.valid[0])
    assert np.allclose(out[:, ins.valid[0]], -1.0) and (out[:, 0, 0] == 0).all()


def test_training_frames_are_the_rendered_train_frames_and_sets_check_their_parts():
    sem = np.zeros((3, 2, 3), np.uint8)
    lab = SequenceLabels("xdmap_r50_f10_mc", "s", np.array([0, 5, 9]), sem, sem.astype(np.uint32), sem,
                         np.zeros(4, np.int64), [np.zeros(0, np.uint8)] * 3, [np.zeros(0, np.uint32)] * 3)
    split = pd.DataFrame({"frame": [0, 5, 9, 10], "split": ["train", "buffer", "train", "train"],
                          "evaluate": [False] * 4})
    assert training_frames(lab, split).tolist() == [0, 9]
    assert len(RangeSet([(_inputs("s", [0, 9]), lab, np.array([0, 9]))])) == 2
    with pytest.raises(TrainingDataError, match=r"inputs s: frames \[9\]"):
        RangeSet([(_inputs("s", [0]), lab, np.array([0, 9]))])


def test_schedules_warm_up_and_decay():
    p = TrainParams(steps=100, warmup_steps=10, schedule="onecycle")
    f = [lr_factor(k, p) for k in range(100)]
    assert f[0] < 0.1 and abs(max(f) - 1) < 1e-3 and f[-1] < 0.01 and int(np.argmax(f)) == 10
    poly = [lr_factor(k, TrainParams(steps=100, warmup_steps=0, schedule="poly")) for k in range(100)]
    assert poly[0] == 1.0 and np.all(np.diff(poly) < 0)
    with pytest.raises(ValueError, match="schedule"):
        TrainParams(schedule="cosine")


# ------------------------------------------------------------------------------- resume after a kill

_TRAIN_SCRIPT = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    import numpy as np, torch
    from xdmap.learn.train import TrainParams, fit, step_rng
    torch.set_num_threads(1)
    out, slow = Path(sys.argv[1]), float(sys.argv[2])
    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Linear(4, 16), torch.nn.BatchNorm1d(16), torch.nn.ReLU(), torch.nn.Dropout(0.2),
                              torch.nn.Linear(16, 3))
    X = torch.from_numpy(np.random.default_rng(0).normal(size=(64, 4)).astype(np.float32))
    y = (X[:, 0] > 0).long() + (X[:, 1] > 0).long()
    def batch_loss(step):
        time.sleep(slow)
        pick = torch.from_numpy(step_rng(1, "batch", step).integers(0, 64, 8))
        return torch.nn.functional.cross_entropy(net(X[pick]), y[pick])
    params = TrainParams(steps=40, batch_size=8, lr=1e-2, checkpoint_every=5, warmup_steps=4)
    hist = fit(net, [{"params": list(net.parameters()), "lr": 1e-2}], batch_loss, params, 1, out / "resume.pt")
    torch.save({"weights": net.state_dict(), "history": hist}, out / "final.pt")
""")


def _run_training(folder: Path, slow: float, kill_after_checkpoint: bool = False) -> int:
    folder.mkdir(parents=True, exist_ok=True)
    proc = subprocess.Popen([sys.executable, "-c", _TRAIN_SCRIPT, str(folder), str(slow)],
                            env={**os.environ, "OMP_NUM_THREADS": "1"})
    if kill_after_checkpoint:
        deadline = time.time() + 120
        while not (folder / "resume.pt").exists() and time.time() < deadline and proc.poll() is None:
            time.sleep(0.02)
        time.sleep(3 * slow)
        proc.send_signal(signal.SIGKILL)
    return proc.wait(timeout=300)


def test_a_killed_training_resumes_to_the_same_weights_as_an_uninterrupted_one(tmp_path):
    import torch

    assert _run_training(tmp_path / "whole", 0.0) == 0
    assert _run_training(tmp_path / "killed", 0.05, kill_after_checkpoint=True) == -signal.SIGKILL
    assert (tmp_path / "killed" / "resume.pt").exists() and not (tmp_path / "killed" / "final.pt").exists()
    saved = torch.load(tmp_path / "killed" / "resume.pt", weights_only=False)
    assert 0 < saved["step"] < 40
    assert _run_training(tmp_path / "killed", 0.0) == 0
    a = torch.load(tmp_path / "whole" / "final.pt", weights_only=False)
    b = torch.load(tmp_path / "killed" / "final.pt", weights_only=False)
    for k in a["weights"]:
        assert torch.equal(a["weights"][k], b["weights"][k]), k
    assert [h["loss"] for h in a["history"]] == [h["loss"] for h in b["history"]]


def test_resume_state_of_another_run_is_not_resumed(tmp_path, caplog):
    import torch

    net = torch.nn.Linear(2, 2)
    torch.save({"steps": 5, "seed": 1, "fingerprint": "other data", "model": {}, "step": 3, "history": []},
               tmp_path / "resume.pt")
    hist = fit(net, [{"params": list(net.parameters()), "lr": 1e-3}], lambda s: net.weight.sum(), TrainParams(steps=5),
               1, tmp_path / "resume.pt", fingerprint="this data")
    assert [h["step"] for h in hist] == [1, 2, 3, 4, 5]  # started over
    assert "resume state of another run" in caplog.text


# ------------------------------------------------------------------------------------------- scores

def _counts(per_frame: list[tuple[list[int], list[int]]], panoptic: bool = False) -> FrameCounts:
    cms, pqs = [], []
    for pred, ref in per_frame:
        cms.append(ConfusionMatrix().accumulate(np.array(pred), np.array(ref)))
        if panoptic:
            pqs.append(PanopticQuality().accumulate(np.array(pred), np.ones(len(pred)), np.array(ref), np.ones(len(ref))))
    return FrameCounts.collect([("s", k) for k in range(len(per_frame))], cms, pqs if panoptic else None)


def test_scores_pool_the_frames_and_a_perfect_prediction_scores_100():
    c = _counts([([1, 1, 0, 2], [1, 0, 0, 2]), ([3, 0], [3, 255])])
    s = scores(c)
    # pole: TP 1, FP 1 -> 50; traffic light 100; sign 100 (its ignore pixel removed)
    assert s["IoU_Po"] == pytest.approx(50) and s["IoU_TL"] == 100 and s["IoU_TS"] == 100
    assert s["mIoU"] == pytest.approx(250 / 3)
    perfect = scores(_counts([([1, 2, 3, 0], [1, 2, 3, 0])], panoptic=True))
    assert perfect["mIoU"] == 100 and perfect["PQ_th"] == 100 and perfect["SQ_th"] == 100 and perfect["RQ_th"] == 100
    assert FrameCounts.from_dict(c.to_dict()).frames == c.frames


def test_seed_summary_and_bootstrap_interval():
    rng = np.random.default_rng(0)
    frames = []
    for _ in range(40):
        ref = rng.integers(0, 4, 50)
        pred = np.where(rng.random(50) < 0.7, ref, rng.integers(0, 4, 50))
        frames.append((pred.tolist(), ref.tolist()))
    a, b = _counts(frames), _counts(frames[::-1])
    out = seed_summary([a, b], samples=300)
    m = out["mIoU"]
    assert m["ci_low"] < m["mean"] < m["ci_high"] and m["seed_std"] == pytest.approx(0.0, abs=1e-9)
    assert len(m["seeds"]) == 2
    # a delta of a model with itself is 0 with a degenerate interval
    d = combination([(1, [a]), (-1, [a])], "mIoU", samples=200)
    assert d["value"] == 0 and d["ci_low"] == 0 and d["ci_high"] == 0
    with pytest.raises(ValueError, match="different frames"):
        seed_summary([a, _counts(frames[:10])])


def test_tables_hold_the_papers_rows_and_values():
    for name, build in (("table2_2d", experiments.table2), ("table3_3d", experiments.table3)):
        paper = experiments.paper_table(name)
        table = build({})
        assert len(table) == len(paper)
        assert table["paper_mIoU"].tolist() == paper["mIoU"].tolist()
        assert table["mIoU"].isna().all() and (table["seeds"] == 0).all()
    t2 = experiments.table2({})
    assert t2["variant"].tolist()[:6] == ["b1_r50_f10_nomc", "b2_r50_f10_nomc", "xdmap_r50_f10_nomc", "b1_r50_f10_mc",
                                          "b2_r50_f10_mc", "xdmap_r50_f10_mc"]
    assert "xdmap_r50_f0p5_mc" in experiments.table_variants("semantic3d")


@pytest.mark.parametrize("relation, margin, low, high, expected", [
    (">", 0, 1, 3, "reproduced"), (">", 0, -3, -1, "refuted"), (">", 0, -1, 2, "inconclusive"),
    (">", 10, 5, 8, "refuted"), (">", 10, 11, 20, "reproduced"), ("close", 2, -1, 1.5, "reproduced"),
    ("close", 2, 2.5, 4, "refuted"), ("close", 2, 1, 3, "inconclusive"), (">", 0, np.nan, 1, "inconclusive")])
def test_verdicts(relation, margin, low, high, expected):
    assert experiments.verdict(relation, margin, low, high) == expected


def test_claims_follow_the_scores_and_their_spread():
    rng = np.random.default_rng(1)

    def model(accuracy: float, seed: int) -> FrameCounts:
        r = np.random.default_rng(seed)
        frames = []
        for _ in range(30):
            ref = r.integers(0, 4, 400)
            pred = np.where(r.random(400) < accuracy, ref, 0)
            frames.append((pred.tolist(), ref.tolist()))
        return _counts(frames)

    metrics = {}
    for v, acc in (("xdmap_r50_f10_mc", 0.9), ("b2_r50_f10_mc", 0.5), ("b1_r50_f10_mc", 0.5)):
        per = [model(acc, int(rng.integers(1000))) for _ in range(3)]
        metrics[("semantic2d", v)] = experiments.ModelMetrics("semantic2d", v, {"truth": per}, {})
    claims = experiments.claims_table(metrics, samples=200)
    by = {(r.claim, r.metric): r for r in claims.itertuples()}
    assert by[("XD-MAP >> B2 (by >= 10 points)", "2D mIoU")].verdict == "reproduced"
    assert by[("B2 > B1", "2D mIoU")].verdict == "inconclusive"
    assert by[("10 Hz > 0.5 Hz", "2D mIoU")].verdict == "not run"
    assert by[("B2 > B1", "2D mIoU")].seeds == "3/3"
    detect = by[("XD-MAP >> B2 (by >= 10 points)", "2D mIoU")]
    w = max(2 * detect.seed_spread, (detect.ci_high - detect.ci_low) / 2)
    assert detect.detectable == pytest.approx(experiments.POWER * w) and experiments.POWER == pytest.approx(1.4294, abs=1e-4)


def test_a_claim_with_a_model_that_predicts_nothing_of_a_class_is_not_measurable():
    def model(seed: int, silent: int | None, accuracy: float = 0.8) -> FrameCounts:
        r = np.random.default_rng(seed)
        frames = []
        for _ in range(20):
            ref = r.integers(0, 4, 300)
            pred = np.where(r.random(300) < accuracy, ref, 0)
            if silent is not None:
                pred = np.where(pred == silent, 0, pred)
            frames.append((pred.tolist(), ref.tolist()))
        return _counts(frames)

    metrics = {("semantic2d", "xdmap_r50_f10_mc"): [model(1, None), model(2, None)],
               ("semantic2d", "b2_r50_f10_mc"): [model(3, None, 0.3), model(4, 2, 0.3)],  # seed 1: no light
               ("semantic2d", "b1_r50_f10_mc"): [model(5, None, 0.0), model(6, None, 0.0)]}  # all background
    metrics = {k: experiments.ModelMetrics(k[0], k[1], {"truth": v}, {}) for k, v in metrics.items()}
    by = {r.claim: r for r in experiments.claims_table(metrics, samples=200).itertuples() if r.metric == "2D mIoU"}
    big = by["XD-MAP >> B2 (by >= 10 points)"]
    assert big.verdict == "not measurable" and big.delta > 10  # large, but B2's seed 1 is silent on lights
    assert "semantic2d/b2_r50_f10_mc seed 1 predicts no traffic_light" in big.why
    assert by["B2 > B1"].verdict == "not measurable"
    assert "b1_r50_f10_mc seed 0 predicts no pole, traffic_light, traffic_sign" in by["B2 > B1"].why
    assert experiments.silent_classes(metrics[("semantic2d", "xdmap_r50_f10_mc")].counts["truth"][0], "mIoU") == []
    # two zeros are not "close": B1 against itself through a claim of equal scores
    zero = experiments.Claim("zero", "2D mIoU", ((1, "semantic2d", "b1_r50_f10_mc"),), "close", 2.0, 0.0)
    assert experiments.unmeasurable(zero, [metrics[("semantic2d", "b1_r50_f10_mc")]], "mIoU", "truth").startswith(
        "semantic2d/b1_r50_f10_mc seed 0 predicts no")


def test_predictions_are_saved_as_they_come_and_read_back_as_written(tmp_path):
    """predictions.writing saves each frame when it is added (2D: COCO panoptic PNGs, 3D:
    SemanticKITTI labels) and the closing files from what it kept; a failure leaves no folder."""
    from xdmap.formats import semantickitti
    from xdmap.learn import predictions
    from xdmap.learn.run import Prediction

    sem = np.zeros((2, 3), np.uint8)
    sem[0, 1], sem[1, 2] = labels.POLE, labels.TRAFFIC_SIGN
    inst = np.where(sem > 0, 4, 0).astype(np.int64)
    folder = tmp_path / "panoptic2d"
    with predictions.writing(folder, "panoptic2d") as add:
        for seed in (0, 1):
            add(seed, Prediction("s", 7, sem, inst))
            add(seed, Prediction("s", 9, np.zeros_like(sem), np.zeros_like(inst)))
            assert (tmp_path / next(p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp"))
                    / f"seed{seed}" / "s" / "panoptic" / "000009.png").exists()  # written at once
    back = predictions.read_2d(folder / "seed1" / "s")
    assert sorted(back) == [7, 9] and np.array_equal(back[7][0], sem) and (back[9][0] == labels.BACKGROUND).all()
    assert len(np.unique(back[7][1][sem > 0])) == 2  # a pole and a sign: two thing segments

    folder3 = tmp_path / "semantic3d"
    with predictions.writing(folder3, "semantic3d") as add:
        add(0, Prediction("s", 3, np.array([1, 1, 2, 0], np.uint8), None))
        add(0, Prediction("s", 4, np.array([3], np.uint8), None))
    assert predictions.read_3d(folder3 / "seed0" / "s")[3].tolist() == [1, 1, 2, 0]
    content = semantickitti.read_label_map(folder3 / "seed0" / "s" / "xdmap.yaml")["content"]
    assert content[1] == pytest.approx(2 / 5) and content[3] == pytest.approx(1 / 5)

    with pytest.raises(RuntimeError, match="model failed"):
        with predictions.writing(tmp_path / "failed", "semantic3d") as add:
            add(0, Prediction("s", 3, np.array([1], np.uint8), None))
            raise RuntimeError("model failed")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["panoptic2d", "semantic3d"]


# ------------------------------------------------------------------------------ files that run code

class _Payload:
    """Unpickled, it runs a shell command: what a crafted model.pt or resume.pt carries."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return os.system, (f"touch {self.marker}",)


def _armed(path: Path, record: dict) -> Path:
    """``record`` saved at ``path`` with a payload inside; the marker it would create."""
    import torch

    marker = path.parent / f"{path.name}.ran"
    torch.save({**record, "payload": _Payload(marker)}, path)
    return marker


def _the_payload_is_live(path: Path, marker: Path) -> None:
    """The same file read unsafely does run the payload: the refusal above was not vacuous."""
    import torch

    torch.load(path, weights_only=False)
    assert marker.exists()


@pytest.mark.parametrize("task", ["semantic2d", "semantic3d"])
def test_a_model_round_trips_through_the_safe_loader(ci_config, tmp_path, task):
    import torch

    from xdmap.learn import checkpoint, models
    from xdmap.learn.data import Normalisation
    from xdmap.learn.models import build

    torch.manual_seed(0)
    section = ci_config["training"][task]["model"]
    model = build(task, section, Normalisation((1.0, 2.0, 3.0, 4.0, 5.0), (1.0, 1.0, 1.0, 1.0, 2.0)))
    checkpoint.save_model(tmp_path / "model.pt", model, task, "xdmap_r50_f10_mc", 0, section)
    identity, loaded = models.load(tmp_path / "model.pt", task=task)
    assert identity == {"task": task, "variant": "xdmap_r50_f10_mc", "seed": 0}
    assert loaded.norm == model.norm
    for (name, a), b in zip(model.net.state_dict().items(), loaded.net.state_dict().values()):
        assert torch.equal(a, b), name


def test_a_model_file_that_would_run_code_is_refused_and_runs_nothing(tmp_path):
    from xdmap import artifacts
    from xdmap.learn import models

    path = tmp_path / "model.pt"
    marker = _armed(path, {"artifact": "model", "task": "semantic3d", "variant": "xdmap_r50_f10_mc", "seed": 0})
    with pytest.raises(artifacts.ArtifactError) as info:
        models.load(path)
    assert info.value.path == str(path) and "weights_only=True" in str(info.value), str(info.value)
    assert not marker.exists()
    _the_payload_is_live(path, marker)


def test_a_resume_state_that_would_run_code_is_refused_and_runs_nothing(tmp_path):
    import torch

    from xdmap import artifacts

    net = torch.nn.Linear(2, 2)
    state = tmp_path / "resume.pt"
    marker = _armed(state, {"steps": 5, "seed": 1, "fingerprint": "", "model": {}, "step": 3, "history": []})
    with pytest.raises(artifacts.ArtifactError) as info:
        fit(net, [{"params": list(net.parameters()), "lr": 1e-3}], lambda s: net.weight.sum(), TrainParams(steps=5),
            1, state)
    assert info.value.path == str(state) and "resume state" in str(info.value)
    assert not marker.exists()
    _the_payload_is_live(state, marker)


def test_a_pretrained_checkpoint_that_would_run_code_runs_nothing(tmp_path):
    """A save_pretrained folder with the weights as a pickle (pytorch_model.bin, the old format)
    instead of model.safetensors: transformers reads it with weights_only, so an armed one fails
    to load, and the payload does not run."""
    import torch

    from xdmap.learn import range2d

    torch.manual_seed(0)
    folder = tmp_path / "ckpt"
    model = range2d.build_model(range2d.Mask2FormerParams(), "semantic")
    model.save_pretrained(folder)
    (folder / "model.safetensors").unlink()
    weights = folder / "pytorch_model.bin"
    marker = _armed(weights, model.state_dict())
    with pytest.raises(Exception) as info:
        range2d.build_model(range2d.Mask2FormerParams(pretrained=str(folder)), "semantic")
    assert "weights_only" in str(info.value) or "Unpickl" in repr(info.value), repr(info.value)[:500]
    assert not marker.exists()
    _the_payload_is_live(weights, marker)
