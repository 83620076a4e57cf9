"""Typed artifacts: round trips, the identity every file records, and named errors for files of
another kind, a wrong or missing column or array, a corrupt or missing file."""

from __future__ import annotations

import hashlib
import zipfile

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from xdmap import artifacts, io
from xdmap.artifacts import ArtifactError
from xdmap.learn import checkpoint
from xdmap.metrics.panoptic import PanopticQuality
from xdmap.metrics.semantic import ConfusionMatrix
from xdmap.poses.table import load_poses
from xdmap.render.inputs import NetworkInputs, load_inputs, save_inputs, write_inputs
from xdmap.render.labelset import FrameLabels, SequenceLabels, load_labels, save_labels, write_labels
from xdmap.render.quality import CONFUSIONS, LabelQuality, load_label_quality, save_label_quality


def _poses(n: int = 4) -> pd.DataFrame:
    table = pd.DataFrame({name: np.zeros(n) for name in artifacts.POSES.names})
    table["frame"], table["t"], table["qw"] = np.arange(n), 0.1 * np.arange(n), 1.0
    table["x"] = np.arange(n) * 1.5
    for name in ("sigma_x", "sigma_y", "sigma_z", "sigma_roll", "sigma_pitch", "sigma_yaw"):
        table[name] = 0.01
    table["motion"] = ["start"] + ["lidar"] * (n - 1)
    return artifacts.POSES.conform(table)


def _md5(path) -> str:
    return hashlib.md5(path.read_bytes()).hexdigest()


def test_a_table_round_trips_with_its_identity_and_the_same_bytes(tmp_path):
    a, b = tmp_path / "a.parquet", tmp_path / "b.parquet"
    artifacts.POSES.save(a, _poses(), sequence="s1")
    artifacts.POSES.save(b, _poses(), sequence="s1")
    assert _md5(a) == _md5(b)
    pd.testing.assert_frame_equal(artifacts.POSES.load(a, sequence="s1"), _poses())
    poses = load_poses(a)
    assert poses.sequence == "s1" and np.allclose(poses.track.at(np.array([0.15]))[0][0, 3], 2.25)
    assert artifacts.load_tables(artifacts.POSES, [a])["s1"]["x"].tolist() == [0.0, 1.5, 3.0, 4.5]


@pytest.mark.parametrize("change, message", [
    (lambda t: t.drop(columns=["sigma_x"]), "field 'sigma_x': expected the poses columns"),
    (lambda t: t.assign(extra=1.0), "field 'extra': expected the poses columns"),
    (lambda t: t.assign(frame=["a", "b", "c", "d"]), "field 'columns': expected values of the types"),
])
def test_a_table_that_breaks_its_schema_is_not_written(tmp_path, change, message):
    path = tmp_path / "poses.parquet"
    with pytest.raises(ArtifactError, match=message):
        artifacts.POSES.save(path, change(_poses()), sequence="s1")
    assert not path.exists() and not list(tmp_path.iterdir())  # nothing half-written


def test_reading_names_the_file_and_the_field(tmp_path):
    path = tmp_path / "poses.parquet"
    artifacts.POSES.save(path, _poses(), sequence="s1")
    with pytest.raises(ArtifactError, match=r"poses.parquet: field 'artifact': expected a map artifact, found 'poses'"):
        artifacts.MAP.load(path)
    with pytest.raises(ArtifactError, match="field 'sequence': expected 's2', found 's1'"):
        artifacts.POSES.load(path, sequence="s2")
    # written by hand: a table without the record, one column of another type, one missing
    pq.write_table(pa.Table.from_pandas(_poses(), preserve_index=False), path)
    with pytest.raises(ArtifactError, match="field 'artifact': expected a poses artifact, found 'no xdmap record'"):
        artifacts.POSES.load(path)
    arrow = pa.Table.from_pandas(_poses().assign(t=np.arange(4, dtype=np.int64)), preserve_index=False)
    pq.write_table(arrow.replace_schema_metadata({b"xdmap": b'{"artifact": "poses", "sequence": "s1"}'}), path)
    with pytest.raises(ArtifactError, match="field 't': expected type double, found int64"):
        artifacts.POSES.load(path)
    arrow = pa.Table.from_pandas(_poses().drop(columns=["qw"]), preserve_index=False)
    pq.write_table(arrow.replace_schema_metadata({b"xdmap": b'{"artifact": "poses", "sequence": "s1"}'}), path)
    with pytest.raises(ArtifactError, match="field 'qw': expected a column of type double, found no such column"):
        artifacts.POSES.load(path)
    path.write_bytes(b"not parquet")
    with pytest.raises(ArtifactError, match="field 'file': expected a Parquet poses table"):
        artifacts.POSES.load(path)
    with pytest.raises(ArtifactError, match="missing.parquet: field 'file': expected a poses table.*no such file"):
        artifacts.POSES.load(tmp_path / "missing.parquet")


