"""Build one sequence's frame browser (see :mod:`xdmap.browser`): tiles, per-frame data and the
index, written atomically into one folder."""

from __future__ import annotations

import base64
import json
import logging
import shutil
import zlib
from dataclasses import dataclass, field
from importlib import resources as package
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
from matplotlib import colormaps

from xdmap import io, labels
from xdmap.drive import RawDrive
from xdmap.geometry import se3
from xdmap.motion import PoseTrack, scan_at_reference
from xdmap.poses.table import load_poses
from xdmap.render.baselines import camera_view
from xdmap.render.labelset import SequenceLabels, load_labels
from xdmap.render.range_image import project_points
from xdmap.variants import Variant

log = logging.getLogger(__name__)

LAYERS = ("range", "intensity", "truth", "xdmap", "b1", "b2", "prediction", "camera")
"""Every layer, bottom to top."""
LABEL_LAYERS = ("truth", "xdmap", "b1", "b2", "prediction")
"""Layers with a class (and an instance id) per range-image pixel."""
POINT_LAYERS = ("truth", "xdmap", "b1", "b2")
"""Layers with a class per point of the raw scan (the prediction's is its pixel's)."""
NO_VALUE = labels.IGNORE  # a label layer's pixel without a value (no return, outside the camera's view)
PAGE_FILES = ("index.html", "browser.js", "browser.css")


@dataclass(frozen=True)
class BrowserParams:
    frames: int = 40
    variant: str = "xdmap_r50_f10_mc"
    baselines: tuple[str, ...] = ("b1_r50_f10_mc", "b2_r50_f10_mc")
    bev_range_m: float = 60.0
    path_step_m: float = 2.0

    @staticmethod
    def from_config(section: dict) -> "BrowserParams":
        return BrowserParams(section["frames"], section["variant"], tuple(section["baselines"]),
                             section["bev_range_m"], section["path_step_m"])


@dataclass
class FrameLayers:
    """One frame's layers: [H,W] range (m, 0: no return) and intensity; per label layer [H,W]
    class (NO_VALUE where none) and instance; [N] point x, y (LiDAR frame), pixel (-1: outside the
    image) and per point layer its class; [H,W] bool camera view."""

    range: np.ndarray
    intensity: np.ndarray
    classes: dict[str, np.ndarray]
    instances: dict[str, np.ndarray]
    xy: np.ndarray
    point_intensity: np.ndarray
    pixel: np.ndarray
    point_classes: dict[str, np.ndarray]
    in_view: np.ndarray
    T_world_lidar: np.ndarray = field(repr=False)


def choose_frames(rendered: np.ndarray, split: pd.DataFrame, count: int) -> np.ndarray:
    """The frames shown: every evaluated test frame among the rendered ones, and ``count`` others
    spread evenly over the rest, in order."""
    rendered = np.asarray(rendered, np.int64)
    evaluated = np.intersect1d(split.loc[split["evaluate"], "frame"].to_numpy(np.int64), rendered)
    others = np.setdiff1d(rendered, evaluated)
    picks = np.unique(np.rint(np.linspace(0, len(others) - 1, min(count, len(others)))).astype(int)) \
        if len(others) else np.zeros(0, int)
    return np.union1d(evaluated, others[picks])


