"""Result files as typed artifacts: each file's schema, its one writer and its one reader.

Every result a rule writes and another reads goes through this module; scripts never open a
result file by hand. A file records what it is and whose it is (Parquet schema metadata,
an ``_artifact`` entry in NPZ, an ``artifact`` field in JSON): ``{"artifact": kind,
"sequence": ..., ...}``. Readers check the kind, the identity asked for, every column or
array with its type, and raise ArtifactError naming the file, the field, what was expected
and what was found. Aggregating rules pair their inputs by that recorded identity
(:func:`by_sequence`), never by position.

| file (under results/)                 | writer                     | reader                     |
|---------------------------------------|----------------------------|----------------------------|
| config.yaml                           | save_config                | (people; config.load_config) |
| cities/{city}/                        | save_city                  | load_city                  |
| {seq}/import.json (imported drives)   | KITTI360_IMPORT.save       | KITTI360_IMPORT.load       |
| {seq}/drive_summary.json              | DRIVE_SUMMARY.save         | DRIVE_SUMMARY.load         |
| {seq}/detections.parquet              | DETECTIONS.save            | DETECTIONS.load            |
| {seq}/poses.parquet                   | POSES.save                 | load_poses                 |
| {seq}/pose_quality.json               | POSE_QUALITY.save          | POSE_QUALITY.load          |
| {seq}/split.parquet                   | SPLIT.save                 | SPLIT.load                 |
| split_check.json                      | SPLIT_CHECK.save           | SPLIT_CHECK.load           |
| {seq}/odometry/{i}-of-{n}.parquet     | ODOMETRY_STEPS.save        | load_tables(..., key="chunk") |
| {seq}/map.parquet                     | MAP.save                   | MAP.load                   |
| {seq}/map_rejected.parquet            | REJECTED.save              | REJECTED.load              |
| maps/{city}/map.parquet, map_rejected.parquet (mapping.scope: city) | CITY_MAP.save, CITY_REJECTED.save | CITY_MAP.load, CITY_REJECTED.load |
| {seq}/map_quality_{counts,errors}.parquet | MAP_COUNTS.save, MAP_ERRORS.save | MAP_COUNTS.load, MAP_ERRORS.load |
| {seq}/reprojection.parquet            | REPROJECTION.save          | REPROJECTION.load          |
| labels/{variant}/{seq}/labels.npz     | write_labels (save_labels) | load_labels                |
| labels/{variant}/{seq}/quality.json   | save_label_quality         | load_label_quality         |
| inputs/{mc}/{seq}/inputs.npz          | write_inputs (save_inputs) | load_inputs                |
| models/{task}/{variant}/seed{k}/model.pt | learn.checkpoint.save_model | learn.checkpoint.read_model (learn.models.load) |
| models/{task}/{variant}/seed{k}/loss.csv | save_loss_curve         | (people, pandas)           |
| metrics/{task}/{variant}.json         | learn.checkpoint.save_model_metrics | learn.checkpoint.load_model_metrics |
| tables/*.csv, *.md, *.tex             | save_table, save_table_tex | (people, pandas)           |

End products in the formats of other tools have their writers beside the format:
``{seq}/map.ply`` (xdmap.mapping.export.save_ply), ``exports/{variant}/{seq}/``
(xdmap.render.export.export_labels; read back by xdmap.formats), ``predictions/{task}/{variant}/``
(xdmap.learn.predictions; COCO panoptic and SemanticKITTI, read back by xdmap.formats),
``figures/*.png`` (xdmap.plotting.save).
"""

from __future__ import annotations

import dataclasses
import json
import operator
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import yaml

from xdmap import io, tables
from xdmap.drive import RawDrive
from xdmap.geometry.primitives import PLATE_SHAPES
from xdmap.metrics.panoptic import PanopticQuality
from xdmap.metrics.semantic import ConfusionMatrix
from xdmap.motion import PoseTrack
from xdmap.sim.city import City, CityParams

_META = b"xdmap"
_NPZ_META = "_artifact"


class ArtifactError(ValueError):
    """A result file is missing, corrupt, of another kind, or breaks its schema."""

    def __init__(self, path: str | Path, field: str, expected: str, found: str | None = None):
        self.path, self.field, self.expected, self.found = str(path), field, expected, found
        super().__init__(f"{path}: field '{field}': expected {expected}" + (f", found {found}" if found is not None else ""))


def regular_file(path: str | Path, expected: str) -> Path:
    """``path`` if it is a regular file, else an ArtifactError saying what stands there. A folder
    left where a file belongs would otherwise be read as something else (Parquet reads a folder
    as a dataset) or make Snakemake take the output as made."""
    path = Path(path)
    if path.is_file():
        return path
    found = "a directory" if path.is_dir() else "no such file" if not path.exists() else "not a regular file"
    raise ArtifactError(path, "file", expected, found)


def check_keys(path, kind: str, keys: tuple[str, ...], found: dict, expect: dict) -> dict[str, str]:
    if found.get("artifact") != kind:
        raise ArtifactError(path, "artifact", f"a {kind} artifact", repr(found.get("artifact", "no xdmap record")))
    for key in keys:
        if not isinstance(found.get(key), str):
            raise ArtifactError(path, key, "the artifact's identity", repr(found.get(key)))
    for key, value in expect.items():
        if found.get(key) != value:
            raise ArtifactError(path, key, repr(value), repr(found.get(key)))
    return {key: found[key] for key in keys}


def _identity(path, kind: str, keys: tuple[str, ...], given: dict) -> dict:
    if set(given) != set(keys) or not all(isinstance(v, str) and v for v in given.values()):
        raise ArtifactError(path, "identity", f"{kind} keyed by {', '.join(keys)} (non-empty strings)", repr(given))
    return {"artifact": kind, **{k: given[k] for k in keys}}


# ---------------------------------------------------------------------------------- Parquet tables

_PANDAS = {pa.int64(): "int64", pa.int32(): "int32", pa.uint8(): "uint8", pa.uint32(): "uint32",
           pa.float32(): "float32", pa.float64(): "float64", pa.bool_(): "bool", pa.string(): "string"}