def test_poses_with_bad_values_are_refused(tmp_path):
    path = tmp_path / "poses.parquet"
    artifacts.POSES.save(path, _poses().assign(t=[0.0, 0.2, 0.1, 0.3]), sequence="s1")
    with pytest.raises(ArtifactError, match="field 't': expected strictly increasing times"):
        load_poses(path)
    artifacts.POSES.save(path, _poses().assign(x=[0.0, np.nan, 1.0, 2.0]), sequence="s1")
    with pytest.raises(ArtifactError, match="expected finite values"):
        load_poses(path)


def _flip_a_bit_of(path, value: float) -> None:
    """Flip one bit inside the stored bytes of ``value`` (in a data or dictionary page)."""
    raw = bytearray(path.read_bytes())
    k = raw.find(np.float64(value).tobytes())
    assert k > 0, "the value's bytes are not in the file"
    raw[k + 2] ^= 0x01
    path.write_bytes(bytes(raw))


def test_a_flipped_bit_in_a_parquet_page_is_caught(tmp_path):
    """Every Parquet result and drive table carries a CRC per page, verified on read: a one-bit
    flip fails the read, naming the file, instead of changing a value by a little."""
    from xdmap.drive.format import DriveError
    from xdmap.drive.validate import read_parquet

    path = tmp_path / "poses.parquet"
    artifacts.POSES.save(path, _poses().assign(x=[0.0, 1.2345678, 2.0, 3.0]), sequence="s1")
    assert load_poses(path).table["x"].iloc[1] == 1.2345678
    _flip_a_bit_of(path, 1.2345678)
    with pytest.raises(ArtifactError, match="poses.parquet: field 'file': expected a Parquet poses table "
                                            r"\(every page's checksum intact\).*CRC checksum verification failed"):
        load_poses(path)
    table = pd.DataFrame({"t": [0.0, 0.1], "x": [9.87654321, 1.0]})
    io.save_parquet(tmp_path / "gnss.parquet", table)
    _flip_a_bit_of(tmp_path / "gnss.parquet", 9.87654321)
    with pytest.raises(DriveError, match="gnss.parquet: field '<file>': expected a readable Parquet table "
                                         r"\(every page's checksum intact\)"):
        read_parquet(tmp_path, "gnss.parquet")


def test_a_map_of_another_sequence_is_refused(tmp_path):
    """ci_b's map copied over ci_a's: the reader is told the sequence it expects (every script
    tells it, tests/test_structure.py) and refuses the other, naming the file."""
    path = tmp_path / "ci_a" / "map.parquet"
    path.parent.mkdir()
    artifacts.MAP.save(path, artifacts.MAP.empty(), sequence="ci_b")
    with pytest.raises(ArtifactError, match=f"{path}: field 'sequence': expected 'ci_a', found 'ci_b'"):
        artifacts.MAP.load(path, sequence="ci_a")
    artifacts.POSES.save(tmp_path / "poses.parquet", _poses(), sequence="ci_b")
    with pytest.raises(ArtifactError, match="field 'sequence': expected 'ci_a', found 'ci_b'"):
        load_poses(tmp_path / "poses.parquet", sequence="ci_a")