def frame_layers(drive: RawDrive, frame: int, track: PoseTrack, motion_compensation: bool,
                 rendered: dict[str, SequenceLabels], prediction: tuple[np.ndarray, np.ndarray] | None
                 ) -> FrameLayers:
    """The layers of one frame (the labels' projection: deskewed as the chosen variant is)."""
    meta, lidar = drive.meta, drive.meta.lidar
    H, W = lidar.shape
    scan = drive.scan(frame)
    xyz = scan_at_reference(drive, frame, track, motion_compensation, scan)
    proj = project_points(xyz, lidar)
    valid, winner = proj.valid, proj.index[proj.valid]
    rng = np.zeros((H, W), np.float32)
    rng[valid] = proj.range[valid]
    intensity = np.zeros((H, W), np.float32)
    intensity[valid] = np.asarray(scan.intensity, np.float32)[winner]
    row, col, _, inside = lidar.project(xyz)
    pixel = np.where(inside, row.astype(np.int64) * W + col, -1)
    classes, instances, point_classes = {}, {}, {}
    if drive.has_truth:
        truth = drive.truth_points(frame)
        sem = np.full((H, W), NO_VALUE, np.uint8)
        inst = np.zeros((H, W), np.uint32)
        sem[valid], inst[valid] = truth["semantic"][winner], truth["instance"][winner]
        classes["truth"], instances["truth"], point_classes["truth"] = sem, inst, truth["semantic"].astype(np.uint8)
    for layer, lab in rendered.items():
        k = lab.index(frame)
        sem = np.asarray(lab.semantic[k], np.uint8).copy()
        sem[~valid & (sem == labels.BACKGROUND)] = NO_VALUE
        classes[layer], instances[layer] = sem, np.asarray(lab.instance[k], np.uint32)
        point_classes[layer] = np.asarray(lab.points(k)[0], np.uint8)
    if prediction is not None:
        sem, inst = prediction
        classes["prediction"], instances["prediction"] = np.asarray(sem, np.uint8), np.asarray(inst, np.uint32)
    in_view = camera_view(xyz, proj.index, lidar, meta.camera, meta.T_camera_lidar)[0]
    T_world_lidar = track.at(np.array([drive.trigger_time(frame)]))[0] @ meta.T_vehicle_lidar
    return FrameLayers(rng, intensity, classes, instances, np.asarray(xyz[:, :2], np.float64),
                       np.asarray(scan.intensity, np.float32), pixel, point_classes, in_view, T_world_lidar)


def frame_iou(layers: FrameLayers) -> dict[str, dict[str, float | None]]:
    """IoU per object class of each label layer against the truth, over the pixels where both give
    a value (a baseline outside the camera's view is not counted); None where neither has the class."""
    if "truth" not in layers.classes:
        return {}
    truth = layers.classes["truth"]
    out = {}
    for layer, sem in layers.classes.items():
        if layer == "truth":
            continue
        both = (truth != NO_VALUE) & (sem != NO_VALUE)
        row = {}
        for c in labels.OBJECT_CLASSES:
            a, b = (sem == c) & both, (truth == c) & both
            union = int((a | b).sum())
            row[labels.class_name(c)] = round(int((a & b).sum()) / union, 4) if union else None
        out[layer] = row
    return out


# ------------------------------------------------------------------------------------------ colours

def lut(name: str) -> np.ndarray:
    """[256,3] uint8 colour map."""
    if name == "intensity":
        return np.repeat(np.arange(256, dtype=np.uint8)[:, None], 3, axis=1)
    return np.rint(colormaps["turbo"](np.linspace(0.0, 1.0, 256))[:, :3] * 255).astype(np.uint8)


def class_colours() -> dict[int, list[int]]:
    return {c: list(rgb) for c, (_, rgb) in labels.CLASSES.items()}


def scalar_tile(values: np.ndarray, top: float, table: np.ndarray) -> np.ndarray:
    """RGBA of a scalar image through a colour map over [0, top]; black where values are 0."""
    k = np.clip(np.rint(values / top * 255.0), 0, 255).astype(np.uint8)
    rgba = np.concatenate([table[k], np.full(values.shape + (1,), 255, np.uint8)], axis=2)
    rgba[values <= 0] = (0, 0, 0, 255)
    return rgba


def label_tile(sem: np.ndarray) -> np.ndarray:
    """RGBA of a label image: the class colours, background and no value transparent, ignore grey."""
    rgba = np.zeros(sem.shape + (4,), np.uint8)
    for c in labels.OBJECT_CLASSES:
        rgba[sem == c] = (*labels.CLASSES[c][1], 255)
    return rgba


def edge_tile(in_view: np.ndarray) -> np.ndarray:
    """RGBA of the camera view's edge: white on the pixels of the view next to one outside it."""
    mask = in_view.astype(np.uint8)
    padded = np.pad(mask, ((1, 1), (0, 0)), mode="edge")  # the top and bottom rows are not edges
    padded = np.concatenate([padded[:, -1:], padded, padded[:, :1]], axis=1)  # the range image wraps around
    inner = cv2.erode(padded, np.ones((3, 3), np.uint8))[1:-1, 1:-1]
    rgba = np.zeros(mask.shape + (4,), np.uint8)
    rgba[(mask == 1) & (inner == 0)] = (255, 255, 255, 255)
    return rgba


# ------------------------------------------------------------------------------------------ output

