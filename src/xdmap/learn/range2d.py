"""Mask2Former (Hugging Face transformers) on 5-channel LiDAR range images, for 2D semantic and
panoptic segmentation of background (stuff), pole, traffic light and traffic sign (things).

- The model is built from a config, never downloaded: a ResNet or Swin backbone with 5 input
  channels (range, x, y, z, intensity, normalised by the caller), the multi-scale deformable
  pixel decoder and the masked-attention decoder of Mask2Former. ``pretrained`` optionally loads
  a local ``save_pretrained`` folder; tensors whose shape differs (the 3-channel stem, the class
  head) are initialised afresh.
- Targets are one binary mask per class present (semantic) or per thing instance plus one
  background stuff mask (panoptic). Pixels labelled ignore (255) or without a return lie in no
  target mask, and the loss (:mod:`xdmap.learn.mask_loss`, Mask2Former's set loss scored densely
  on the pixels some target holds) does not see them. transformers' own loss samples points over
  the whole image, where such a pixel would be a negative of every mask; it is not used.
- Inference is Mask2Former's semantic and panoptic inference at the full H x W of the range image:
  the mask logits (H/4 x W/4) are upsampled bilinearly to H x W before anything is thresholded.
  The image processor's post-processing resizes to 384 x 384 first, which loses thin poles at
  128 x 1812 (17 % of pole pixels in our measurement). Bilinear upsampling (align_corners False,
  as the loss's point sampling) can still place a mask edge at any pixel, except within 2 pixels
  of the image border, where the upsampled logits repeat the border cell.

Input sizes: no padding is needed. H and W need not be multiples of 32: ResNet's stride-2 stages
round up, Swin pads the patches to its patch size (4), each stage's map to a multiple of
``window_size`` (zeros, as the original) and odd maps before each patch merging. At 32 x 1024 the
Swin stages are 8x256, 4x128, 2x64 and 1x32 (the last three padded to 7 rows for window 7), which
works but spends most of the deep stages' attention on padding; at 128 x 1812 they are 32x453,
16x227, 8x114, 4x57.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from xdmap import labels

if TYPE_CHECKING:
    import torch
    from transformers import Mask2FormerForUniversalSegmentation

    from xdmap.learn.mask_loss import LossWeights

TASKS = ("semantic", "panoptic")
BACKBONES = ("resnet", "swin")
LAYER_TYPES = ("basic", "bottleneck")
CLASSES = (labels.BACKGROUND, labels.POLE, labels.TRAFFIC_LIGHT, labels.TRAFFIC_SIGN)
STUFF = (labels.BACKGROUND,)
ID2LABEL = {c: labels.class_name(c) for c in CLASSES}
STAGES = ("stage1", "stage2", "stage3", "stage4")  # strides 4, 8, 16, 32: Mask2Former's feature_strides


@dataclass(frozen=True)
class Mask2FormerParams:
    """Every size of the model and the loss weights.

    backbone: "resnet" or "swin". ResNet: embedding_size (stem channels), hidden_sizes and depths
    (4 stages), layer_type "basic" or "bottleneck". Swin: embed_dim, depths and num_heads (4
    stages), window_size, drop_path_rate. ``depths`` is shared: it is the backbone's, whichever
    that is. Pixel decoder: feature_size (channels, a multiple of 32 for its GroupNorm),
    mask_feature_size, encoder_layers (deformable-attention layers), encoder_feedforward_dim.
    Transformer decoder: hidden_dim, decoder_layers (masked-attention layers, 9 in the paper;
    transformers' ``decoder_layers`` counts one more, the prediction from the learnt queries
    alone, and is set to decoder_layers + 1), num_attention_heads (also the pixel decoder's),
    dim_feedforward, num_queries. Loss (:mod:`xdmap.learn.mask_loss`): train_num_points (labelled
    pixels drawn per image for matching and the mask losses; 0: every labelled pixel),
    class_weight, mask_weight, dice_weight, no_object_weight (Mask2Former's 2, 5, 5, 0.1) and
    pixel_ce_weight (the auxiliary per-pixel cross-entropy; 0: off) and pixel_ce_balance (its
    class weights, (1 / frequency) ** balance of each class's pixels in the training labels,
    scaled to a pixel mean of 1: :func:`balanced_class_weights`; 0: all 1); balanced_mask_bce (a
    mask's BCE as the mean of its positives' and its negatives' means); mask_points,
    oversample_ratio, importance_sample_ratio (each matched mask's loss on that many scored
    pixels chosen by uncertainty, Mask2Former's 12544, 3 and 0.75; 0: every scored pixel).
    column_scale: each input
    column repeated this many times before the network, and the mask logits (H/4 x
    column_scale*W/4, upsampled bilinearly) averaged back over each column's copies, so that a
    mask cell is 4/column_scale columns wide instead of 4 (a 1-column pole no longer shares its
    cell with three others; the cost grows about as column_scale).
    pretrained: a local checkpoint folder (``save_pretrained`` output) or None.
    The defaults are the small ResNet recommended for one CPU core; :data:`PAPER` is Mask2Former
    Swin-T of the paper.
    """

    backbone: str = "resnet"
    embedding_size: int = 32
    hidden_sizes: tuple[int, ...] = (32, 64, 128, 256)
    depths: tuple[int, ...] = (1, 1, 1, 1)
    layer_type: str = "basic"
    embed_dim: int = 96
    num_heads: tuple[int, ...] = (3, 6, 12, 24)
    window_size: int = 7
    drop_path_rate: float = 0.0
    feature_size: int = 64
    mask_feature_size: int = 64
    encoder_layers: int = 2
    encoder_feedforward_dim: int = 128
    hidden_dim: int = 64
    decoder_layers: int = 3
    num_attention_heads: int = 4
    dim_feedforward: int = 128
    num_queries: int = 16
    train_num_points: int = 0
    class_weight: float = 2.0
    mask_weight: float = 5.0
    dice_weight: float = 5.0
    no_object_weight: float = 0.1
    pixel_ce_weight: float = 2.0
    pixel_ce_balance: float = 0.0
    balanced_mask_bce: bool = False
    mask_points: int = 0
    oversample_ratio: float = 3.0
    importance_sample_ratio: float = 0.75
    column_scale: int = 1
    tile_columns: int = 0
    pretrained: str | None = None

    def __post_init__(self):
        _check(self)

    @classmethod
    def from_config(cls, section: dict, where: str = "mask2former") -> "Mask2FormerParams":
        """From plain config keys (the field names); absent keys keep their defaults. Unknown keys
        and invalid values raise ValueError naming ``where``.key."""
        known = {f.name: f for f in fields(cls)}
        for key in section:
            if key not in known:
                raise ValueError(f"config: {where}.{key}: unknown key (expected one of: {', '.join(known)})")
        kwargs: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in section.items()}
        try:
            return cls(**kwargs)
        except ValueError as err:
            raise ValueError(f"config: {where}.{err}") from None


def _check(p: Mask2FormerParams) -> None:
    """Raise ValueError("<field>: expected ..., found ...") for the first invalid field."""
    def need(ok: bool, field: str, expected: str) -> None:
        if not ok:
            raise ValueError(f"{field}: expected {expected}, found {getattr(p, field)!r}")

    for f in fields(p):
        v = getattr(p, f.name)
        if f.name in ("hidden_sizes", "depths", "num_heads"):
            need(isinstance(v, tuple) and all(isinstance(x, int) and not isinstance(x, bool) for x in v), f.name,
                 "a list of integers")
        elif f.type == "int":
            need(isinstance(v, int) and not isinstance(v, bool), f.name, "an integer")
        elif f.type == "float":
            need(isinstance(v, (int, float)) and not isinstance(v, bool), f.name, "a number")
        elif f.type == "bool":
            need(isinstance(v, bool), f.name, "true or false")
    need(p.pretrained is None or isinstance(p.pretrained, (str, Path)), "pretrained", "a folder path or null")
    need(p.backbone in BACKBONES, "backbone", f"one of {BACKBONES}")
    need(len(p.depths) == 4 and all(d >= 1 for d in p.depths), "depths", "4 stage depths >= 1")
    if p.backbone == "resnet":
        need(p.layer_type in LAYER_TYPES, "layer_type", f"one of {LAYER_TYPES}")
        need(p.embedding_size >= 1, "embedding_size", "a positive channel count")
        need(len(p.hidden_sizes) == 4 and all(h >= 1 for h in p.hidden_sizes), "hidden_sizes",
             "4 positive stage widths")
    else:
        need(len(p.num_heads) == 4 and all(h >= 1 for h in p.num_heads), "num_heads", "4 positive head counts")
        need(all(p.embed_dim * 2**i % h == 0 for i, h in enumerate(p.num_heads)), "num_heads",
             f"head counts dividing the stage widths {[p.embed_dim * 2**i for i in range(4)]}")
        need(p.window_size >= 1, "window_size", "a positive window size")
        need(0.0 <= p.drop_path_rate < 1.0, "drop_path_rate", "a rate in [0, 1)")
    need(p.feature_size >= 32 and p.feature_size % 32 == 0, "feature_size", "a multiple of 32 (GroupNorm of 32 groups)")
    need(p.feature_size % p.num_attention_heads == 0, "feature_size",
         f"a multiple of num_attention_heads ({p.num_attention_heads})")
    need(p.hidden_dim % p.num_attention_heads == 0 and p.hidden_dim % 2 == 0, "hidden_dim",
         f"an even multiple of num_attention_heads ({p.num_attention_heads})")
    for name in ("mask_feature_size", "encoder_layers", "encoder_feedforward_dim", "decoder_layers",
                 "num_attention_heads", "dim_feedforward", "num_queries", "column_scale"):
        need(getattr(p, name) >= 1, name, "an integer >= 1")
    need(p.tile_columns >= 0, "tile_columns", "an integer >= 0 (0: whole frames)")
    need(p.train_num_points >= 0, "train_num_points", "an integer >= 0 (0: every labelled pixel)")
    for name in ("class_weight", "mask_weight", "dice_weight", "pixel_ce_weight"):
        need(getattr(p, name) >= 0.0, name, "a weight >= 0")
    need(p.class_weight + p.mask_weight + p.dice_weight > 0, "class_weight", "not all of class, mask, dice weights 0")
    need(0.0 < p.no_object_weight <= 1.0, "no_object_weight", "a weight in (0, 1]")
    need(0.0 <= p.pixel_ce_balance <= 1.0, "pixel_ce_balance", "an exponent in [0, 1]")
    need(p.mask_points >= 0, "mask_points", "an integer >= 0 (0: every scored pixel)")
    need(p.oversample_ratio >= 1.0, "oversample_ratio", "a ratio >= 1")
    need(0.0 <= p.importance_sample_ratio <= 1.0, "importance_sample_ratio", "a share in [0, 1]")


PAPER = Mask2FormerParams(
    backbone="swin", embed_dim=96, depths=(2, 2, 6, 2), num_heads=(3, 6, 12, 24), window_size=7, drop_path_rate=0.3,
    feature_size=256, mask_feature_size=256, encoder_layers=6, encoder_feedforward_dim=1024, hidden_dim=256,
    decoder_layers=9, num_attention_heads=8, dim_feedforward=2048, num_queries=100, train_num_points=12544,
    mask_points=12544, pixel_ce_weight=0.0)
"""Mask2Former Swin-T (Cheng et al. 2022): embed 96, depths 2-2-6-2, heads 3-6-12-24, window 7, 100
queries, hidden 256, 6 deformable encoder layers, 9 masked-attention decoder layers, 12544 points
(uniform for the matching, by uncertainty for each mask's loss, as Mask2Former; drawn from the
labelled pixels here), and no per-pixel loss."""


# ------------------------------------------------------------------------------------ model

def _backbone_config(params: Mask2FormerParams, in_channels: int):
    from transformers import ResNetConfig, SwinConfig

    if params.backbone == "resnet":
        return ResNetConfig(num_channels=in_channels, embedding_size=params.embedding_size,
                            hidden_sizes=list(params.hidden_sizes), depths=list(params.depths),
                            layer_type=params.layer_type,
                            out_features=list(STAGES))
    return SwinConfig(num_channels=in_channels, embed_dim=params.embed_dim, depths=list(params.depths),
                      num_heads=list(params.num_heads), window_size=params.window_size,
                      drop_path_rate=params.drop_path_rate,
                      out_features=list(STAGES))


def model_config(params: Mask2FormerParams, in_channels: int = 5):
    """The transformers Mask2FormerConfig of ``params`` with our 4 classes."""
    from transformers import Mask2FormerConfig

    return Mask2FormerConfig(
        backbone_config=_backbone_config(params, in_channels), id2label=dict(ID2LABEL),
        label2id={v: k for k, v in ID2LABEL.items()}, feature_size=params.feature_size,
        mask_feature_size=params.mask_feature_size, hidden_dim=params.hidden_dim,
        encoder_layers=params.encoder_layers, encoder_feedforward_dim=params.encoder_feedforward_dim,
        decoder_layers=params.decoder_layers + 1, num_attention_heads=params.num_attention_heads,
        dim_feedforward=params.dim_feedforward, num_queries=params.num_queries,
        class_weight=params.class_weight, mask_weight=params.mask_weight, dice_weight=params.dice_weight,
        no_object_weight=params.no_object_weight,
        column_scale=params.column_scale)


def balanced_class_weights(pixels: np.ndarray, balance: float) -> tuple[float, ...]:
    """Per class, (1 / f_c) ** balance for the classes' pixel shares f_c, scaled so that the
    pixel-weighted mean is 1 (sum_c f_c w_c = 1); a class without pixels gets the largest weight
    of the others (it weighs nothing in the loss then)."""
    pixels = np.asarray(pixels, np.float64)
    if pixels.sum() <= 0:
        raise ValueError("balanced class weights: no labelled pixel")
    f = pixels / pixels.sum()
    w = np.where(f > 0, np.power(np.where(f > 0, f, 1.0), -balance), 0.0)
    w = w / float((f * w).sum())
    w = np.where(f > 0, w, w.max())
    return tuple(float(x) for x in w)


def _column_scale(model) -> int:
    return int(getattr(getattr(model, "config", None), "column_scale", 1))


def network_input(model, pixel_values: "torch.Tensor") -> "torch.Tensor":
    """pixel_values [B,C,H,W] as the network sees them: each column repeated column_scale times."""
    k = _column_scale(model)
    return pixel_values.repeat_interleave(k, dim=-1) if k > 1 else pixel_values


def image_logits(model, mask_logits: "torch.Tensor", size: tuple[int, int]) -> "torch.Tensor":
    """Mask logits [B,Q,h,w] of the network at the image's size [B,Q,H,W]: upsampled bilinearly
    (align_corners False) to H x column_scale*W, then averaged over each column's copies."""
    import torch.nn.functional as F

    k = _column_scale(model)
    h, w = size
    up = F.interpolate(mask_logits, size=(h, w * k), mode="bilinear", align_corners=False)
    return up.unflatten(-1, (w, k)).mean(-1) if k > 1 else up


def loss_weights(params: Mask2FormerParams) -> "LossWeights":
    """The criterion's weights (xdmap.learn.mask_loss.LossWeights) of ``params``."""
    from xdmap.learn.mask_loss import LossWeights

    return LossWeights(class_weight=params.class_weight, mask_weight=params.mask_weight,
                       dice_weight=params.dice_weight, no_object_weight=params.no_object_weight,
                       pixel_ce_weight=params.pixel_ce_weight, num_points=params.train_num_points,
                       balanced_mask_bce=bool(params.balanced_mask_bce), mask_points=params.mask_points,
                       oversample_ratio=float(params.oversample_ratio),
                       importance_sample_ratio=float(params.importance_sample_ratio))


def build_model(params: Mask2FormerParams, task: str, in_channels: int = 5) -> "Mask2FormerForUniversalSegmentation":
    """A Mask2Former for ``task`` ("semantic" or "panoptic"; the network is the same, the targets
    and the inference differ) on [B,in_channels,H,W] range images, randomly initialised or loaded
    from ``params.pretrained``."""
    from transformers import Mask2FormerForUniversalSegmentation

    _check_task(task)
    config = model_config(params, in_channels)
    if params.pretrained is None:
        return Mask2FormerForUniversalSegmentation(config)
    path = Path(params.pretrained)
    if not (path / "config.json").is_file():
        raise FileNotFoundError(f"pretrained: {path}: expected a checkpoint folder with config.json "
                                f"(save_pretrained output), found none")
    return Mask2FormerForUniversalSegmentation.from_pretrained(path, local_files_only=True, config=config,
                                                               ignore_mismatched_sizes=True)


def _check_task(task: str) -> None:
    if task not in TASKS:
        raise ValueError(f"task: expected one of {TASKS}, found {task!r}")


def backbone(model: "Mask2FormerForUniversalSegmentation") -> "torch.nn.Module":
    """The backbone (ResNet or Swin) inside the model."""
    return model.model.pixel_level_module.encoder


def smooth_ceiling(mask: np.ndarray, column_scale: int = 1, stride: int = 4) -> float:
    """The best IoU with ``mask`` [H,W] bool of a prediction made from mask logits that are smooth
    at the network's stride: the mask's mean over each stride x stride cell of the network's input
    (columns repeated column_scale times), brought back to H x W as :func:`image_logits` does,
    and thresholded at the best of its own values. A 1-column pole at column_scale 1 shares its
    cell with three columns: its ceiling is 1/2 in the cell's middle columns, 1/4 at its edges; at
    column_scale 2 it is 1/2, at 4 it is 1."""
    import torch
    import torch.nn.functional as F

    m = torch.as_tensor(np.asarray(mask, np.float32))
    if not m.any():
        raise ValueError("smooth_ceiling: an empty mask")
    h, w = m.shape
    wide = m.repeat_interleave(column_scale, dim=-1)[None, None] if column_scale > 1 else m[None, None]
    cells = F.avg_pool2d(wide, stride, ceil_mode=True, count_include_pad=False)
    up = F.interpolate(cells, size=(h, w * column_scale), mode="bilinear", align_corners=False)
    field = (up.unflatten(-1, (w, column_scale)).mean(-1) if column_scale > 1 else up)[0, 0].numpy()
    truth = np.asarray(mask, bool)
    best = 0.0
    for t in np.unique(field[truth]):
        pred = field >= t
        best = max(best, float((pred & truth).sum() / (pred | truth).sum()))
    return best


# ------------------------------------------------------------------------------------ targets

def targets(semantic: "torch.Tensor", instance: "torch.Tensor", valid: "torch.Tensor",
            task: str) -> tuple[list["torch.Tensor"], list["torch.Tensor"]]:
    """Mask2Former targets of a batch.

    semantic [B,H,W] uint8/int64 class (255 ignore), instance [B,H,W] int64 instance id (0 none),
    valid [B,H,W] bool (False where no return). Returns mask_labels, per image [M_b,H,W] float32
    in {0, 1}, and class_labels, per image [M_b] int64. Semantic: one mask per class present,
    background included. Panoptic: one background stuff mask, then one mask per thing instance
    (class, id > 0) in the order of class then id; a thing pixel with instance 0 is in no mask.
    Ignore and invalid pixels are in no mask. M_b may be 0.
    """
    import torch

    _check_task(task)
    semantic, instance, valid = torch.as_tensor(semantic), torch.as_tensor(instance), torch.as_tensor(valid)
    mask_labels, class_labels = [], []
    for sem, ins, ok in zip(semantic.long(), instance.long(), valid.bool()):
        keep = ok & (sem != labels.IGNORE)
        masks, classes = [], []
        for c in CLASSES:
            in_class = keep & (sem == c)
            if task == "semantic" or c in STUFF:
                if in_class.any():
                    masks.append(in_class)
                    classes.append(c)
                continue
            for i in torch.unique(ins[in_class]).tolist():
                if i > 0:
                    masks.append(in_class & (ins == i))
                    classes.append(c)
        h, w = sem.shape
        mask_labels.append(torch.stack(masks).float() if masks else torch.zeros((0, h, w)))
        class_labels.append(torch.tensor(classes, dtype=torch.int64))
    return mask_labels, class_labels


def loss(model: "Mask2FormerForUniversalSegmentation", pixel_values: "torch.Tensor",
         mask_labels: list["torch.Tensor"], class_labels: list["torch.Tensor"],
         weights: "LossWeights") -> tuple["torch.Tensor", dict[str, float]]:
    """The loss of :mod:`xdmap.learn.mask_loss` (class, mask, dice and pixel terms of every
    decoder layer) on a batch: pixel_values [B,C,H,W] float32 and the output of :func:`targets`;
    and its terms summed over the layers."""
    from xdmap.learn import mask_loss

    out = model(pixel_values=network_input(model, pixel_values), output_auxiliary_logits=True)
    layers = list(out.auxiliary_logits or []) + [{"class_queries_logits": out.class_queries_logits,
                                                  "masks_queries_logits": out.masks_queries_logits}]
    size = (int(pixel_values.shape[-2]), int(pixel_values.shape[-1]))
    return mask_loss.total_loss([a["class_queries_logits"] for a in layers],
                                [image_logits(model, a["masks_queries_logits"], size) for a in layers],
                                mask_labels, class_labels, weights)


# ------------------------------------------------------------------------------------ optimiser

NORMS = ("BatchNorm", "GroupNorm", "LayerNorm", "InstanceNorm", "LocalResponseNorm")
EMBEDDINGS = ("relative_position_bias_table", "absolute_pos_embed", "position_embeddings", "level_embed")


def param_groups(model: "Mask2FormerForUniversalSegmentation", lr: float, backbone_multiplier: float,
                 weight_decay: float) -> list[dict]:
    """AdamW parameter groups: the backbone at lr * backbone_multiplier, the rest at lr; no weight
    decay on normalisation layers, biases and embeddings (nn.Embedding, Swin's relative position
    tables, the level embeddings), as Mask2Former's weight_decay_norm = weight_decay_embed = 0 (it
    also exempts biases here). Each group has a ``name``; empty groups are left out."""
    import torch

    in_backbone = {id(p) for p in backbone(model).parameters()}
    groups: dict[tuple[bool, bool], list] = {(b, d): [] for b in (True, False) for d in (True, False)}
    seen: set[int] = set()
    for module_name, module in model.named_modules():
        for name, p in module.named_parameters(recurse=False):
            if not p.requires_grad or id(p) in seen:
                continue
            seen.add(id(p))
            exempt = (any(n in type(module).__name__ for n in NORMS) or isinstance(module, torch.nn.Embedding)
                      or name == "bias" or any(e in name for e in EMBEDDINGS))
            groups[(id(p) in in_backbone, not exempt)].append(p)
    out = []
    for (is_backbone, decay), ps in groups.items():
        if ps:
            out.append({"name": f"{'backbone' if is_backbone else 'head'}{'' if decay else '_no_decay'}",
                        "params": ps, "lr": lr * (backbone_multiplier if is_backbone else 1.0),
                        "weight_decay": weight_decay if decay else 0.0})
    return out


# ------------------------------------------------------------------------------------ inference

def predict(model: "Mask2FormerForUniversalSegmentation", pixel_values: "torch.Tensor", task: str,
            score_threshold: float = 0.5, overlap_threshold: float = 0.8,
            queries: Callable[[np.ndarray, np.ndarray], None] | None = None,
            tile_columns: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Semantic [B,H,W] uint8 class and instance [B,H,W] int32 id (1..n per image for things, 0
    for background and unassigned pixels; all 0 for task "semantic") of pixel_values
    [B,C,H,W] float32, at full resolution, in eval mode without gradients (the model's mode is
    restored afterwards). See :func:`semantic_inference` and :func:`panoptic_inference`.
    ``queries``, if given, receives each image's (each tile's) class probabilities [Q,C+1] and
    the largest mask probability of each query [Q] (float64), for diagnostics.
    ``tile_columns`` > 0 (less than W): the columns are cut into tiles of that width from column
    0 (the last one wrapping at the seam), each predicted alone and written back where no
    earlier tile wrote; a tile's instance ids follow the ids of the tiles before it (unique per
    image, with a gap where a tile's segment lies only in columns an earlier tile wrote), so an
    object across a tile border is two segments."""
    import torch

    _check_task(task)
    width = int(pixel_values.shape[-1])
    if 0 < tile_columns < width:
        semantic = np.zeros((pixel_values.shape[0], pixel_values.shape[-2], width), np.uint8)
        instance = np.zeros(semantic.shape, np.int32)
        written = np.zeros(width, bool)
        for start in range(0, width, tile_columns):
            cols = (start + np.arange(tile_columns)) % width
            new = ~written[cols]
            sem, ins = predict(model, pixel_values[..., torch.from_numpy(cols)], task, score_threshold,
                               overlap_threshold, queries)
            offset = instance.max(axis=(1, 2), keepdims=True)
            semantic[..., cols[new]] = sem[..., new]
            instance[..., cols[new]] = np.where(ins[..., new] > 0, ins[..., new] + offset, 0)
            written[cols] = True
        return semantic, instance
    was_training = model.training
    model.eval()
    try:
        with torch.no_grad():
            out = model(pixel_values=network_input(model, pixel_values))
            class_logits = out.class_queries_logits
            mask_logits = image_logits(model, out.masks_queries_logits,
                                       (int(pixel_values.shape[-2]), int(pixel_values.shape[-1])))
            if queries is not None:
                probs = class_logits.softmax(-1).double().cpu().numpy()
                peak = mask_logits.flatten(2).max(-1).values.sigmoid().double().cpu().numpy()
                for k in range(len(probs)):
                    queries(probs[k], peak[k])
            if task == "semantic":
                semantic = semantic_inference(class_logits, mask_logits)
                return semantic, np.zeros(semantic.shape, np.int32)
            return panoptic_inference(class_logits, mask_logits, score_threshold, overlap_threshold)
    finally:
        model.train(was_training)


def semantic_inference(class_logits: "torch.Tensor", mask_logits: "torch.Tensor") -> np.ndarray:
    """[B,H,W] uint8 argmax_c sum_q softmax(class_q)[c] * sigmoid(mask_q) of class_logits
    [B,Q,C+1] (last: no object, dropped) and mask_logits [B,Q,H,W] (at the output resolution)."""
    import torch

    probs = class_logits.softmax(-1)[..., :-1]
    scores = torch.einsum("bqc,bqhw->bchw", probs, mask_logits.sigmoid())
    return scores.argmax(1).to(torch.uint8).cpu().numpy()


def panoptic_inference(class_logits: "torch.Tensor", mask_logits: "torch.Tensor", score_threshold: float,
                       overlap_threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Mask2Former's panoptic inference per image of class_logits [B,Q,C+1] and mask_logits
    [B,Q,H,W] (at the output resolution): keep the queries whose most likely class (no object
    included, as Mask2Former) is an object class with probability > score_threshold (for a
    threshold >= 0.5 the same as the top object class above it); give each pixel to
    argmax_q score_q * sigmoid(mask_q); drop a query whose won area is < overlap_threshold x its
    own mask area (sigmoid >= 0.5); its segment is the won pixels where its mask >= 0.5. Stuff
    (background) segments merge per class, thing segments get instance ids 1..n. Returns semantic
    [B,H,W] uint8 (each pixel's segment class, 0 where none) and instance [B,H,W] int32."""
    import torch

    b, _, h, w = mask_logits.shape
    semantic = np.zeros((b, h, w), np.uint8)
    instance = np.zeros((b, h, w), np.int32)
    no_object = class_logits.shape[-1] - 1
    scores, classes = class_logits.softmax(-1).max(-1)
    for k in range(b):
        keep = (classes[k] != no_object) & (scores[k] > score_threshold)
        if not keep.any():
            continue
        masks = mask_logits[k][keep].sigmoid()
        won = (scores[k][keep][:, None, None] * masks).argmax(0)
        sem, ins = torch.zeros((h, w), dtype=torch.uint8), torch.zeros((h, w), dtype=torch.int32)
        n_things = 0
        for q, c in enumerate(classes[k][keep].tolist()):
            area, own = (won == q), masks[q] >= 0.5
            segment = area & own
            if not segment.any() or area.sum() < overlap_threshold * own.sum():
                continue
            sem[segment] = c
            if c not in STUFF:
                n_things += 1
                ins[segment] = n_things
        semantic[k], instance[k] = sem.cpu().numpy(), ins.cpu().numpy()
    return semantic, instance