def _map_rows() -> pd.DataFrame:
    """A valid map: one pole (cylinder) and one sign (rectangle)."""
    rows = [{c: np.nan for c in artifacts.MAP.names} | dict(element=k + 1, facing="", detections=[1, 2, 3],
                                                            n_detections=3, n_views=3, n_visible=4, n_points=9, n_rays=4,
                                                            **row)
            for k, row in enumerate([
                {"class": 1, "shape": "cylinder", "x": 1.0, "y": 2.0, "z": 0.0, "radius": 0.1, "height": 3.0,
                 "tilt_x": 0.0, "tilt_y": 0.0},
                {"class": 3, "shape": "rectangle", "x": 5.0, "y": 2.0, "z": 2.0, "width": 0.6, "height": 0.8,
                 "yaw": 1.0}])]
    return artifacts.MAP.conform(pd.DataFrame(rows, columns=artifacts.MAP.names))


def _write_unchecked(path, artifact, table: pd.DataFrame, **keys: str) -> None:
    """``table`` written as ``artifact`` with its identity but without the value rules: a file
    edited by hand or by another tool."""
    import json

    arrow = pa.Table.from_pandas(table[artifact.names], schema=artifact.schema, preserve_index=False)
    meta = {artifacts.core._META: json.dumps({"artifact": artifact.kind, **keys}, sort_keys=True).encode()}
    pq.write_table(arrow.replace_schema_metadata(meta), path)


MAP_VALUE_CASES = {
    "NaN height": (lambda t: t.assign(height=[np.nan, 0.8]), "height", "row 0 (element 1): nan"),
    "inf height of a plate": (lambda t: t.assign(height=[3.0, np.inf]), "height", "row 1 (element 2): inf"),
    "radius 0 on every cylinder": (lambda t: t.assign(radius=[0.0, np.nan]), "radius", "row 0 (element 1)"),
    "a plate of width 0": (lambda t: t.assign(width=[np.nan, 0.0]), "width", "for every plate"),
    "an unknown shape": (lambda t: t.assign(shape=["cylinder", "hexagon"]), "shape", "'hexagon'"),
    "an unknown class": (lambda t: t.assign(**{"class": np.array([1, 7], np.uint8)}), "class", "row 1"),
    "a position not finite": (lambda t: t.assign(x=[np.nan, 5.0]), "x", "a finite value (m)"),
}


@pytest.mark.parametrize("case", MAP_VALUE_CASES, ids=list(MAP_VALUE_CASES))
def test_map_values_are_checked_on_save_and_on_read(tmp_path, case):
    mutate, field, fragment = MAP_VALUE_CASES[case]
    bad = artifacts.MAP.conform(mutate(_map_rows()))
    path = tmp_path / "map.parquet"
    with pytest.raises(ArtifactError, match=f"field '{field}'") as info:
        artifacts.MAP.save(path, bad, sequence="s1")
    assert fragment in str(info.value) and not path.exists()
    _write_unchecked(path, artifacts.MAP, bad, sequence="s1")
    with pytest.raises(ArtifactError, match=f"{path}: field '{field}'"):
        artifacts.MAP.load(path, sequence="s1")
    artifacts.MAP.save(path, _map_rows(), sequence="s1")  # the valid map passes both ways
    assert len(artifacts.MAP.load(path, sequence="s1")) == 2


def test_pose_values_are_checked_on_read(tmp_path):
    path = tmp_path / "poses.parquet"
    _write_unchecked(path, artifacts.POSES, _poses().assign(qw=[1.0, 1.01, 1.0, 1.0]), sequence="s1")
    with pytest.raises(ArtifactError, match="field 'quaternion_norm': expected unit quaternions.*row 1 \\(frame 1\\)"):
        load_poses(path)
    _write_unchecked(path, artifacts.POSES, _poses().assign(sigma_yaw=0.0), sequence="s1")
    with pytest.raises(ArtifactError, match="field 'sigma_yaw': expected a finite stated sigma > 0"):
        load_poses(path)


def test_a_sequence_column_must_agree_with_the_identity(tmp_path):
    split = pd.DataFrame({"sequence": ["s1", "s2"], "city": "c", "frame": [0, 1], "t": [0.0, 0.1], "x": 0.0, "y": 0.0,
                          "split": "train", "area": "", "evaluate": False})
    with pytest.raises(ArtifactError, match="field 'sequence': expected 's1' in every row"):
        artifacts.SPLIT.save(tmp_path / "split.parquet", split, sequence="s1")
    with pytest.raises(ArtifactError, match="field 'sequence': expected 's1' in every row"):
        artifacts.SPLIT.save(tmp_path / "split.parquet", split.assign(sequence="s2"), sequence="s1")
    with pytest.raises(ArtifactError, match="identity"):
        artifacts.SPLIT.save(tmp_path / "split.parquet", split.assign(sequence="s1"))