@dataclass(frozen=True)
class TableArtifact:
    """A Parquet table: columns (name, Arrow type) in order, identified by ``keys``."""

    kind: str
    columns: tuple[tuple[str, pa.DataType], ...]
    keys: tuple[str, ...] = ("sequence",)
    doc: str = ""
    values: Callable[[pd.DataFrame, Any], None] | None = None  # value rules, checked on save and on read

    @property
    def names(self) -> list[str]:
        return [name for name, _ in self.columns]

    @property
    def schema(self) -> pa.Schema:
        return pa.schema(list(self.columns))

    def conform(self, table: pd.DataFrame) -> pd.DataFrame:
        """The table's columns in schema order with their pandas dtypes (lists stay objects)."""
        out = table[self.names].copy()
        return out.astype({n: _PANDAS[t] for n, t in self.columns if t in _PANDAS})

    def empty(self) -> pd.DataFrame:
        return self.conform(pd.DataFrame({n: pd.Series([], dtype=object) for n in self.names}))

    def save(self, path: str | Path, table: pd.DataFrame, **keys: str) -> None:
        """Write ``table`` atomically, checked against the schema, with its identity."""
        identity = _identity(path, self.kind, self.keys, keys)
        missing = [n for n in self.names if n not in table.columns]
        extra = [c for c in table.columns if c not in self.names]
        if missing or extra:
            raise ArtifactError(path, (missing or extra)[0], f"the {self.kind} columns {self.names}",
                                f"missing {missing}, unexpected {extra}")
        for key in self.keys:
            if key in self.names and not (table[key] == keys[key]).all():
                raise ArtifactError(path, key, f"'{keys[key]}' in every row (the artifact's {key})",
                                    repr(sorted(set(table[key].astype(str)))[:5]))
        if self.values is not None:
            self.values(table, path)
        try:
            arrow = pa.Table.from_pandas(table[self.names], schema=self.schema, preserve_index=False)
        except (pa.ArrowException, TypeError, ValueError) as err:
            raise ArtifactError(path, "columns", f"values of the types {self.schema}", str(err)) from err
        arrow = arrow.replace_schema_metadata({**(arrow.schema.metadata or {}),
                                               _META: json.dumps(identity, sort_keys=True).encode()})
        with io.atomic_path(path) as tmp:
            pq.write_table(arrow, tmp, write_page_checksum=True)  # CRC-32 per page, verified on read

    def identity(self, path: str | Path, **expect: str) -> dict[str, str]:
        """The keys a file records (its kind and any ``expect``-ed key values checked)."""
        regular_file(path, f"a {self.kind} table (.parquet)")
        try:
            schema = pq.read_schema(path)
        except (pa.ArrowException, OSError) as err:
            raise ArtifactError(path, "file", f"a Parquet {self.kind} table", str(err)) from err
        return check_keys(path, self.kind, self.keys, _parquet_record(schema, path), expect)

    def load(self, path: str | Path, **expect: str) -> pd.DataFrame:
        """The table, checked: its kind, ``expect``-ed keys, every column and its type."""
        return self.load_keyed(path, **expect)[1]

    def load_keyed(self, path: str | Path, **expect: str) -> tuple[dict[str, str], pd.DataFrame]:
        """(the keys the file records, the table), checked as :meth:`load`."""
        regular_file(path, f"a {self.kind} table (.parquet)")
        try:
            arrow = pq.read_table(path, page_checksum_verification=True)
        except (pa.ArrowException, OSError) as err:  # a page whose CRC does not match: a flipped bit
            raise ArtifactError(path, "file", f"a Parquet {self.kind} table (every page's checksum intact)",
                                str(err)) from err
        keys = check_keys(path, self.kind, self.keys, _parquet_record(arrow.schema, path), expect)
        for name, typ in self.columns:
            if name not in arrow.schema.names:
                raise ArtifactError(path, name, f"a column of type {typ}", "no such column")
            if arrow.schema.field(name).type != typ:
                raise ArtifactError(path, name, f"type {typ}", str(arrow.schema.field(name).type))
        extra = [n for n in arrow.schema.names if n not in self.names]
        if extra:
            raise ArtifactError(path, extra[0], f"only the {self.kind} columns {self.names}", "an unexpected column")
        table = self.conform(arrow.to_pandas())
        if self.values is not None:
            self.values(table, path)
        return keys, table


def _first_bad(path, table: pd.DataFrame, bad: np.ndarray, field: str, expected: str, label: str = "") -> None:
    """An ArtifactError naming the first row where ``bad`` holds (and its ``label`` column's value)."""
    rows = np.flatnonzero(bad)
    if rows.size:
        i = int(rows[0])
        value = table[field].iat[i]
        value = value.item() if isinstance(value, np.generic) else value
        where = f"row {i}" + (f" ({label} {table[label].iat[i]})" if label else "")
        raise ArtifactError(path, field, expected, f"{rows.size} of {len(table)} rows, the first {where}: {value!r}")


def _map_values(table: pd.DataFrame, path) -> None:
    """A map's values: known classes and shapes, a finite position, and for a cylinder a positive
    finite radius and height and finite tilts, for a plate a positive finite width and height and a
    finite facing (a NaN height or a radius 0 would render nothing, or everything)."""
    from xdmap import labels

    _first_bad(path, table, ~table["class"].isin(labels.OBJECT_CLASSES).to_numpy(), "class",
               f"an object class {list(labels.OBJECT_CLASSES)}", "element")
    shapes = ("cylinder", *PLATE_SHAPES)
    _first_bad(path, table, ~table["shape"].isin(shapes).to_numpy(), "shape", f"one of {list(shapes)}", "element")
    for name in ("x", "y", "z"):
        _first_bad(path, table, ~np.isfinite(table[name].to_numpy(np.float64)), name, "a finite value (m)", "element")
    cylinder = (table["shape"] == "cylinder").to_numpy()
    for mask, names in ((cylinder, ("radius", "height")), (~cylinder, ("width", "height"))):
        for name in names:
            v = table[name].to_numpy(np.float64)
            _first_bad(path, table, mask & ~(np.isfinite(v) & (v > 0)), name,
                       f"a finite value > 0 (m) for every {'cylinder' if mask is cylinder else 'plate'}", "element")
    for mask, names in ((cylinder, ("tilt_x", "tilt_y")), (~cylinder, ("yaw",))):
        for name in names:
            _first_bad(path, table, mask & ~np.isfinite(table[name].to_numpy(np.float64)), name, "a finite value",
                       "element")