def frame_blob(layers: FrameLayers) -> tuple[bytes, list[list]]:
    """The frame's data as one little-endian byte string, aligned (4-byte arrays first), and its
    layout: [name, dtype, offset, length] per array."""
    arrays = [(f"instance_{k}", v.astype("<u4").ravel()) for k, v in layers.instances.items()]
    arrays += [("point_pixel", layers.pixel.astype("<i4"))]
    arrays += [("range_cm", np.clip(np.rint(layers.range * 100.0), 0, 65535).astype("<u2").ravel())]
    dm = np.clip(np.rint(layers.xy * 10.0), -32767, 32767).astype("<i2")
    arrays += [("point_x_dm", dm[:, 0].copy()), ("point_y_dm", dm[:, 1].copy())]
    arrays += [(f"class_{k}", v.astype(np.uint8).ravel()) for k, v in layers.classes.items()]
    arrays += [(f"point_class_{k}", v.astype(np.uint8)) for k, v in layers.point_classes.items()]
    arrays += [("point_intensity_u8", np.clip(np.rint(layers.point_intensity * 255.0), 0, 255).astype(np.uint8))]
    layout, chunks, offset = [], [], 0
    for name, a in arrays:
        layout.append([name, a.dtype.str.lstrip("<|"), offset, int(a.size)])
        chunks.append(a.tobytes())
        offset += a.nbytes
    return b"".join(chunks), layout


def element_rows(table: pd.DataFrame) -> list[dict]:
    """The map's elements as the page draws them (world frame, m)."""
    rows = []
    for _, e in table.iterrows():
        row = {"element": int(e["element"]), "class": int(e["class"]), "shape": str(e["shape"]),
               "x": round(float(e["x"]), 3), "y": round(float(e["y"]), 3), "z": round(float(e["z"]), 3)}
        if e["shape"] == "cylinder":
            row["radius"] = round(float(e["radius"]), 3)
        else:
            row.update(width=round(float(e["width"]), 3), yaw=round(float(e["yaw"]), 4))
        rows.append(row)
    return rows


def path_points(track_xy: np.ndarray, step_m: float) -> list[list[float]]:
    """The car's path, a point every ``step_m`` along it (and its last)."""
    keep, last = [0], track_xy[0]
    for k in range(1, len(track_xy)):
        if np.linalg.norm(track_xy[k] - last) >= step_m:
            keep.append(k)
            last = track_xy[k]
    if keep[-1] != len(track_xy) - 1:
        keep.append(len(track_xy) - 1)
    return np.round(track_xy[keep], 2).tolist()


