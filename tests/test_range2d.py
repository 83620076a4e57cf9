"""Mask2Former on range images: targets of a hand-built 4x8 frame, full-resolution inference on
model outputs with known answers (a 1-pixel pole at 128 x 1812, two pole instances, the overlap
filter), overfitting one synthetic 32 x 256 frame per task, parameter groups and config keys."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from xdmap.learn import range2d
from xdmap.learn.mask_loss import LossWeights
from xdmap.learn.range2d import Mask2FormerParams

torch.set_num_threads(1)

I = 255  # ignore


def _grid(rows: list[str]) -> np.ndarray:
    """Rows of digits ('x' = 255) -> [H,W] int64."""
    return np.array([[I if ch == "x" else int(ch) for ch in row] for row in rows], np.int64)


# ------------------------------------------------------------------------------------ targets

SEMANTIC = _grid(["00100330",
                  "0010133x",
                  "00101000",
                  "00101001"])
INSTANCE = _grid(["00500990",
                  "00507990",
                  "00507000",
                  "00507000"])  # the pole pixel at (3, 7) has no instance
VALID = _grid(["11011111",
               "11111111",
               "01111111",
               "01111111"]).astype(bool)
BACKGROUND = _grid(["11011001",
                    "11010000",
                    "01010111",
                    "01010110"])
POLES = _grid(["00000000",
               "00101000",
               "00101000",
               "00101001"])
SIGN = _grid(["00000110",
              "00000110",
              "00000000",
              "00000000"])
POLE_5 = _grid(["00000000",
                "00100000",
                "00100000",
                "00100000"])
POLE_7 = _grid(["00000000",
                "00001000",
                "00001000",
                "00001000"])


def _batch():
    """The 4x8 frame, then a frame that is all ignore."""
    sem = torch.from_numpy(np.stack([SEMANTIC, np.full_like(SEMANTIC, I)])).to(torch.uint8)
    ins = torch.from_numpy(np.stack([INSTANCE, INSTANCE]))
    valid = torch.from_numpy(np.stack([VALID, VALID]))
    return sem, ins, valid


@pytest.mark.parametrize("task, classes, masks", [
    ("semantic", [0, 1, 3], [BACKGROUND, POLES, SIGN]),
    ("panoptic", [0, 1, 1, 3], [BACKGROUND, POLE_5, POLE_7, SIGN]),
])
def test_targets_of_a_hand_built_frame(task, classes, masks):
    mask_labels, class_labels = range2d.targets(*_batch(), task)
    assert class_labels[0].dtype == torch.int64 and class_labels[0].tolist() == classes
    assert mask_labels[0].dtype == torch.float32
    np.testing.assert_array_equal(mask_labels[0].numpy(), np.stack(masks).astype(np.float32))
    covered = mask_labels[0].sum(0).numpy()
    assert covered.max() == 1  # the masks do not overlap
    assert (covered[(SEMANTIC == I) | ~VALID] == 0).all()  # ignore and invalid pixels are in no mask
    assert mask_labels[1].shape == (0, 4, 8) and class_labels[1].shape == (0,)  # all ignore: no mask


def test_targets_reject_an_unknown_task():
    with pytest.raises(ValueError, match="task: expected one of .*'instance'"):
        range2d.targets(*_batch(), "instance")


@pytest.fixture(scope="module")
def tiny_model():
    torch.manual_seed(0)
    return range2d.build_model(Mask2FormerParams(), "semantic")


def test_the_loss_copes_with_a_frame_without_masks(tiny_model):
    sem, ins, valid = _batch()
    mask_labels, class_labels = range2d.targets(sem, ins, valid, "panoptic")
    pixels = torch.randn(2, 5, 4, 8)
    loss, terms = range2d.loss(tiny_model, pixels, mask_labels, class_labels, LossWeights(pixel_ce_weight=2.0))
    assert set(terms) == {"ce", "mask", "dice", "pixel_ce"} and all(v > 0 for v in terms.values())
    loss.backward()
    assert math.isfinite(float(loss.detach())) and float(loss.detach()) > 0
    tiny_model.zero_grad(set_to_none=True)


# ------------------------------------------------------------------------------------ inference

class FixedOutputs(torch.nn.Module):
    """A stand-in for the model that returns given class logits [B,Q,C+1] and mask logits [B,Q,h,w]."""

    def __init__(self, class_logits: torch.Tensor, mask_logits: torch.Tensor):
        super().__init__()
        self.out = SimpleNamespace(class_queries_logits=class_logits, masks_queries_logits=mask_logits)

    def forward(self, pixel_values):
        assert not self.training and not torch.is_grad_enabled()
        return self.out


def _class_logits(probs: list[list[float]]) -> torch.Tensor:
    """[1,Q,5] logits whose softmax is ``probs`` (rows of background, pole, light, sign, no object)."""
    p = torch.tensor(probs, dtype=torch.float32)
    return torch.log(p / p.sum(-1, keepdim=True)).clamp(min=-30)[None]


def test_a_one_pixel_pole_survives_at_128_by_1812():
    # mask logits at 1/4 resolution (32 x 453) whose bilinear upsampling is positive in column
    # 801 = 4 * 200 + 1 alone: cells 199, 200, 201 of rows 10..22 hold -30, 10, -100; by hand the
    # upsampled pole is rows 42..89 (row 41 and 90 blend in a -100 row) of column 801
    pole = torch.full((32, 453), -100.0)
    pole[10:23, 199], pole[10:23, 200] = -30.0, 10.0
    mask_logits = torch.stack([-pole, pole])[None]  # query 0 background where the pole is not
    model = FixedOutputs(_class_logits([[1, 0, 0, 0, 0], [0, 1, 0, 0, 0]]), mask_logits)
    expected = np.zeros((128, 1812), np.uint8)
    expected[42:90, 801] = 1
    pixels = torch.zeros(1, 5, 128, 1812)
    semantic, instance = range2d.predict(model, pixels, "semantic")
    assert semantic.shape == (1, 128, 1812) and semantic.dtype == np.uint8 and instance.dtype == np.int32
    np.testing.assert_array_equal(semantic[0], expected)
    assert not instance.any()
    semantic, instance = range2d.predict(model, pixels, "panoptic")
    np.testing.assert_array_equal(semantic[0], expected)
    np.testing.assert_array_equal(instance[0], expected.astype(np.int32))
    # the image processor's post-processing (through 384 x 384) loses most of it
    from transformers.models.mask2former.image_processing_pil_mask2former import Mask2FormerImageProcessorPil

    theirs = Mask2FormerImageProcessorPil().post_process_semantic_segmentation(model.out, target_sizes=[(128, 1812)])
    assert (theirs[0].numpy() == 1).sum() < 0.5 * expected.sum()


def _boxes(h: int, w: int, boxes: dict[str, tuple[slice, slice]]) -> dict[str, torch.Tensor]:
    out = {}
    for name, (rows, cols) in boxes.items():
        m = torch.zeros((h, w), dtype=torch.bool)
        m[rows, cols] = True
        out[name] = m
    return out


def _logits(mask: torch.Tensor) -> torch.Tensor:
    return torch.where(mask, 8.0, -8.0)


def test_panoptic_gives_two_separated_poles_their_own_ids_and_merges_background():
    # mask logits at the full 8 x 16 (the upsampling is then the identity)
    b = _boxes(8, 16, {"a": (slice(1, 7), slice(3, 4)), "b": (slice(1, 7), slice(10, 12)),
                       "left": (slice(None), slice(0, 8))})
    things = b["a"] | b["b"]
    masks = torch.stack([_logits(b["left"] & ~things), _logits(~b["left"] & ~things), _logits(b["a"]),
                         _logits(b["b"]), _logits(torch.ones(8, 16, dtype=torch.bool))])[None]
    probs = [[1, 0, 0, 0, 0], [1, 0, 0, 0, 0], [0, 1, 0, 0, 0], [0, 1, 0, 0, 0], [0, 0, 0, 0, 1]]  # last: no object
    model = FixedOutputs(_class_logits(probs), masks)
    semantic, instance = range2d.predict(model, torch.zeros(1, 5, 8, 16), "panoptic")
    np.testing.assert_array_equal(semantic[0], things.numpy().astype(np.uint8))
    expected = np.zeros((8, 16), np.int32)
    expected[b["a"].numpy()], expected[b["b"].numpy()] = 1, 2
    np.testing.assert_array_equal(instance[0], expected)  # both background queries: one stuff segment, id 0
    semantic_task, _ = range2d.predict(model, torch.zeros(1, 5, 8, 16), "semantic")
    np.testing.assert_array_equal(semantic_task[0], semantic[0])


def test_overlap_and_score_filters_drop_segments():
    b = _boxes(8, 16, {"pole": (slice(0, 8), slice(2, 6)), "sign": (slice(2, 6), slice(3, 7)),
                       "light": (slice(1, 3), slice(10, 13))})
    background = ~(b["pole"] | b["sign"] | b["light"])
    masks = torch.stack([_logits(background), _logits(b["pole"]), _logits(b["sign"]), _logits(b["light"])])[None]
    # the sign (score 0.6) loses 12 of its 16 pixels to the pole (0.99): 4 / 16 < 0.8; the light's
    # top class scores 0.4 < 0.5
    probs = [[0.99, 0, 0, 0, 0.01], [0, 0.99, 0, 0, 0.01], [0, 0, 0, 0.6, 0.4], [0.3, 0, 0.4, 0, 0.3]]
    model = FixedOutputs(_class_logits(probs), masks)
    semantic, instance = range2d.predict(model, torch.zeros(1, 5, 8, 16), "panoptic")
    np.testing.assert_array_equal(semantic[0], b["pole"].numpy().astype(np.uint8))  # the rest: unassigned = 0
    np.testing.assert_array_equal(instance[0], b["pole"].numpy().astype(np.int32))
    semantic, instance = range2d.predict(model, torch.zeros(1, 5, 8, 16), "panoptic", score_threshold=0.3,
                                         overlap_threshold=0.2)
    sign_kept = b["sign"] & ~b["pole"]
    assert (semantic[0][sign_kept.numpy()] == 3).all() and (semantic[0][b["light"].numpy()] == 2).all()
    assert sorted(np.unique(instance[0]).tolist()) == [0, 1, 2, 3]


def test_predict_restores_the_training_mode(tiny_model):
    tiny_model.train()
    semantic, instance = range2d.predict(tiny_model, torch.randn(1, 5, 16, 64), "panoptic")
    assert tiny_model.training and semantic.shape == instance.shape == (1, 16, 64)


def test_tiled_prediction_is_each_tile_predicted_alone_with_ids_following_on():
    torch.manual_seed(3)
    model = range2d.build_model(Mask2FormerParams(num_queries=8), "panoptic")
    x = torch.randn(2, 5, 16, 96)
    whole = range2d.predict(model, x, "panoptic", 0.0, 0.0)
    for tile in (0, 96, 200):  # 0 and tiles at least as wide as the frame: the whole frame
        got = range2d.predict(model, x, "panoptic", 0.0, 0.0, tile_columns=tile)
        np.testing.assert_array_equal(got[0], whole[0])
        np.testing.assert_array_equal(got[1], whole[1])
    sem, ins = range2d.predict(model, x, "panoptic", 0.0, 0.0, tile_columns=40)
    done = np.zeros(96, bool)  # tiles of columns 0-39, 40-79, then 80-95 and 0-23 (wrapped; only 80-95 new)
    for cols in (np.arange(0, 40), np.arange(40, 80), np.r_[80:96, 0:24]):
        s_t, i_t = range2d.predict(model, x[..., torch.from_numpy(cols)], "panoptic", 0.0, 0.0)
        new = ~done[cols]
        before = ins[..., done].max(axis=-1).max(axis=-1) if done.any() else np.zeros(2, np.int32)
        np.testing.assert_array_equal(sem[..., cols[new]], s_t[..., new])
        for b in range(2):
            np.testing.assert_array_equal(ins[b][:, cols[new]], np.where(i_t[b][:, new] > 0, i_t[b][:, new] + before[b], 0))
        done[cols] = True
    assert all(len(set(np.unique(ins[b][:, c])) - {0}) > 0 for b in range(2) for c in (slice(0, 40), slice(40, 80)))
    for b in range(2):  # ids are unique across tiles: no id in two tiles
        first, second = set(np.unique(ins[b][:, :40])) - {0}, set(np.unique(ins[b][:, 40:80])) - {0}
        assert not first & second
    with pytest.raises(ValueError, match="tile_columns: expected an integer >= 0"):
        Mask2FormerParams(tile_columns=-1)


# ------------------------------------------------------------------------------------ overfitting

def synthetic_frame(h: int = 32, w: int = 256):
    """One 5-channel frame (pixel_values [1,5,H,W] float32, semantic, instance [1,H,W] int64,
    valid [1,H,W] bool): ground whose range falls towards the bottom rows, a 1-px pole (instance
    1), a 2-px pole (2), a sign blob (3), a traffic-light blob (4), ignore pixels on row 3 and no
    returns (ignore) on the last row. Objects stay 3 rows and columns from the border: within 2
    pixels of it the upsampled 1/4-resolution logits repeat the border cell."""
    rng = np.random.default_rng(0)
    sem, ins = np.zeros((h, w), np.int64), np.zeros((h, w), np.int64)
    valid = np.ones((h, w), bool)
    dist = 40.0 - 1.1 * np.arange(h)[:, None] * np.ones((1, w))
    refl = np.full((h, w), 0.15)
    for rows, cols, c, i, d, r in [((6, 27), (61, 62), 1, 1, 12.0, 0.35), ((5, 26), (162, 164), 1, 2, 9.0, 0.35),
                                   ((6, 12), (100, 108), 3, 3, 14.0, 0.9), ((8, 14), (200, 206), 2, 4, 11.0, 0.3)]:
        box = (slice(*rows), slice(*cols))
        sem[box], ins[box], dist[box], refl[box] = c, i, d, r
    sem[3, :40] = I
    valid[h - 1, 60:72] = False
    sem[~valid] = I
    azimuth = np.linspace(-np.pi, np.pi, w, endpoint=False)[None, :]
    elevation = np.linspace(0.2, -0.3, h)[:, None]
    x, y = dist * np.cos(elevation) * np.cos(azimuth), dist * np.cos(elevation) * np.sin(azimuth)
    z = dist * np.sin(elevation)
    channels = np.stack([dist / 20, x / 20, y / 20, z / 5, 3 * (refl + rng.normal(0, 0.02, (h, w)))]).astype(np.float32)
    channels[:, ~valid] = 0.0
    return tuple(torch.from_numpy(a)[None] for a in (channels, sem, ins, valid))


def _overfit(task: str, steps: int):
    torch.manual_seed(0)
    pixels, sem, ins, valid = synthetic_frame()
    params = Mask2FormerParams()
    model = range2d.build_model(params, task)
    mask_labels, class_labels = range2d.targets(sem, ins, valid, task)
    opt = torch.optim.AdamW(range2d.param_groups(model, 2e-3, 1.0, 0.0))
    schedule = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=[g["lr"] for g in opt.param_groups],
                                                   total_steps=steps, pct_start=0.1)
    model.train()
    for _ in range(steps):
        loss, _ = range2d.loss(model, pixels, mask_labels, class_labels, range2d.loss_weights(params))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        schedule.step()
    semantic, instance = range2d.predict(model, pixels, task)
    return semantic[0], instance[0], sem[0].numpy(), ins[0].numpy()


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / (a | b).sum())


def test_overfits_one_frame_semantic():
    pred, _, truth, _ = _overfit("semantic", 150)
    scored = truth != I
    for c in (1, 2, 3):
        assert _iou((pred == c) & scored, truth == c) > 0.9, c


def test_overfits_one_frame_panoptic():
    semantic, pred, truth, truth_ins = _overfit("panoptic", 250)
    found = []
    for i in (1, 2):  # the poles
        ious = {int(p): _iou(pred == p, truth_ins == i) for p in np.unique(pred[truth_ins == i]) if p > 0}
        best = max(ious, key=ious.get, default=0)
        assert best and ious[best] > 0.5, (i, ious)
        assert (semantic[pred == best] == 1).all()
        found.append(best)
    assert found[0] != found[1]
    assert len(np.unique(pred[pred > 0])) == 4  # poles, sign and light: one segment each


# ------------------------------------------------------------------------------------ optimiser, config

def test_param_groups_hold_every_parameter_once(tiny_model):
    groups = range2d.param_groups(tiny_model, 1e-3, 0.1, 0.05)
    ids = [id(p) for g in groups for p in g["params"]]
    assert len(ids) == len(set(ids)) == len(list(tiny_model.parameters()))
    backbone = {id(p) for p in range2d.backbone(tiny_model).parameters()}
    for g in groups:
        in_backbone = {id(p) in backbone for p in g["params"]}
        assert len(in_backbone) == 1
        assert g["lr"] == pytest.approx(1e-4 if in_backbone == {True} else 1e-3)
    decay = {id(p) for g in groups if g["weight_decay"] == 0.05 for p in g["params"]}
    named = dict(tiny_model.named_parameters())
    assert id(named["class_predictor.weight"]) in decay and id(named["class_predictor.bias"]) not in decay
    assert id(named["model.transformer_module.queries_embedder.weight"]) not in decay
    assert id(named["model.pixel_level_module.decoder.level_embed"]) not in decay
    norms = [n for n in named if ".normalization." in n or "layernorm" in n]
    assert norms and not any(id(named[n]) in decay for n in norms)
    torch.optim.AdamW(groups)  # AdamW takes them


def test_paper_sizes_come_from_plain_keys():
    keys = {"backbone": "swin", "embed_dim": 96, "depths": [2, 2, 6, 2], "num_heads": [3, 6, 12, 24],
            "window_size": 7, "drop_path_rate": 0.3, "feature_size": 256, "mask_feature_size": 256,
            "encoder_layers": 6, "encoder_feedforward_dim": 1024, "hidden_dim": 256, "decoder_layers": 9,
            "num_attention_heads": 8, "dim_feedforward": 2048, "num_queries": 100, "train_num_points": 12544, "mask_points": 12544,
            "pixel_ce_weight": 0}
    assert Mask2FormerParams.from_config(keys) == range2d.PAPER
    config = range2d.model_config(range2d.PAPER)
    assert config.decoder_layers == 10 and config.backbone_config.depths == [2, 2, 6, 2]  # 9 + the query-only layer
    with pytest.raises(ValueError, match=r"mask2former\.num_querys: unknown key"):
        Mask2FormerParams.from_config({"num_querys": 10})
    with pytest.raises(ValueError, match=r"mask2former\.feature_size: expected a multiple of 32.*found 48"):
        Mask2FormerParams.from_config({"feature_size": 48})
    with pytest.raises(ValueError, match=r"mask2former\.depths: expected a list of integers"):
        Mask2FormerParams.from_config({"depths": 2})


def test_a_tiny_swin_runs_on_small_range_images():
    params = Mask2FormerParams(backbone="swin", embed_dim=16, depths=(2, 2, 2, 2), num_heads=(1, 2, 4, 8),
                               feature_size=32, mask_feature_size=32, hidden_dim=32, encoder_layers=1,
                               decoder_layers=2, num_queries=4, dim_feedforward=32, encoder_feedforward_dim=32)
    torch.manual_seed(0)
    model = range2d.build_model(params, "panoptic").eval()
    for h, w in ((32, 256), (32, 1024)):
        with torch.no_grad():
            out = model(pixel_values=torch.randn(1, 5, h, w))
        assert out.masks_queries_logits.shape == (1, 4, h // 4, w // 4)
        assert torch.isfinite(out.masks_queries_logits).all()


def test_build_model_checks_task_and_loads_a_local_checkpoint(tiny_model, tmp_path):
    with pytest.raises(ValueError, match="task: expected one of"):
        range2d.build_model(Mask2FormerParams(), "instance")
    with pytest.raises(FileNotFoundError, match=f"{tmp_path}.*config.json"):
        range2d.build_model(Mask2FormerParams(pretrained=str(tmp_path)), "semantic")
    tiny_model.save_pretrained(tmp_path / "ckpt")
    loaded = range2d.build_model(Mask2FormerParams(pretrained=str(tmp_path / "ckpt")), "semantic")
    assert loaded.config.id2label == {0: "background", 1: "pole", 2: "traffic_light", 3: "traffic_sign"}
    for (name, a), b in zip(tiny_model.state_dict().items(), loaded.state_dict().values()):
        assert torch.equal(a, b), name


def test_a_three_channel_checkpoint_loads_into_five_channels_with_a_fresh_stem(tmp_path):
    torch.manual_seed(0)
    rgb = range2d.build_model(Mask2FormerParams(), "semantic", in_channels=3)
    rgb.save_pretrained(tmp_path)
    lidar = range2d.build_model(Mask2FormerParams(pretrained=str(tmp_path)), "semantic")
    theirs, ours = rgb.state_dict(), lidar.state_dict()
    fresh = [n for n in ours if ours[n].shape != theirs[n].shape]
    assert fresh == ["model.pixel_level_module.encoder.embedder.embedder.convolution.weight"]
    assert ours[fresh[0]].shape[1] == 5
    assert all(torch.equal(ours[n], theirs[n]) for n in ours if n not in fresh)


# ------------------------------------------------------------------------------------ mask resolution

@pytest.mark.parametrize("offset, scale, expected", [(1, 1, 0.5), (2, 1, 0.5), (0, 1, 0.25), (3, 1, 0.25),
                                                     (0, 2, 0.5), (1, 2, 0.5), (0, 4, 1.0), (3, 4, 1.0)])
def test_the_smooth_ceiling_of_a_one_column_pole(offset, scale, expected):
    mask = np.zeros((16, 32), bool)
    mask[:, 8 + offset] = True  # the full height; cell 2 of the stride-4 grid holds columns 8..11
    assert range2d.smooth_ceiling(mask, scale) == pytest.approx(expected)


def test_column_scale_gives_a_one_column_pole_its_own_mask_cell():
    h, w, k = 8, 16, 4
    model = SimpleNamespace(config=SimpleNamespace(column_scale=k))
    pixels = torch.arange(2 * w, dtype=torch.float32).reshape(1, 2, 1, w).expand(1, 2, h, w)
    wide = range2d.network_input(model, pixels)
    assert wide.shape == (1, 2, h, k * w) and torch.equal(wide[..., 4 * 5:4 * 6], pixels[..., 5:6].expand(1, 2, h, 4))
    cells = torch.full((1, 1, h // 4, k * w // 4), -10.0)
    cells[..., 5] = 10.0  # the cell of column 5 alone
    logits = range2d.image_logits(model, cells, (h, w))
    assert logits.shape == (1, 1, h, w)
    assert ((logits[0, 0] > 0).nonzero()[:, 1].unique().tolist()) == [5]
    flat = SimpleNamespace(config=SimpleNamespace())  # no column_scale: the plain upsampling
    assert range2d.image_logits(flat, cells[..., :w // 4], (h, w)).shape == (1, 1, h, w)