def _pose_values(table: pd.DataFrame, path) -> None:
    """Estimated poses: unit quaternions and finite stated sigmas > 0."""
    q = table[["qx", "qy", "qz", "qw"]].to_numpy(np.float64)
    norm = np.linalg.norm(q, axis=1)
    table = table.assign(quaternion_norm=norm)
    _first_bad(path, table, ~(np.abs(norm - 1.0) <= 1e-6), "quaternion_norm",
               "unit quaternions qx, qy, qz, qw (|q| = 1 within 1e-6)", "frame")
    for name in ("sigma_x", "sigma_y", "sigma_z", "sigma_roll", "sigma_pitch", "sigma_yaw"):
        v = table[name].to_numpy(np.float64)
        _first_bad(path, table, ~(np.isfinite(v) & (v > 0)), name, "a finite stated sigma > 0", "frame")


def _parquet_record(schema: pa.Schema, path) -> dict:
    raw = (schema.metadata or {}).get(_META)
    try:
        return json.loads(raw) if raw else {}
    except json.JSONDecodeError as err:
        raise ArtifactError(path, "artifact", "a JSON xdmap record in the Parquet metadata", str(err)) from err


def _columns(spec: dict[str, pa.DataType]) -> tuple[tuple[str, pa.DataType], ...]:
    return tuple(spec.items())


F64, I64, STR = pa.float64(), pa.int64(), pa.string()

DETECTIONS = TableArtifact("detections", _columns({
    "frame": I64, "detection": I64, "class": pa.uint8(), "score": pa.float32(),
    "height": pa.int32(), "width": pa.int32(), "rle": STR,
    "bbox_x": F64, "bbox_y": F64, "bbox_w": F64, "bbox_h": F64,
    "area": I64, "contours": pa.list_(pa.list_(pa.int32()))}),
    doc="""one row per instance mask: frame; detection id, unique within the sequence (0, 1, ... in
frame order); class 1 pole, 2 traffic light, 3 traffic sign; score in [0, 1]; height, width of
the image (px); rle: COCO compressed RLE counts (pycocotools); COCO bbox (px); area (pixels);
contours: outer boundary of each connected part, flat x0, y0, x1, y1, ...""")

POSES = TableArtifact("poses", _columns({
    "frame": I64, "t": F64, "x": F64, "y": F64, "z": F64, "qx": F64, "qy": F64, "qz": F64, "qw": F64,
    "sigma_x": F64, "sigma_y": F64, "sigma_z": F64, "sigma_roll": F64, "sigma_pitch": F64, "sigma_yaw": F64,
    "motion": STR, "icp_fitness": F64}),
    doc="""T_world_vehicle at each frame's trigger time; sigma_x/y/z: marginal 1-sigma of the
position in the world frame (m); sigma_roll/pitch/yaw: of the rotation about the body axes
(rad); motion: how the step from the previous frame was measured (start, lidar, wheel,
constant_velocity); icp_fitness: ICP inlier fraction of that step (NaN unless lidar).""", values=_pose_values)

SPLIT = TableArtifact("split", _columns({
    "sequence": STR, "city": STR, "frame": I64, "t": F64, "x": F64, "y": F64,
    "split": STR, "area": STR, "evaluate": pa.bool_()}),
    doc="""one row per frame of one sequence; x, y: estimated reference position (m); split:
train, test or buffer; area: the test area of a test or buffer frame ("" for train); evaluate:
the test frames that are scored (every n-th).""")

ODOMETRY_STEPS = TableArtifact("odometry_steps", _columns({
    "frame0": I64, "frame1": I64, "x": F64, "y": F64, "z": F64, "qx": F64, "qy": F64, "qz": F64, "qw": F64,
    "source": STR, "fitness": F64, "rmse_m": F64}),
    keys=("sequence", "chunk"),
    doc="""one row per odometry step of one chunk of a sequence (chunk: "i-of-n"): the motion
T_{v(frame0) v(frame1)} between consecutive frames as x, y, z, quaternion; source: lidar, wheel
or constant_velocity; fitness, rmse_m: the ICP's inlier fraction and RMSE (NaN unless lidar).""")

MAP = TableArtifact("map", _columns({
    "element": I64, "class": pa.uint8(), "shape": STR,
    "x": F64, "y": F64, "z": F64, "radius": F64, "height": F64, "width": F64, "yaw": F64,
    "tilt_x": F64, "tilt_y": F64,
    "n_detections": I64, "n_views": I64, "n_points": I64, "n_rays": I64, "rms_points_m": F64, "rms_rays_px": F64,
    "sigma_x": F64, "sigma_y": F64, "sigma_z": F64, "sigma_radius": F64, "sigma_height": F64, "sigma_width": F64,
    "sigma_yaw": F64, **{f"cost_{shape}": F64 for shape in PLATE_SHAPES},
    "facing": STR, "detections": pa.list_(I64)}),
    doc="""one row per element (world frame, m, rad; NaN where a shape has no such parameter):
cylinders (poles, traffic lights): x, y, z = axis foot, radius, height (foot to top), tilt_x/y
(m per m); plates (signs): x, y, z = centre, yaw = facing normal, width, height. Statistics:
detections, distinct frames (views), points and outline rays used; RMS of the point residuals
(m) and of the ray residuals (px); 1-sigma of the parameters; cost_<shape>: the robust cost of
each plate shape (the least wins); facing: what decided a sign's facing (post, post_points,
cameras; "" for cylinders); detections: the ids of its detections.""", values=_map_values)

REJECTED = TableArtifact("map_rejected", _columns({
    "candidate": I64, "class": pa.uint8(), "n_detections": I64, "n_views": I64, "n_points": I64,
    "x": F64, "y": F64, "z": F64, "reason": STR}),
    doc="candidates left out of the map, with the median of their points and the reason")

CITY_MAP = TableArtifact("city_map", MAP.columns + (("sequence", STR), ("object", I64)), keys=("city",),
                         doc="""the map of a city (mapping.scope: city, xdmap.mapping.city): every element of
every sequence's own map, in that sequence's frame, with its sequence and the city's object it is a
copy of (copies of one object in several sequences share it). A sequence's map.parquet is its view
(xdmap.mapping.city.sequence_view).""", values=_map_values)