def test_pairing_by_name_refuses_a_sequence_twice(tmp_path):
    for name in ("a", "b"):
        artifacts.POSES.save(tmp_path / f"{name}.parquet", _poses(), sequence="s1")
    with pytest.raises(ArtifactError, match="each sequence once"):
        artifacts.load_tables(artifacts.POSES, [tmp_path / "a.parquet", tmp_path / "b.parquet"])


def _labels(sequence="s1") -> SequenceLabels:
    sem = np.zeros((2, 3, 4), np.uint8)
    sem[0, 1, 1] = 1
    return SequenceLabels("xdmap_r50_f10_mc", sequence, np.array([3, 8]), sem, sem.astype(np.uint32),
                                    sem, np.array([0, 2, 5]), [np.arange(2, dtype=np.uint8), np.arange(2, 5, dtype=np.uint8)],
                                    [np.zeros(2, np.uint32), np.zeros(3, np.uint32)])


def test_labels_round_trip_with_their_variant_and_sequence(tmp_path):
    path = tmp_path / "labels.npz"
    save_labels(path, _labels())
    again = tmp_path / "again.npz"
    save_labels(again, _labels())
    assert _md5(path) == _md5(again)
    loaded = load_labels(path, variant="xdmap_r50_f10_mc")
    assert (loaded.variant, loaded.sequence, loaded.frames.tolist()) == ("xdmap_r50_f10_mc", "s1", [3, 8])
    assert loaded.points(1)[0].tolist() == [2, 3, 4] and loaded.index(8) == 1
    with pytest.raises(ArtifactError, match="field 'variant': expected 'b1_r50_f10_mc'"):
        load_labels(path, variant="b1_r50_f10_mc")
    with pytest.raises(ArtifactError, match="expected a inputs artifact, found 'labels'"):
        load_inputs(path)
    with pytest.raises(ValueError, match="arrays disagree"):
        SequenceLabels("v", "s", np.array([1]), *[np.zeros((2, 3, 4), np.uint8)] * 3, np.array([0, 1]),
                                 [np.zeros(1, np.uint8)], [np.zeros(1, np.uint32)])


def test_an_archive_with_a_wrong_array_is_refused(tmp_path):
    from xdmap import io

    path = tmp_path / "labels.npz"
    save_labels(path, _labels())
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    assert sorted(arrays)[:3] == ["_artifact", "frames", "instance/000000"]  # one member per frame
    io.save_npz(path, **{**arrays, "semantic/000001": arrays["semantic/000001"].astype(np.int64)})
    loaded = load_labels(path)  # a frame is checked when it is read
    assert loaded.semantic[0][1, 1] == 1
    with pytest.raises(ArtifactError, match=r"field 'semantic/000001': expected uint8 of shape \(3, 4\), found int64"):
        loaded.semantic[1]
    io.save_npz(path, **{**arrays, "point_instance/000001": np.zeros(4, np.uint32)})
    with pytest.raises(ArtifactError, match=r"field 'point_instance/000001': expected uint32 of shape \(3,\)"):
        load_labels(path).points(1)
    io.save_npz(path, **{k: v for k, v in arrays.items() if k != "semantic_undilated/000001"})
    with pytest.raises(ArtifactError, match="field 'semantic_undilated/000001': expected frame 1's uint8 array.*no such"):
        load_labels(path)
    io.save_npz(path, **{k: v for k, v in arrays.items() if k != "point_offsets"})
    with pytest.raises(ArtifactError, match="field 'point_offsets': expected a int64 array.*no such array"):
        load_labels(path)
    io.save_npz(path, **{**arrays, "point_offsets": np.array([0, 3, 2])})
    with pytest.raises(ArtifactError, match="field 'point_offsets': expected 3 non-decreasing offsets"):
        load_labels(path)
    path.write_bytes(b"PK garbage")
    with pytest.raises(ArtifactError, match="field 'file': expected a readable NPZ labels archive"):
        load_labels(path)