def build_browser(out: str | Path, drive: RawDrive, track: PoseTrack, rendered: dict[str, SequenceLabels],
                  table: pd.DataFrame, split: pd.DataFrame, poses: pd.DataFrame, test_areas: list[dict],
                  frames: np.ndarray, predictions: dict[int, tuple[np.ndarray, np.ndarray]],
                  params: BrowserParams = BrowserParams()) -> dict:
    """Write the browser of one sequence's ``frames`` (:func:`choose_frames`) to the folder ``out``
    (atomically). ``rendered``: the labels by layer (xdmap, b1, b2; the baselines may be absent);
    ``predictions``: the 2D model's by frame (may be empty). Returns the summary logged: frames,
    bytes, layers."""
    meta = drive.meta
    variant = Variant.parse(params.variant)
    for layer, lab in rendered.items():
        missing = np.setdiff1d(frames, lab.frames)
        if missing.size:
            raise ValueError(f"browser {meta.sequence}: the {layer} labels lack frames {missing[:5].tolist()} "
                             f"that the {params.variant} labels have (expected the same frames: rate and split)")
    tables = {"range": lut("range"), "intensity": lut("intensity")}
    max_range = float(meta.lidar.max_range_m)
    split_of = split.set_index("frame")
    index_frames, total = [], 0
    with io.atomic_dir(out) as tmp:
        for name in PAGE_FILES:
            with package.files("xdmap.browser").joinpath("page", name).open("rb") as src, \
                    open(tmp / name, "wb") as dst:
                shutil.copyfileobj(src, dst)
        for frame in frames.tolist():
            layers = frame_layers(drive, frame, track, variant.motion_compensation, rendered, predictions.get(frame))
            tiles = {"range": scalar_tile(layers.range, max_range, tables["range"]),
                     "intensity": scalar_tile(layers.intensity, 1.0, tables["intensity"]),
                     **{k: label_tile(v) for k, v in layers.classes.items()}, "camera": edge_tile(layers.in_view)}
            for layer, rgba in tiles.items():
                io.save_png(tmp / "tiles" / f"{frame:06d}" / f"{layer}.png", rgba)
            blob, layout = frame_blob(layers)
            payload = base64.b64encode(zlib.compress(blob, 6)).decode("ascii")
            (tmp / "frames").mkdir(exist_ok=True)
            (tmp / "frames" / f"{frame:06d}.js").write_text(f'XDMAP.frameData({frame}, "{payload}");\n')
            row = split_of.loc[frame]
            T_lidar_world = se3.inverse(layers.T_world_lidar)
            index_frames.append({"frame": frame, "t": round(float(drive.trigger_time(frame)), 4),
                                 "split": str(row["split"]), "evaluate": bool(row["evaluate"]),
                                 "layers": [k for k in LAYERS if k in tiles], "arrays": layout, "iou": frame_iou(layers),
                                 "T_lidar_world": np.round(T_lidar_world[:3], 5).tolist()})
        track_xy = poses[["x", "y"]].to_numpy(np.float64)
        index = {"sequence": meta.sequence, "variant": params.variant, "baselines": list(params.baselines),
                 "shape": list(meta.lidar.shape), "max_range_m": max_range, "bev_range_m": params.bev_range_m,
                 "layers": [k for k in LAYERS if any(k in f["layers"] for f in index_frames)],
                 "titles": {"range": "range", "intensity": "intensity", "truth": "truth",
                            "xdmap": f"XD-MAP {params.variant}", "b1": "B1", "b2": "B2",
                            "prediction": "2D model (test frames)", "camera": "camera view edge"},
                 "classes": {str(c): {"name": n, "rgb": list(rgb)} for c, (n, rgb) in labels.CLASSES.items()},
                 "luts": {k: v.tolist() for k, v in tables.items()},
                 "elements": element_rows(table), "path": path_points(track_xy, params.path_step_m),
                 "areas": [{"name": a["name"], "polygon": a["polygon"]} for a in test_areas],
                 "frames": index_frames}
        (tmp / "index.js").write_text("XDMAP_INDEX = " + json.dumps(index, sort_keys=True, separators=(",", ":"))
                                      + ";\n")
        total = sum(p.stat().st_size for p in tmp.rglob("*") if p.is_file())
    summary = {"frames": len(frames), "bytes": total, "layers": index["layers"]}
    log.info("browser %s: %d frames (%d evaluated), %.1f MB, layers %s", meta.sequence, len(frames),
             sum(f["evaluate"] for f in index_frames), total / 1e6, ", ".join(index["layers"]))
    return summary


def build_from_files(out: str | Path, *, drive: str | Path, poses: str | Path, split: str | Path, map_table: str | Path,
                     labels_path: str | Path, baseline_paths: list[str | Path], predictions: str | Path | None,
                     test_areas: list[dict], params: BrowserParams) -> dict:
    """:func:`build_browser` from the workflow's files: the variant's and the baselines' labels.npz
    (B1 and B2 by their names), and the 2D semantic model's predictions folder of the variant
    (results/predictions/semantic2d/{variant}, its first seed; None: no prediction layer)."""
    from xdmap import artifacts
    from xdmap.learn.predictions import read_2d

    raw = RawDrive.open(drive)
    seq = raw.meta.sequence
    rendered = {"xdmap": load_labels(labels_path, variant=params.variant, sequence=seq)}
    for path, name in zip(baseline_paths, params.baselines):
        rendered[Variant.parse(name).method] = load_labels(path, variant=name, sequence=seq)
    split_table = artifacts.SPLIT.load(split)
    shown = choose_frames(rendered["xdmap"].frames, split_table, params.frames)
    predicted = {}
    if predictions is not None and not split_table["evaluate"].any():
        log.info("browser %s: no evaluated test frames, so no 2D predictions to show", seq)
    elif predictions is not None:  # evaluation writes the predictions of every sequence with test frames
        folder = Path(predictions) / "seed0" / seq
        predicted = read_2d(folder, frames=set(shown.tolist()))
        log.info("browser %s: 2D predictions of %d of the %d frames shown (%s)", seq, len(predicted), len(shown), folder)
    loaded = load_poses(poses)
    return build_browser(out, raw, loaded.track, rendered, artifacts.MAP.load(map_table), split_table, loaded.table,
                         test_areas, shown, predicted, params)
