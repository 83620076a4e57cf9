"""The label loss breakdown: with the true objects as the map, every loss has a known reason."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from xdmap import artifacts, labels
from xdmap.drive import RawDrive
from xdmap.mapping.quality import truth_elements
from xdmap.motion import PoseTrack, scan_at_reference
from xdmap.render.breakdown import REASONS, breakdown, distance_table, loss_table, object_table
from xdmap.render.labelset import SequenceLabels, load_labels, write_labels
from xdmap.render.xdmap_labels import LabelParams, render_xdmap

VARIANT = "xdmap_r50_f10_mc"


def truth_map(drive: RawDrive) -> pd.DataFrame:
    """The drive's true poles, traffic lights and signs as map rows (element id = truth instance)."""
    rows = []
    for _, o in truth_elements(drive.truth_objects()).iterrows():
        row = {c: np.nan for c in artifacts.MAP.names}
        row.update(element=int(o["truth_instance"]), shape=o["shape"], x=o["x"], y=o["y"], z=o["z"],
                   height=o["height"], n_detections=0, n_views=0, n_visible=0, n_points=0, n_rays=0, facing="", detections=[],
                   **{"class": int(o["label"])})
        if o["shape"] == "cylinder":
            row.update(radius=o["radius"], tilt_x=0.0, tilt_y=0.0)
        else:
            row.update(width=o["width"], yaw=o["yaw"])
        rows.append(row)
    return artifacts.MAP.conform(pd.DataFrame(rows))


def _render(drive: RawDrive, track: PoseTrack, table: pd.DataFrame, frames: np.ndarray) -> SequenceLabels:
    sem, inst, sem0, psem, pinst, offsets = [], [], [], [], [], [0]
    for f in frames:
        xyz = scan_at_reference(drive, int(f), track, True)
        T = track.at(np.array([drive.trigger_time(int(f))]))[0] @ drive.meta.T_vehicle_lidar
        out = render_xdmap(xyz, T, table, drive.meta.lidar, 50.0)
        sem.append(out.semantic), inst.append(out.instance), sem0.append(out.semantic_undilated)
        psem.append(out.point_semantic), pinst.append(out.point_instance)
        offsets.append(offsets[-1] + len(out.point_semantic))
    return SequenceLabels(VARIANT, drive.meta.sequence, frames.astype(np.int64), np.stack(sem), np.stack(inst),
                          np.stack(sem0), np.array(offsets, np.int64), psem, pinst)


@pytest.fixture(scope="module")
def scene(ci_drive):
    drive = RawDrive.open(ci_drive)
    t, T = RawDrive.poses_matrix(drive.truth_poses())
    track = PoseTrack(t, T, margin_s=0.1)
    return drive, track, truth_map(drive), drive.frames["frame"].to_numpy()[10:40:3]


def _losses(scene, table):
    drive, track, _, frames = scene
    element_of = {int(e): int(e) for e in truth_map(drive)["element"]}
    return breakdown(drive, _render(drive, track, table, frames), table, element_of, track, LabelParams())


def test_a_missing_or_shortened_element_loses_its_pixels_to_that_reason(scene):
    drive, track, table, frames = scene
    _, full = _losses(scene, table)
    truth = full[full["reason"] == ""].groupby("truth_instance")["pixels"].sum()
    lost = full[full["reason"] != ""].groupby("truth_instance")["pixels"].sum().reindex(truth.index, fill_value=0)
    poles = table[(table["class"] == labels.POLE) & (table["height"] > 4.0)]["element"]
    seen = [int(e) for e in poles if truth.get(int(e), 0) >= 20]
    assert len(seen) >= 2, "the ci drive sees at least two tall poles in these frames"
    # the true map labels almost every pixel of these poles (what it loses has a named reason)
    assert (lost[seen] <= 0.1 * truth[seen]).all()
    assert set(full["reason"]) <= {"", *REASONS}
    gone, short = seen[0], seen[1]
    edited = table[table["element"] != gone].copy()
    edited.loc[edited["element"] == short, "height"] *= 0.4
    _, losses = _losses(scene, edited)
    by = losses[losses["reason"] != ""].pivot_table(index="truth_instance", columns="reason", values="pixels",
                                                    aggfunc="sum", fill_value=0)
    # the removed pole: its pixels lost, each to "not mapped" (a neighbour's rim may keep a few)
    assert by.loc[gone, "not mapped"] == by.loc[gone].sum() >= 0.9 * truth[gone]
    # the shortened pole: its upper pixels are lost, nearly all to "height"
    extra = by.loc[short].sum() - lost.get(short, 0)
    assert extra > 0 and by.loc[short, "height"] >= 0.9 * extra