def test_a_corrupt_frame_is_named_when_it_is_read(tmp_path):
    path = tmp_path / "labels.npz"
    save_labels(path, _labels())
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo("semantic/000001.npy")
    data = bytearray(path.read_bytes())
    start = info.header_offset + 30 + len(info.filename) + len(info.extra)  # the local header, then the data
    data[start:start + info.compress_size] = bytes(info.compress_size)  # zeros: not a deflate stream
    path.write_bytes(bytes(data))
    loaded = load_labels(path)
    assert loaded.semantic[0].shape == (3, 4)
    with pytest.raises(ArtifactError, match="labels.npz: field 'semantic/000001': expected a readable uint8 array"):
        loaded.semantic[1]


def test_labels_and_inputs_stream_to_the_same_bytes_as_in_memory(tmp_path):
    """write_labels takes frames one at a time from a generator (a render streams them); the
    archive equals save_labels' of the same labels held in memory, and a loaded one is read
    frame by frame (FrameStack) with the same values."""
    labels = _labels()
    streamed = tmp_path / "streamed.npz"
    n = write_labels(streamed, labels.variant, labels.sequence, (3, 4),
                               ((f, labels.frame_labels(k)) for k, f in enumerate(labels.frames)))
    save_labels(tmp_path / "memory.npz", labels)
    assert n == 2 and _md5(streamed) == _md5(tmp_path / "memory.npz")
    loaded = load_labels(streamed)
    assert isinstance(loaded.semantic, artifacts.FrameStack) and loaded.semantic.shape == (2, 3, 4)
    assert all(np.array_equal(a, b) for a, b in zip(loaded.semantic, labels.semantic))
    assert loaded.point_counts.tolist() == [2, 3] and loaded.points(0)[0].tolist() == [0, 1]
    with pytest.raises(IndexError):
        loaded.semantic[2]
    bad = FrameLabels(*(np.asarray(getattr(labels.frame_labels(0), n)) for n in
                                  ("semantic", "instance", "semantic_undilated", "point_semantic")),
                                np.zeros(2, np.int64))
    with pytest.raises(ValueError, match="point_instance is int64 of shape \\(2,\\) \\(expected uint32"):
        write_labels(tmp_path / "bad.npz", "v", "s", (3, 4), [(0, bad)])
    assert not (tmp_path / "bad.npz").exists() and not list(tmp_path.glob(".bad.npz*"))

    ch = np.arange(2 * 5 * 3 * 4).reshape(2, 5, 3, 4).astype(np.float16)
    valid = ch[:, 0] > 10
    inputs = NetworkInputs.from_frames("s1", True, (5, 3, 4), [(4, ch[0], valid[0]), (9, ch[1], valid[1])])
    path = tmp_path / "inputs.npz"
    save_inputs(path, inputs)
    again = load_inputs(path, sequence="s1", mc="mc")
    assert again.frames.tolist() == [4, 9] and again.channels.shape == (2, 5, 3, 4) and again.valid.shape == (2, 3, 4)
    assert np.array_equal(again.channels[1], ch[1]) and np.array_equal(again.valid[0], valid[0])
    with pytest.raises(ValueError, match="valid is float16"):
        write_inputs(tmp_path / "bad.npz", "s1", True, (5, 3, 4), [(4, ch[0], ch[0, 0])])


def test_loaded_frames_are_read_one_at_a_time(tmp_path):
    """Peak memory of reading a loaded archive frame by frame is one frame's, not the sequence's."""
    import tracemalloc

    H, W, F = 64, 512, 40
    rng = np.random.default_rng(0)
    frame = FrameLabels(rng.integers(0, 4, (H, W), dtype=np.uint8), np.zeros((H, W), np.uint32),
                                  np.zeros((H, W), np.uint8), np.zeros(H * W, np.uint8), np.zeros(H * W, np.uint32))
    path = tmp_path / "labels.npz"
    write_labels(path, "v", "s", (H, W), ((f, frame) for f in range(F)))
    per_frame = 6 * H * W + 5 * H * W
    tracemalloc.start()
    loaded = load_labels(path)
    total = sum(int(loaded.semantic[k].sum()) + len(loaded.points(k)[1]) + int(loaded.instance[k].max())
                for k in range(F))
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert total == F * (int(frame.semantic.sum()) + H * W)
    assert peak < 4 * per_frame < F * per_frame / 8  # a few frames' worth at most