CITY_REJECTED = TableArtifact("city_map_rejected", (("sequence", STR),) + REJECTED.columns, keys=("city",),
                              doc="every sequence's rejected candidates, as map_rejected, with their sequence")

MAP_COUNTS = TableArtifact("map_quality_counts", _columns({
    "sequence": STR, "class": STR, "frame": STR, "truth": I64, "elements": I64, "matched": I64, "matched_any": I64}),
    doc="per class and frame (local, global): truth instances considered, elements near the route, matched")

MAP_ERRORS = TableArtifact("map_quality_errors", _columns({
    "sequence": STR, "frame": STR, "element": I64, "truth_instance": I64, "class": I64, "position_m": F64,
    "radius_m": F64, "height_m": F64, "width_m": F64, "plate_height_m": F64, "facing_deg": F64, "shape_ok": F64,
    "shape": STR, "truth_shape": STR}),
    doc="per matched element and frame (local, global): its parameter errors against the truth")

REPROJECTION = TableArtifact("reprojection", _columns({
    "sequence": STR, "frame": I64, "truth_instance": I64, "element": I64, "pixels": I64,
    "iou_map": F64, "iou_detector": F64}),
    doc="per scored frame and visible true instance: IoU of the map's mask and of the detector's")

LABEL_DISTANCE = TableArtifact("label_distance", _columns({
    "variant": STR, "sequence": STR, "kind": STR, "bin": I64, "bin_m": F64, "ref": I64, "pred": I64, "count": I64}),
    keys=("variant", "sequence"),
    doc="""confusion counts of XD-MAP labels by distance: kind (2d, 2d_undilated, 3d), distance bin
(floor(horizontal distance / bin_m), the last open), reference and predicted class (-1: none)""")

LABEL_LOSSES = TableArtifact("label_losses", _columns({
    "variant": STR, "sequence": STR, "truth_instance": I64, "class": I64, "reason": STR, "pixels": I64,
    "points": I64}),
    keys=("variant", "sequence"),
    doc="""per truth instance and class: truth pixels and points under reason "", and those lost
to each reason of xdmap.render.breakdown.REASONS""")


def load_poses(path: str | Path, **expect: str) -> "Poses":
    """poses.parquet with its values checked (finite, strictly increasing times) and its track."""
    keys, table = POSES.load_keyed(path, **expect)
    if len(table) == 0:
        raise ArtifactError(path, "frame", "one row per frame", "no rows")
    values = table[["t", "x", "y", "z", "qx", "qy", "qz", "qw"]].to_numpy(np.float64)
    if not np.isfinite(values).all():
        raise ArtifactError(path, "t, x, y, z, qx, qy, qz, qw", "finite values", "NaN or infinity")
    if np.any(np.diff(table["t"].to_numpy()) <= 0):
        raise ArtifactError(path, "t", "strictly increasing times")
    return Poses(keys["sequence"], table)


@dataclass(frozen=True, eq=False)
class Poses:
    """A sequence's estimated poses (POSES rows) and their track for queries between frames."""

    sequence: str
    table: pd.DataFrame

    @property
    def track(self) -> PoseTrack:
        """Interpolates between frames; extrapolates up to one frame interval beyond the ends
        (the half sweeps of the first and last scans)."""
        t, T = RawDrive.poses_matrix(self.table)
        return PoseTrack(t, T, margin_s=float(np.median(np.diff(t))) if len(t) > 1 else 1.0)


def by_key(items: Iterable[tuple[str, Any]], key: str = "sequence") -> dict[str, Any]:
    """{value: item} from (value of ``key``, item) pairs, in their order; a value twice is an error."""
    out: dict[str, Any] = {}
    for value, item in items:
        if value in out:
            raise ArtifactError(value, key, f"each {key} once among the inputs", "twice")
        out[value] = item
    return out


def by_sequence(tables: Iterable[tuple[str, Any]]) -> dict[str, Any]:
    """{sequence: item} from (sequence, item) pairs, in their order; a sequence twice is an error."""
    return by_key(tables, "sequence")


def load_tables(artifact: TableArtifact, paths: Iterable[str | Path], key: str = "sequence",
                **expect: str) -> dict[str, pd.DataFrame]:
    """{value of ``key``: table} of several files of one artifact, keyed by what each records."""
    return by_key(((keys[key], table) for keys, table in (artifact.load_keyed(p, **expect) for p in paths)), key)


# ------------------------------------------------------------------------------------- JSON records