def test_breakdown_tables_sum_to_the_truth(scene):
    drive, track, table, frames = scene
    distance, losses = _losses(scene, table)
    by_reason = loss_table(losses)
    for name, part in by_reason.groupby("class"):
        assert np.isclose(part["pixel_share"].sum(), 100.0) and np.isclose(part["point_share"].sum(), 100.0)
        d3 = distance_table(distance).query("kind == '3d' and `class` == @name")
        assert d3["truth"].sum() == part["points"].sum()
    top = object_table(losses, top=3)
    assert len(top) <= 3 and (top["lost_pixels"].diff().dropna() <= 0).all()


def test_labels_rendered_in_parts_and_joined_are_the_one_piece_bytes(scene, tmp_path):
    from xdmap.render.sequence import joined_parts, label_frames, render_frames
    from xdmap.split import TEST, split_sequence
    from xdmap.variants import Variant

    drive, track, table, _ = scene
    poses = drive.truth_poses()
    split = split_sequence(drive.meta.sequence, "tiny", poses, [], 100.0, eval_every=5)
    split.loc[split.index[-10:], ["split", "evaluate"]] = [TEST, True]  # evaluated test frames are rendered too
    empty = artifacts.DETECTIONS.conform(pd.DataFrame(columns=artifacts.DETECTIONS.names))
    variant, shape = Variant.parse("xdmap_r50_f2_mc"), drive.meta.lidar.shape
    args = (drive, variant, table, empty, track, split)

    def write(path, frames):
        return write_labels(path, variant.name, drive.meta.sequence, shape, frames)

    whole = tmp_path / "whole.npz"
    n = write(whole, render_frames(*args))
    assert n == len(label_frames(drive, variant, split)) >= 20
    parts = [tmp_path / f"{k + 1}-of-3.npz" for k in range(3)]
    for k, path in enumerate(parts):
        write(path, render_frames(*args, part=(k, 3)))
    assert sum(len(load_labels(p).frames) for p in parts) == n
    write(tmp_path / "joined.npz", joined_parts(drive, variant, split, parts[::-1]))  # any order of parts
    assert (tmp_path / "joined.npz").read_bytes() == whole.read_bytes()
    with pytest.raises(artifacts.ArtifactError, match=r"field 'frames'.*in one of 2 parts.*missing \[0"):
        write(tmp_path / "short.npz", joined_parts(drive, variant, split, parts[1:]))
    with pytest.raises(artifacts.ArtifactError, match=r"field 'frames'"):
        write(tmp_path / "twice.npz", joined_parts(drive, variant, split, [*parts, parts[0]]))
    with pytest.raises(artifacts.ArtifactError, match="variant"):
        write(tmp_path / "other.npz", joined_parts(drive, Variant.parse("xdmap_r50_f10_mc"), split, parts))
    assert not any(p.name.startswith(("short", "twice", "other")) for p in tmp_path.iterdir())


def test_an_empty_map_file_is_not_rendered_unless_the_config_accepts_it(scene):
    """A map.parquet without elements (e.g. one emptied by hand) would label every frame background:
    render_labels refuses it for XD-MAP variants; the baselines do not read the map."""
    from xdmap.mapping.empty import EmptyMapError
    from xdmap.render.sequence import RenderParams, render_frames
    from xdmap.split import TEST, split_sequence
    from xdmap.variants import Variant

    drive, track, table, _ = scene
    split = split_sequence(drive.meta.sequence, "tiny", drive.truth_poses(), [], 100.0, eval_every=5)
    split.loc[split.index[-10:], ["split", "evaluate"]] = [TEST, True]
    empty, no_map = artifacts.DETECTIONS.empty(), table.iloc[:0]
    with pytest.raises(EmptyMapError, match=r"labels xdmap_r50_f2_mc: map: the map has no element"):
        next(render_frames(drive, Variant.parse("xdmap_r50_f2_mc"), no_map, empty, track, split))
    _, labels = next(render_frames(drive, Variant.parse("xdmap_r50_f2_mc"), no_map, empty, track, split,
                                   RenderParams(allow_empty_map=True)))
    assert not labels.semantic.any()
    next(render_frames(drive, Variant.parse("b1_r50_f10_mc"), no_map, empty, track, split))