def test_records_round_trip_and_name_a_missing_field(tmp_path):
    path = tmp_path / "q.json"
    record = {"frames": 3, "length_m": 1.0, "ate_trans_rmse_m": 0.1, "rpe_pairs": 1, "rpe_trans_rmse_m": 0.01,
              "rpe_rot_rmse_deg": 0.02, "median_sigma_xy_m": float("nan")}
    artifacts.POSE_QUALITY.save(path, record, sequence="s1")
    keys, loaded = artifacts.POSE_QUALITY.load_keyed(path)
    assert keys == {"sequence": "s1"} and loaded["frames"] == 3 and np.isnan(loaded["median_sigma_xy_m"])
    with pytest.raises(ArtifactError, match="field 'rpe_pairs': expected the pose_quality fields"):
        artifacts.POSE_QUALITY.save(path, {k: v for k, v in record.items() if k != "rpe_pairs"}, sequence="s1")
    path.write_text("{broken")
    with pytest.raises(ArtifactError, match="q.json: field 'file': expected a JSON pose_quality record"):
        artifacts.POSE_QUALITY.load(path)


def test_label_quality_round_trips_and_pools_by_summing_counts(tmp_path):
    def quality(tp):
        cm = ConfusionMatrix().accumulate(np.array([1] * tp + [0]), np.array([1] * (tp + 1)))
        pq = PanopticQuality()
        pq.tp[1], pq.iou_sum[1] = tp, 0.8 * tp
        return LabelQuality({name: cm for name in CONFUSIONS}, pq)

    path = tmp_path / "quality.json"
    save_label_quality(path, quality(3), "xdmap_r50_f10_mc", "s1")
    keys, loaded = load_label_quality(path)
    assert keys == {"variant": "xdmap_r50_f10_mc", "sequence": "s1"}
    assert loaded.confusion["cm3d"].counts[1, 1] == 3 and loaded.panoptic.tp[1] == 3
    pooled = LabelQuality.pooled([loaded, quality(5)])
    assert pooled.confusion["cm2d"].counts[1, 1] == 8 and pooled.confusion["cm2d"].counts[1, 0] == 2
    assert pooled.panoptic.tp[1] == 8 and pooled.panoptic.iou_sum[1] == pytest.approx(6.4)


def test_a_city_folder_loads_without_a_config(ci_config, tmp_path):
    from xdmap.sim.city import City
    from xdmap.sim.drive import city_from_config

    city = city_from_config("tiny", ci_config)
    city.save(tmp_path / "tiny")
    loaded = City.load(tmp_path / "tiny")
    assert loaded.name == "tiny" and loaded.params == city.params
    pd.testing.assert_frame_equal(loaded.objects, city.objects)
    assert all(np.array_equal(loaded.polylines[e], p) for e, p in city.polylines.items())
    (tmp_path / "tiny" / "city.yaml").write_text("artifact: city\nname: tiny\nparams: {nx: 3}\n")
    with pytest.raises(ArtifactError, match="city.yaml: field 'params': expected every CityParams field"):
        City.load(tmp_path / "tiny")


@pytest.mark.parametrize("name, load", [
    ("poses.parquet", lambda p: load_poses(p)),
    ("map.parquet", lambda p: artifacts.MAP.load(p)),
    ("pose_quality.json", lambda p: artifacts.POSE_QUALITY.load(p)),
    ("labels.npz", lambda p: load_labels(p)),
    ("inputs.npz", lambda p: load_inputs(p)),
    ("model.pt", lambda p: checkpoint.read_model(p)),
])
def test_a_directory_where_a_result_file_belongs_is_refused(tmp_path, name, load):
    """Snakemake takes a folder standing at an output's path as made, and Parquet would read it as
    a dataset: the reader must refuse it, naming the file and what stands there."""
    folder = tmp_path / name
    folder.mkdir()
    pq.write_table(pa.Table.from_pandas(_poses(), preserve_index=False), folder / "part-0.parquet")
    with pytest.raises(ArtifactError, match=f"{name}: field 'file': expected .*, found a directory"):
        load(folder)