@dataclass(frozen=True)
class RecordArtifact:
    """A JSON record: required fields, identified by ``keys``."""

    kind: str
    fields: tuple[str, ...]
    keys: tuple[str, ...] = ("sequence",)

    def save(self, path: str | Path, record: dict, **keys: str) -> None:
        missing = [f for f in self.fields if f not in record]
        if missing:
            raise ArtifactError(path, missing[0], f"the {self.kind} fields {list(self.fields)}", "missing")
        data = {**_identity(path, self.kind, self.keys, keys), **record}
        with io.atomic_path(path) as tmp:
            tmp.write_text(json.dumps(data, indent=1, sort_keys=True, allow_nan=True) + "\n")

    def load(self, path: str | Path, **expect: str) -> dict:
        """The record without its identity fields (see :meth:`load_keyed`)."""
        return self.load_keyed(path, **expect)[1]

    def load_keyed(self, path: str | Path, **expect: str) -> tuple[dict[str, str], dict]:
        """(the keys the file records, the record without them)."""
        data = self._read(path)
        keys = check_keys(path, self.kind, self.keys, data, expect)
        missing = [f for f in self.fields if f not in data]
        if missing:
            raise ArtifactError(path, missing[0], f"the {self.kind} fields {list(self.fields)}", "missing")
        return keys, {k: v for k, v in data.items() if k not in ("artifact", *self.keys)}

    def _read(self, path) -> dict:
        regular_file(path, f"a {self.kind} record (.json)")
        try:
            data = json.loads(Path(path).read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise ArtifactError(path, "file", f"a JSON {self.kind} record", str(err)) from err
        if not isinstance(data, dict):
            raise ArtifactError(path, "file", "a JSON object", type(data).__name__)
        return data


DRIVE_SUMMARY = RecordArtifact("drive_summary", ("n_frames", "duration_s", "n_points", "n_empty_scans", "length_m",
                                                 "synthetic"))
POSE_QUALITY = RecordArtifact("pose_quality", ("frames", "length_m", "ate_trans_rmse_m", "rpe_pairs",
                                               "rpe_trans_rmse_m", "rpe_rot_rmse_deg"))
SPLIT_CHECK = RecordArtifact("split_check", ("min_distance_m", "cities", "sequences"), keys=())
KITTI360_IMPORT = RecordArtifact("kitti360_import", ("drive", "frames", "first_frame", "last_frame",
                                                     "interpolated_poses", "left_out", "sweep_period_s",
                                                     "gnss_pairs", "gnss_rms_m", "objects", "odometry_median_deg",
                                                     "odometry_median_m", "reflectance_clipped", "image_offset_ms"))


def load_records(artifact: RecordArtifact, paths: Iterable[str | Path]) -> dict[str, dict]:
    """{sequence: record} of several files of one record artifact, keyed by the sequence each records."""
    return by_sequence((keys["sequence"], record) for keys, record in map(artifact.load_keyed, paths))


# ---------------------------------------------------------------------------------- label quality

CONFUSIONS = ("cm2d", "cm2d_fov", "cm2d_undilated", "cm2d_fov_undilated", "cm3d", "cm2d_range", "cm3d_range")
"""2D all around, 2D inside the camera view, 2D without the dilation all around and in view
(XD-MAP only), 3D, and 2D and 3D within the variant's range tau."""


@dataclass(eq=False)
class LabelQuality:
    """Confusion matrices (CONFUSIONS; the undilated ones None for baselines) and panoptic counts of
    one variant's labels against the truth. Pooling sums the counts."""

    confusion: dict[str, ConfusionMatrix | None]
    panoptic: PanopticQuality

    @staticmethod
    def pooled(parts: list["LabelQuality"]) -> "LabelQuality":
        confusion = {}
        for name in CONFUSIONS:
            cms = [p.confusion[name] for p in parts if p.confusion[name] is not None]
            confusion[name] = ConfusionMatrix(counts=np.sum([c.counts for c in cms], axis=0),
                                              missed=np.sum([c.missed for c in cms], axis=0)) if cms else None
        pq = PanopticQuality(min_points=parts[0].panoptic.min_points)
        for k in ("tp", "fp", "fn", "iou_sum"):
            for c in pq.classes:
                getattr(pq, k)[c] = sum(getattr(p.panoptic, k)[c] for p in parts)
        return LabelQuality(confusion, pq)


_LABEL_QUALITY = RecordArtifact("label_quality", (*CONFUSIONS, "pq"), keys=("variant", "sequence"))


def save_label_quality(path: str | Path, quality: LabelQuality, variant: str, sequence: str) -> None:
    record = {name: None if cm is None else {"counts": cm.counts.tolist(), "missed": cm.missed.tolist()}
              for name, cm in quality.confusion.items()}
    pq = quality.panoptic
    record["pq"] = {"min_points": pq.min_points, **{k: {str(c): float(v) for c, v in getattr(pq, k).items()}
                                                    for k in ("tp", "fp", "fn", "iou_sum")}}
    _LABEL_QUALITY.save(path, record, variant=variant, sequence=sequence)


def load_label_quality(path: str | Path) -> tuple[dict[str, str], LabelQuality]:
    """(identity {variant, sequence}, the quality)."""
    keys, record = _LABEL_QUALITY.load_keyed(path)
    try:
        confusion = {name: None if record[name] is None else
                     ConfusionMatrix(counts=np.asarray(record[name]["counts"], np.int64),
                                     missed=np.asarray(record[name]["missed"], np.int64)) for name in CONFUSIONS}
        pq = PanopticQuality(min_points=int(record["pq"]["min_points"]))
        for k in ("tp", "fp", "fn", "iou_sum"):
            for c in pq.classes:
                getattr(pq, k)[c] = float(record["pq"][k][str(c)])
    except (KeyError, TypeError, ValueError) as err:
        raise ArtifactError(path, "cm*/pq", "confusion counts and panoptic counts per class", repr(err)) from err
    return keys, LabelQuality(confusion, pq)


# --------------------------------------------------------------------------------------- NPZ arrays
# labels.npz and inputs.npz hold one member per frame and array ("semantic/000012": the 13th
# frame's semantic image) beside the sequence-level arrays, so that a writer streams frame by
# frame and a reader inflates only the frames it asks for: neither holds the sequence.

_UNREADABLE = (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error)  # what a damaged archive raises


def _member(name: str, k: int) -> str:
    return f"{name}/{k:06d}"


class FrameStack:
    """One per-frame array of an archive, read a frame at a time: ``stack[k]`` is the k-th
    frame's array, checked for its dtype and its shape (``frame_shape``) or length (``lengths``,
    for points). Iterates in frame order; ``shape`` is (frames, *frame_shape) as for a stacked array."""

    def __init__(self, archive: io.NpzMembers, name: str, dtype: str, count: int,
                 frame_shape: tuple[int, ...] | None = None, lengths: np.ndarray | None = None):
        self.archive, self.name, self.dtype, self.count = archive, name, np.dtype(dtype), count
        self.frame_shape, self.lengths = frame_shape, lengths
        for k in range(count):
            if _member(name, k) not in archive.names:
                raise ArtifactError(archive.path, _member(name, k), f"frame {k}'s {dtype} array", "no such array")

    @property
    def shape(self) -> tuple[int, ...]:
        if self.frame_shape is None:
            raise AttributeError(f"{self.name}: frames of points have no common shape")
        return (self.count, *self.frame_shape)

    def __len__(self) -> int:
        return self.count

    def __iter__(self):
        return (self[k] for k in range(self.count))

    def __getitem__(self, k: int) -> np.ndarray:
        k = operator.index(k)
        if not 0 <= k < self.count:
            raise IndexError(f"{self.archive.path}: frame {k} of {self.count}")
        name = _member(self.name, k)
        want = self.frame_shape if self.frame_shape is not None else (int(self.lengths[k]),)
        try:
            a = self.archive.read(name)
        except _UNREADABLE as err:
            raise ArtifactError(self.archive.path, name, f"a readable {self.dtype} array", repr(err)) from err
        if a.dtype != self.dtype or a.shape != tuple(want):
            raise ArtifactError(self.archive.path, name, f"{self.dtype} of shape {tuple(want)}",
                                f"{a.dtype} of shape {a.shape}")
        return a


def _frame_array(what: str, name: str, a, dtype: str, shape: tuple[int, ...]) -> np.ndarray:
    """A frame's array as written: exactly the dtype and shape asked (no silent cast)."""
    a = np.asarray(a)
    if a.dtype != np.dtype(dtype) or a.shape != tuple(shape):
        raise ValueError(f"{what}: {name} is {a.dtype} of shape {a.shape} (expected {dtype} of shape {tuple(shape)})")
    return a


def _write_frames(path: str | Path, identity: dict, frames: Iterable[tuple[int, dict[str, np.ndarray]]],
                  spec: dict[str, tuple[str, tuple[int, ...] | None]], lengths: str | None = None) -> int:
    """Stream (frame, {name: array}) pairs into an archive; spec: name -> (dtype, frame shape,
    or None for points, whose lengths agree and are recorded as ``point_offsets`` when
    ``lengths`` names one of them). Returns the frame count."""
    what = f"{identity['artifact']} {path}"
    numbers, offsets = [], [0]
    with io.npz_writer(path) as add:
        for k, (frame, arrays) in enumerate(frames):
            n = None if lengths is None else len(arrays[lengths])
            for name, (dtype, shape) in spec.items():
                add(_member(name, k), _frame_array(f"{what} frame {frame}", name, arrays[name], dtype,
                                                   shape if shape is not None else (n,)))
            numbers.append(int(frame))
            offsets.append(offsets[-1] + (n or 0))
        add("frames", np.array(numbers, np.int64))
        if lengths is not None:
            add("point_offsets", np.array(offsets, np.int64))
        add(_NPZ_META, np.array([json.dumps(identity, sort_keys=True)]))
    return len(numbers)


def _open_frames(path: str | Path, kind: str, keys: tuple[str, ...], expect: dict,
                 small: dict[str, tuple[str, int]]) -> tuple[dict, dict, io.NpzMembers, dict[str, np.ndarray]]:
    """(the identity keys with image_shape, the whole record, the archive, its sequence-level
    arrays) after checking the kind, the identity asked for and each sequence-level array's
    dtype and dimensions."""
    regular_file(path, f"a {kind} archive (.npz)")
    try:
        archive = io.NpzMembers(path)
        record = archive.read(_NPZ_META) if _NPZ_META in archive.names else None
        identity = json.loads(str(record.reshape(-1)[0])) if record is not None else {}
    except (*_UNREADABLE, IndexError) as err:
        raise ArtifactError(path, "file", f"a readable NPZ {kind} archive", repr(err)) from err
    keyed = check_keys(path, kind, keys, identity, expect)
    shape = identity.get("image_shape")
    if not (isinstance(shape, list) and len(shape) == 2 and all(isinstance(v, int) and v > 0 for v in shape)):
        raise ArtifactError(path, "image_shape", "[rows, columns] of positive integers", repr(shape))
    arrays = {}
    for name, (dtype, ndim) in small.items():
        if name not in archive.names:
            raise ArtifactError(path, name, f"a {dtype} array with {ndim} dimension(s)", "no such array")
        try:
            a = archive.read(name)
        except _UNREADABLE as err:
            raise ArtifactError(path, name, f"a readable {dtype} array", repr(err)) from err
        if a.dtype != np.dtype(dtype) or a.ndim != ndim:
            raise ArtifactError(path, name, f"{dtype} with {ndim} dimension(s)", f"{a.dtype} of shape {a.shape}")
        arrays[name] = a
    return {**keyed, "image_shape": tuple(shape)}, identity, archive, arrays


@dataclass(frozen=True, eq=False)
class FrameLabels:
    """One rendered frame's labels: semantic [H,W] uint8, instance [H,W] uint32,
    semantic_undilated [H,W] uint8, and per point of the raw scan, in its order,
    point_semantic [N] uint8 and point_instance [N] uint32."""

    semantic: np.ndarray
    instance: np.ndarray
    semantic_undilated: np.ndarray
    point_semantic: np.ndarray
    point_instance: np.ndarray


@dataclass(frozen=True, eq=False)
class SequenceLabels:
    """One variant's labels of one sequence (labels.npz), F rendered frames of H x W:

    frames              [F] int64
    semantic            [F][H,W] uint8   range-image labels (255: ignore, outside the camera view)
    instance            [F][H,W] uint32  element id (XD-MAP) or detection id + 1 (baselines), 0 = none
    semantic_undilated  [F][H,W] uint8   XD-MAP without the dilation (zeros for baselines)
    point_offsets       [F+1] int64      frame k has point_offsets[k+1] - point_offsets[k] points
    point_semantic      [F][N_k] uint8, point_instance [F][N_k] uint32: per point of the raw scan, in its order

    Indexed by frame position: a stacked array or list in memory, a :class:`FrameStack` when
    loaded (each frame read when asked for).
    """

    variant: str
    sequence: str
    frames: np.ndarray
    semantic: Any
    instance: Any
    semantic_undilated: Any
    point_offsets: np.ndarray
    point_semantic: Any
    point_instance: Any

    def __post_init__(self):
        F = len(self.frames)
        shapes = {tuple(self.semantic.shape), tuple(self.instance.shape), tuple(self.semantic_undilated.shape)}
        if len(shapes) != 1 or self.semantic.shape[0] != F or len(self.point_offsets) != F + 1:
            raise ValueError(f"labels {self.variant} {self.sequence}: arrays disagree: {F} frames, images "
                             f"{sorted(shapes)}, {len(self.point_offsets)} offsets (expected F, [F,H,W] and F + 1)")
        if len(self.point_semantic) != F or len(self.point_instance) != F:
            raise ValueError(f"labels {self.variant} {self.sequence}: {len(self.point_semantic)} and "
                             f"{len(self.point_instance)} frames of point labels for {F} frames")
        if not isinstance(self.point_semantic, FrameStack):  # in memory: check every frame now
            counts = [len(p) for p in self.point_semantic]
            if counts != [len(p) for p in self.point_instance] or counts != np.diff(self.point_offsets).tolist():
                raise ValueError(f"labels {self.variant} {self.sequence}: point labels per frame disagree with the "
                                 f"offsets ({np.diff(self.point_offsets).tolist()[:5]}...)")

    @property
    def image_shape(self) -> tuple[int, int]:
        return tuple(self.semantic.shape[1:])

    @property
    def point_counts(self) -> np.ndarray:
        return np.diff(self.point_offsets)

    def points(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(semantic [N], instance [N]) of the k-th rendered frame's points."""
        return self.point_semantic[k], self.point_instance[k]

    def frame_labels(self, k: int) -> FrameLabels:
        return FrameLabels(self.semantic[k], self.instance[k], self.semantic_undilated[k], *self.points(k))

    def index(self, frame: int) -> int:
        """Position of a frame among the rendered ones."""
        hits = np.flatnonzero(self.frames == frame)
        if len(hits) == 0:
            raise KeyError(f"labels {self.variant} {self.sequence}: frame {frame} was not rendered")
        return int(hits[0])

    @staticmethod
    def from_frames(variant: str, sequence: str, image_shape: tuple[int, int],
                    rendered: Iterable[tuple[int, FrameLabels]]) -> "SequenceLabels":
        """In memory, from (frame, labels) pairs in order (small sequences; files stream: write_labels)."""
        frames, parts = [], []
        for frame, labels in rendered:
            frames.append(int(frame))
            parts.append(labels)
        H, W = image_shape

        def stack(name: str, dtype: str) -> np.ndarray:
            return np.array([getattr(p, name) for p in parts], dtype).reshape(len(parts), H, W)

        return SequenceLabels(variant, sequence, np.array(frames, np.int64), stack("semantic", "uint8"),
                              stack("instance", "uint32"), stack("semantic_undilated", "uint8"),
                              np.cumsum([0] + [len(p.point_semantic) for p in parts]).astype(np.int64),
                              [np.asarray(p.point_semantic, np.uint8) for p in parts],
                              [np.asarray(p.point_instance, np.uint32) for p in parts])


def _label_spec(image_shape: tuple[int, int]) -> dict[str, tuple[str, tuple[int, ...] | None]]:
    return {"semantic": ("uint8", image_shape), "instance": ("uint32", image_shape),
            "semantic_undilated": ("uint8", image_shape), "point_semantic": ("uint8", None),
            "point_instance": ("uint32", None)}


def write_labels(path: str | Path, variant: str, sequence: str, image_shape: tuple[int, int],
                 rendered: Iterable[tuple[int, FrameLabels]]) -> int:
    """labels.npz from (frame, labels) pairs, streamed: one frame in memory at a time. Each array
    must have the dtype and shape of :class:`SequenceLabels` (ValueError naming it otherwise,
    and no file is left). Returns the frame count."""
    shape = tuple(int(v) for v in image_shape)
    identity = {"artifact": "labels", "variant": variant, "sequence": sequence, "image_shape": list(shape)}
    names = [field.name for field in dataclasses.fields(FrameLabels)]
    return _write_frames(path, identity, ((f, {n: getattr(lab, n) for n in names}) for f, lab in rendered),
                         _label_spec(shape), lengths="point_semantic")


def save_labels(path: str | Path, labels: SequenceLabels) -> None:
    write_labels(path, labels.variant, labels.sequence, labels.image_shape,
                 ((f, labels.frame_labels(k)) for k, f in enumerate(labels.frames)))


def load_labels(path: str | Path, **expect: str) -> SequenceLabels:
    """The labels with their frame and point counts checked; each frame is read when indexed."""
    keys, _, archive, small = _open_frames(path, "labels", ("variant", "sequence"), expect,
                                           {"frames": ("int64", 1), "point_offsets": ("int64", 1)})
    F, offsets = len(small["frames"]), small["point_offsets"]
    if len(offsets) != F + 1 or offsets[0] != 0 or (np.diff(offsets) < 0).any():
        raise ArtifactError(path, "point_offsets", f"{F + 1} non-decreasing offsets from 0", f"{len(offsets)} offsets")
    stacks = {name: FrameStack(archive, name, dtype, F, frame_shape=shape,
                               lengths=np.diff(offsets) if shape is None else None)
              for name, (dtype, shape) in _label_spec(keys["image_shape"]).items()}
    try:
        return SequenceLabels(keys["variant"], keys["sequence"], small["frames"], point_offsets=offsets, **stacks)
    except ValueError as err:
        raise ArtifactError(path, "arrays", "consistent frame and point counts", str(err)) from err


@dataclass(frozen=True, eq=False)
class NetworkInputs:
    """Range-image inputs of a LiDAR network for F frames of one sequence (inputs.npz):

    frames    [F] int64
    channels  [F][C,H,W] float16  range, x, y, z (m, LiDAR frame), intensity; 0 where no return
    valid     [F][H,W] bool       pixels that hold a return
    Deskewed to the trigger pose (motion_compensation) or as measured. Indexed by frame
    position: stacked arrays in memory, :class:`FrameStack` when loaded.
    """

    sequence: str
    motion_compensation: bool
    frames: np.ndarray
    channels: Any
    valid: Any

    def __post_init__(self):
        F = len(self.frames)
        if self.channels.shape[0] != F or tuple(self.valid.shape) != (F, *self.channels.shape[2:]):
            raise ValueError(f"inputs {self.sequence}: {F} frames, channels {self.channels.shape}, valid "
                             f"{self.valid.shape} (expected [F,C,H,W] and [F,H,W])")

    @staticmethod
    def from_frames(sequence: str, motion_compensation: bool, channel_shape: tuple[int, int, int],
                    frames: Iterable[tuple[int, np.ndarray, np.ndarray]]) -> "NetworkInputs":
        """In memory, from (frame, channels [C,H,W] float16, valid [H,W] bool) in order."""
        numbers, chans, valid = [], [], []
        for frame, c, v in frames:
            numbers.append(int(frame))
            chans.append(_frame_array(f"inputs {sequence} frame {frame}", "channels", c, "float16", channel_shape))
            valid.append(_frame_array(f"inputs {sequence} frame {frame}", "valid", v, "bool", channel_shape[1:]))
        return NetworkInputs(sequence, motion_compensation, np.array(numbers, np.int64),
                             np.array(chans, np.float16).reshape(len(chans), *channel_shape),
                             np.array(valid, bool).reshape(len(valid), *channel_shape[1:]))


def write_inputs(path: str | Path, sequence: str, motion_compensation: bool, channel_shape: tuple[int, int, int],
                 frames: Iterable[tuple[int, np.ndarray, np.ndarray]]) -> int:
    """inputs.npz from (frame, channels [C,H,W] float16, valid [H,W] bool), streamed one frame at
    a time (ValueError naming a wrong array, and no file left). Returns the frame count."""
    C, H, W = (int(v) for v in channel_shape)
    identity = {"artifact": "inputs", "sequence": sequence, "mc": "mc" if motion_compensation else "nomc",
                "image_shape": [H, W], "channels": C}
    spec = {"channels": ("float16", (C, H, W)), "valid": ("bool", (H, W))}
    return _write_frames(path, identity, ((f, {"channels": c, "valid": v}) for f, c, v in frames), spec)


def save_inputs(path: str | Path, inputs: NetworkInputs) -> None:
    write_inputs(path, inputs.sequence, inputs.motion_compensation, inputs.channels.shape[1:],
                 ((f, inputs.channels[k], inputs.valid[k]) for k, f in enumerate(inputs.frames)))


def load_inputs(path: str | Path, **expect: str) -> NetworkInputs:
    """The inputs with their frame count checked; each frame is read when indexed."""
    keys, record, archive, small = _open_frames(path, "inputs", ("sequence", "mc"), expect, {"frames": ("int64", 1)})
    C = record.get("channels")
    if not (isinstance(C, int) and C > 0):
        raise ArtifactError(path, "channels", "the number of input channels (a positive integer)", repr(C))
    F, (H, W) = len(small["frames"]), keys["image_shape"]
    try:
        return NetworkInputs(keys["sequence"], keys["mc"] == "mc", small["frames"],
                             FrameStack(archive, "channels", "float16", F, frame_shape=(C, H, W)),
                             FrameStack(archive, "valid", "bool", F, frame_shape=(H, W)))
    except ValueError as err:
        raise ArtifactError(path, "arrays", "consistent frame counts and image sizes", str(err)) from err


# ---------------------------------------------------------------------------------------- the city

_CITY_TABLES = {
    "nodes": ("node", "i", "j", "x", "y"),
    "edges": ("edge", "a", "b", "length"),
    "roads": ("edge", "k", "x", "y"),
    "objects": ("id", "kind", "label", "instance", "shape", "x", "y", "z", "radius", "height", "width", "length", "yaw"),
    "moving": ("id", "edge", "s0", "speed", "direction", "length", "width", "height"),
}


def save_city(folder: str | Path, city: City) -> None:
    """The city folder, atomically: city.yaml (its name and parameters: loading needs no config)
    and its tables as Parquet."""
    roads = pd.concat([pd.DataFrame({"edge": e, "k": np.arange(len(p)), "x": p[:, 0], "y": p[:, 1]})
                       for e, p in sorted(city.polylines.items())], ignore_index=True)
    parts = {"nodes": city.nodes, "edges": city.edges, "roads": roads, "objects": city.objects, "moving": city.moving}
    params = {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(city.params).items()}
    with io.atomic_dir(folder) as tmp:
        io.save_yaml(tmp / "city.yaml", {"artifact": "city", "name": city.name, "params": params})
        for name, table in parts.items():
            io.save_parquet(tmp / f"{name}.parquet", table[list(_CITY_TABLES[name])])


def load_city(folder: str | Path) -> City:
    folder = Path(folder)
    try:
        meta = yaml.safe_load((folder / "city.yaml").read_text())
    except (OSError, yaml.YAMLError) as err:
        raise ArtifactError(folder / "city.yaml", "file", "the city's name and parameters (YAML)", str(err)) from err
    if not isinstance(meta, dict) or meta.get("artifact") != "city":
        raise ArtifactError(folder / "city.yaml", "artifact", "a city artifact", repr(meta))
    try:
        params = CityParams(**{**meta["params"], "building_height_m": tuple(meta["params"]["building_height_m"])})
    except (KeyError, TypeError) as err:
        raise ArtifactError(folder / "city.yaml", "params", "every CityParams field", repr(err)) from err
    read = {}
    for name, columns in _CITY_TABLES.items():
        path = folder / f"{name}.parquet"
        try:
            read[name] = pd.read_parquet(path)
        except (OSError, pa.ArrowException) as err:
            raise ArtifactError(path, "file", f"the city's {name} table", str(err)) from err
        missing = [c for c in columns if c not in read[name].columns]
        if missing:
            raise ArtifactError(path, missing[0], f"the columns {list(columns)}", "missing")
    polylines = {int(e): g.sort_values("k")[["x", "y"]].to_numpy() for e, g in read["roads"].groupby("edge")}
    return City(str(meta["name"]), params, read["nodes"], read["edges"], polylines, read["objects"], read["moving"])


# ------------------------------------------------------------------------------- config and tables

def save_config(path: str | Path, config: dict) -> None:
    """The effective configuration (validated, defaults filled in) beside the results."""
    io.save_yaml(path, dict(config))


def save_table(table: pd.DataFrame, csv: str | Path, md: str | Path, digits: int = 3) -> None:
    """A result table as CSV and GitHub Markdown (floats with ``digits`` decimals)."""
    with io.atomic_path(csv) as tmp:
        table.to_csv(tmp, index=False)
    with io.atomic_path(md) as tmp:
        tmp.write_text(tables.markdown(table, digits))


def save_table_tex(table: pd.DataFrame, tex: str | Path, digits: int = 2, caption: str = "") -> None:
    """A paper table as a booktabs LaTeX table."""
    with io.atomic_path(tex) as tmp:
        tmp.write_text(tables.latex(table, digits, caption))


# ------------------------------------------------------------------------------ training curves

def save_loss_curve(path: str | Path, history: list[dict]) -> None:
    """loss.csv: step, loss, lr per training step. The wall time stays in the job's log and
    benchmark: in a result file it would make two runs of one config differ."""
    with io.atomic_path(path) as tmp:
        pd.DataFrame(history, columns=["step", "loss", "lr"]).to_csv(tmp, index=False)
