"""Validator of the raw-drive contract (see :mod:`xdmap.drive.format`).

:func:`validate_drive` checks a drive folder and raises :class:`DriveError` on the *first*
violation, naming the file (relative to the drive folder), the field, what was expected and
what was found. Nothing is repaired: a drive is either valid as written or rejected.

The per-file checks (:func:`meta_from_yaml` here; ``check_scan``, ``check_arrays`` and
``check_image`` in :mod:`xdmap.drive.checks`) and loaders (:func:`read_yaml`, :func:`read_parquet`;
``load_npz``, ``load_image`` in checks) are shared with :class:`xdmap.drive.reader.RawDrive`,
which applies the same checks lazily, one file at a time.
"""

from __future__ import annotations

import difflib
import logging
import math
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import numpy as np
import pandas as pd
import pyarrow as pa
import yaml

from xdmap import labels
from xdmap.drive import format as fmt
from xdmap.drive.checks import (SWEEP_TOLERANCE_S, WHOLE_FILE, check_arrays, check_image, check_scan, load_image,
                                load_npz, num, require, require_file, require_finite, require_increasing,
                                require_positive, require_range, require_unit_quaternions, short)
from xdmap.drive.format import DriveError, DriveMeta, truth_camera_ids_file, truth_label_file, truth_points_file
from xdmap.geometry import se3
from xdmap.geometry.pinhole import PinholeCamera
from xdmap.geometry.spherical import SphericalLidar

log = logging.getLogger(__name__)

RIGID_EXPECTED = "a rigid 4x4 transform (R^T R = I, det R = +1, last row 0 0 0 1)"

# drive.yaml keys, exactly as DriveMeta.to_yaml writes them
TOP_KEYS = ("format_version", "sequence", "world_frame", "frame_rate_hz", "synthetic", "rig", "camera", "lidar")
SECTION_KEYS = {
    "rig": ("T_vehicle_lidar", "T_vehicle_camera"),
    "camera": ("width", "height", "K", "distortion"),
    "lidar": ("elevations_deg", "columns", "sweep_period_s", "max_range_m", "min_range_m"),
}

TRUTH_POSES_COLUMNS = {"frame": "int64", **fmt.POSE_COLUMNS}
TRUTH_EXPECTED = ("a truth/ folder exactly when the drive is synthetic (a real drive may hold "
                  f"{fmt.TRUTH_OBJECTS_FILE} alone: its annotated objects)")


@dataclass(frozen=True)
class DriveSummary:
    """What validation learned about a drive."""

    sequence: str
    n_frames: int
    duration_s: float  # last minus first trigger time
    n_points: int  # sum of the scans' point counts; -1 when validation was not deep
    n_empty_scans: int  # scans with no points (valid, bridged by the pipeline); -1 when not deep
    length_m: float  # path length of the GNSS fixes, sum of xy distances
    synthetic: bool


@dataclass(frozen=True)
class DriveContents:
    """A validated drive's metadata and tables (what :class:`RawDrive` keeps in memory)."""

    meta: DriveMeta
    frames: pd.DataFrame
    gnss: pd.DataFrame
    odometry: pd.DataFrame
    truth: dict[str, pd.DataFrame] | None  # synthetic drives: poses, trajectory, objects; else None
    summary: DriveSummary
    objects: pd.DataFrame | None = None  # truth/objects.parquet: synthetic, or a real drive's annotations
    attitude: pd.DataFrame | None = None  # attitude.parquet, where the drive has an IMU's tilt


def validate_drive(path: str | Path, deep: bool = True, sequence: str | None = None) -> DriveSummary:
    """Check the drive folder against the contract; raise DriveError on the first violation.

    Shallow validation reads drive.yaml and the tables and checks that every named file
    exists; deep validation also loads and checks every scan, image and truth file.
    ``sequence``: the name the config gives the drive, which drive.yaml must record.
    """
    return inspect_drive(path, deep, sequence).summary


def inspect_drive(path: str | Path, deep: bool = True, sequence: str | None = None) -> DriveContents:
    """validate_drive, returning the validated metadata and tables as well."""
    root = Path(path)
    require(root.is_dir(), root, "<folder>", "an existing drive folder", "a file" if root.exists() else "nothing")
    meta = meta_from_yaml(read_yaml(root, "drive.yaml"), "drive.yaml")
    require(sequence is None or meta.sequence == sequence, "drive.yaml", "sequence",
             f"'{sequence}', the name the config gives this drive", repr(meta.sequence))
    frames = _check_frames(root, read_parquet(root, "frames.parquet", fmt.FRAMES_COLUMNS), meta)
    gnss = _check_gnss(read_parquet(root, "gnss.parquet", fmt.GNSS_COLUMNS), frames, meta)
    odometry = _check_odometry(read_parquet(root, "odometry.parquet", fmt.ODOMETRY_COLUMNS))
    attitude = (_check_attitude(read_parquet(root, fmt.ATTITUDE_FILE, fmt.ATTITUDE_COLUMNS))
                if (root / fmt.ATTITUDE_FILE).exists() else None)
    truth, objects = _check_truth_tables(root, meta, frames)
    n_points, n_empty = _check_frame_files(root, meta, frames, truth is not None) if deep else (-1, -1)
    if n_empty > 0:
        log.warning("%s: %d of %d scans have no points", root, n_empty, len(frames))
    t = frames["t"].to_numpy(np.float64)
    xy = gnss[["x", "y"]].to_numpy(np.float64)
    summary = DriveSummary(
        sequence=meta.sequence,
        n_frames=len(frames),
        duration_s=float(t[-1] - t[0]),
        n_points=n_points,
        n_empty_scans=n_empty,
        length_m=float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()),
        synthetic=meta.synthetic,
    )
    return DriveContents(meta, frames, gnss, odometry, truth, summary, objects, attitude)


# --------------------------------------------------------------------------- drive.yaml


def read_yaml(root: Path, name: str) -> dict:
    path = require_file(root, name)
    try:
        data = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as e:
        raise DriveError(name, WHOLE_FILE, "a readable YAML document", f"{type(e).__name__}: {e}") from e
    require(isinstance(data, dict), name, WHOLE_FILE, "a YAML mapping", type(data).__name__)
    return data


def meta_from_yaml(data: dict, file: str) -> DriveMeta:
    """DriveMeta from the parsed drive.yaml, checking every key and value."""
    require(isinstance(data, dict), file, WHOLE_FILE, "a YAML mapping", type(data).__name__)
    version = data.get("format_version")
    require(type(version) is int and version == fmt.FORMAT_VERSION, file, "format_version",
             f"format version {fmt.FORMAT_VERSION}", short(version))
    _require_keys(data, TOP_KEYS, file, "")
    for section, keys in SECTION_KEYS.items():
        require(isinstance(data[section], dict), file, section, "a mapping", short(data[section]))
        _require_keys(data[section], keys, file, f"{section}.")
    rig, cam, lidar = data["rig"], data["camera"], data["lidar"]
    # checked in the order DriveMeta.to_yaml writes the keys
    sequence = _string(data["sequence"], file, "sequence", non_empty=True)
    world_frame = _string(data["world_frame"], file, "world_frame")
    frame_rate_hz = _number(data["frame_rate_hz"], file, "frame_rate_hz", positive=True)
    synthetic = _boolean(data["synthetic"], file, "synthetic")
    T_vehicle_lidar = _transform(rig["T_vehicle_lidar"], file, "rig.T_vehicle_lidar")
    T_vehicle_camera = _transform(rig["T_vehicle_camera"], file, "rig.T_vehicle_camera")
    width = _integer(cam["width"], file, "camera.width", minimum=1)
    height = _integer(cam["height"], file, "camera.height", minimum=1)
    K = _intrinsics(cam["K"], file, "camera.K")
    distortion = _array(cam["distortion"], (5,), file, "camera.distortion")
    elevations = _elevations(lidar["elevations_deg"], file, "lidar.elevations_deg")
    columns = _integer(lidar["columns"], file, "lidar.columns", minimum=2)
    sweep_period_s = _number(lidar["sweep_period_s"], file, "lidar.sweep_period_s", positive=True)
    require(sweep_period_s <= 1.0 / frame_rate_hz + SWEEP_TOLERANCE_S, file, "lidar.sweep_period_s",
             f"a sweep no longer than a frame interval, <= 1 / frame_rate_hz = {num(1.0 / frame_rate_hz)} s "
             "(longer sweeps overlap)", num(sweep_period_s))
    min_range = _number(lidar["min_range_m"], file, "lidar.min_range_m", minimum=0.0)
    max_range = _number(lidar["max_range_m"], file, "lidar.max_range_m", above=min_range,
                        what=f"a number > lidar.min_range_m = {num(min_range)}")
    return DriveMeta(
        sequence=sequence,
        world_frame=world_frame,
        frame_rate_hz=frame_rate_hz,
        T_vehicle_lidar=T_vehicle_lidar,
        T_vehicle_camera=T_vehicle_camera,
        camera=PinholeCamera(K=K, width=width, height=height, distortion=distortion),
        lidar=SphericalLidar(elevations_deg=elevations, columns=columns, sweep_period_s=sweep_period_s,
                             max_range_m=max_range, min_range_m=min_range),
        synthetic=synthetic,
    )


def _require_keys(mapping: dict, allowed: tuple[str, ...], file: str, prefix: str) -> None:
    for key in mapping:
        if key not in allowed:
            close = difflib.get_close_matches(str(key), allowed, n=1)
            hint = f" (did you mean '{prefix}{close[0]}'?)" if close else ""
            raise DriveError(file, f"{prefix}{key}", f"only the keys {', '.join(prefix + k for k in allowed)}",
                             f"unknown key '{prefix}{key}'{hint}")
    for key in allowed:
        require(key in mapping, file, f"{prefix}{key}", "a value for this required key", "the key missing")


def _is_number(x: object) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _nested(value: object, shape: tuple[int | None, ...]) -> bool:
    """True if value is nested lists of numbers of the given shape (None: any length)."""
    if not shape:
        return _is_number(value)
    return (isinstance(value, list) and (shape[0] is None or len(value) == shape[0])
            and all(_nested(v, shape[1:]) for v in value))


def _array(value: object, shape: tuple[int | None, ...], file: str, field: str) -> np.ndarray:
    dims = "x".join("N" if d is None else str(d) for d in shape)
    what = f"a list of {dims}" if len(shape) == 1 else f"a {dims} nested list of"
    require(_nested(value, shape), file, field, f"{what} numbers", short(value))
    array = np.array(value, dtype=np.float64)
    require(bool(np.all(np.isfinite(array))), file, field, f"{what} finite numbers", short(value))
    return array


def _transform(value: object, file: str, field: str) -> np.ndarray:
    T = _array(value, (4, 4), file, field)
    if not se3.is_rigid(T):
        R = T[:3, :3]
        raise DriveError(file, field, RIGID_EXPECTED,
                         f"det R = {np.linalg.det(R):.6g}, max |R^T R - I| = {np.abs(R.T @ R - np.eye(3)).max():.3g}, "
                         f"last row {T[3].tolist()}")
    return T


def _intrinsics(value: object, file: str, field: str) -> np.ndarray:
    K = _array(value, (3, 3), file, field)
    expected = "a 3x3 camera matrix with K[0,0] > 0, K[1,1] > 0 and last row 0 0 1"
    require(K[0, 0] > 0 and K[1, 1] > 0 and K[2].tolist() == [0.0, 0.0, 1.0], file, field, expected, short(value))
    return K


def _elevations(value: object, file: str, field: str) -> np.ndarray:
    el = _array(value, (None,), file, field)
    require(len(el) >= 2 and bool(np.all(np.diff(el) < 0)), file, field,
             "at least 2 strictly decreasing elevations (row 0 highest)", short(value))
    return el


def _number(value: object, file: str, field: str, positive: bool = False, minimum: float | None = None,
            above: float | None = None, what: str | None = None) -> float:
    ok = _is_number(value) and math.isfinite(value)
    ok = ok and (not positive or value > 0) and (minimum is None or value >= minimum) and (above is None or value > above)
    expected = what or ("a number > 0" if positive else f"a number >= {minimum:g}" if minimum is not None else "a number")
    require(ok, file, field, expected, short(value))
    return float(value)


def _integer(value: object, file: str, field: str, minimum: int) -> int:
    require(type(value) is int and value >= minimum, file, field, f"an integer >= {minimum}", short(value))
    return value


def _string(value: object, file: str, field: str, non_empty: bool = False) -> str:
    require(isinstance(value, str) and (bool(value) or not non_empty), file, field,
             "a non-empty string" if non_empty else "a string", short(value))
    return value


def _boolean(value: object, file: str, field: str) -> bool:
    require(isinstance(value, bool), file, field, "true or false", short(value))
    return value


# --------------------------------------------------------------------------- tables


def read_parquet(root: Path, name: str, columns: dict[str, str] | None = None) -> pd.DataFrame:
    """Read a table; with ``columns``, check it has exactly those columns, of those dtypes, finite.
    Page checksums are verified where the file has them (io.save_parquet writes them; a drive of
    your own may come without): a flipped bit fails the read."""
    path = require_file(root, name)
    try:
        table = pd.read_parquet(path, page_checksum_verification=True)
    except (pa.ArrowException, OSError, ValueError) as e:
        raise DriveError(name, WHOLE_FILE, "a readable Parquet table (every page's checksum intact)",
                         f"{type(e).__name__}: {e}") from e
    if columns is not None:
        _require_columns(table, columns, name)
    return table


def _require_columns(table: pd.DataFrame, columns: dict[str, str], file: str) -> None:
    for name in table.columns:
        require(name in columns, file, str(name), f"only the columns {', '.join(columns)}", f"unknown column '{name}'")
    for name, dtype in columns.items():
        require(name in table.columns, file, name, f"a column of {dtype}", "the column missing")
        require(_dtype_matches(table[name], dtype), file, name, f"a column of {dtype}", f"dtype {table[name].dtype}")
        if dtype != "string":
            require_finite(table[name].to_numpy(np.float64, na_value=np.nan), file, name)


def _dtype_matches(column: pd.Series, dtype: str) -> bool:
    if dtype == "int64":
        return pd.api.types.is_integer_dtype(column.dtype)
    if dtype == "float64":
        return pd.api.types.is_float_dtype(column.dtype)
    return pd.api.types.is_string_dtype(column.dtype) and all(isinstance(v, str) for v in column)


def _check_frames(root: Path, frames: pd.DataFrame, meta: DriveMeta) -> pd.DataFrame:
    file = "frames.parquet"
    require(len(frames) > 0, file, "frame", "at least one frame", "an empty sequence (no rows)")
    frame = frames["frame"].to_numpy(np.int64)
    require_range(frame, 0, np.iinfo(np.int64).max, file, "frame", "non-negative frame numbers")
    require_increasing(frame, file, "frame")
    t = frames["t"].to_numpy(np.float64)
    require_increasing(t, file, "t", labels=frame)
    # each scan's points lie within sweep_period_s / 2 of its trigger: closer triggers overlap sweeps
    gap = np.diff(t)
    close = np.flatnonzero(gap < meta.lidar.sweep_period_s - SWEEP_TOLERANCE_S)
    if close.size:
        i = int(close[0]) + 1
        raise DriveError(file, "t", f"triggers at least drive.yaml lidar.sweep_period_s = "
                         f"{num(meta.lidar.sweep_period_s)} s apart (sweeps must not overlap)",
                         f"{close.size} closer pairs, the first frame {frame[i]} {num(gap[i - 1])} s after frame "
                         f"{frame[i - 1]}")
    for column in ("lidar", "camera"):
        for row, name in enumerate(frames[column]):
            parts = PurePosixPath(name).parts
            require(bool(name) and not PurePosixPath(name).is_absolute() and ".." not in parts, file, column,
                     "file names relative to the drive folder, inside it", f"{name!r} at row {row}")
            require_file(root, name, f"an existing file (named in frames.parquet, row {row}, column '{column}')")
    return frames


def _check_gnss(gnss: pd.DataFrame, frames: pd.DataFrame, meta: DriveMeta) -> pd.DataFrame:
    file = "gnss.parquet"
    require(len(gnss) > 0, file, "t", "at least one GNSS fix", "an empty table")
    t = gnss["t"].to_numpy(np.float64)
    require_increasing(t, file, "t")
    half = meta.lidar.sweep_period_s / 2.0
    t0, t1 = float(frames["t"].iat[0]) - half, float(frames["t"].iat[-1]) + half
    require(bool(np.any((t >= t0) & (t <= t1))), file, "t",
             f"a GNSS fix within the drive's time span [{num(t0)}, {num(t1)}] s (frames.parquet t, "
             "+- sweep_period_s / 2): poses are anchored to it",
             f"{len(t)} fixes in [{num(t[0])}, {num(t[-1])}] s")
    require_positive(gnss, "sigma_xy", file)
    require_positive(gnss, "sigma_z", file)
    return gnss


def _check_attitude(attitude: pd.DataFrame) -> pd.DataFrame:
    file = fmt.ATTITUDE_FILE
    require(len(attitude) >= 2, file, "t", "at least two samples (or no attitude.parquet)", f"{len(attitude)}")
    require_increasing(attitude["t"].to_numpy(np.float64), file, "t")
    for name in ("roll", "pitch"):
        require_range(attitude[name].to_numpy(np.float64), -np.pi / 2, np.pi / 2, file, name,
                       "a tilt within +-pi/2 rad")
    require_positive(attitude, "sigma", file)
    return attitude


def _check_odometry(odometry: pd.DataFrame) -> pd.DataFrame:
    file = "odometry.parquet"
    t0, t1 = odometry["t0"].to_numpy(np.float64), odometry["t1"].to_numpy(np.float64)
    require_range(t1 - t0, np.nextafter(0.0, 1.0), np.inf, file, "t1", "t1 > t0 in every row", what="(t1 - t0)")
    require_increasing(t0, file, "t0", strict=False)
    require_unit_quaternions(odometry, file)
    require_positive(odometry, "sigma_trans", file)
    require_positive(odometry, "sigma_rot", file)
    return odometry


def _check_truth_tables(root: Path, meta: DriveMeta, frames: pd.DataFrame
                        ) -> tuple[dict[str, pd.DataFrame] | None, pd.DataFrame | None]:
    """(synthetic truth tables or None, the true objects or None). A synthetic drive needs the
    whole truth/; a real drive may carry truth/objects.parquet alone (annotated objects)."""
    folder = root / "truth"
    if not meta.synthetic:
        return None, (_check_annotated_truth(root) if folder.exists() else None)
    require(folder.is_dir(), "drive.yaml", "synthetic", TRUTH_EXPECTED, "synthetic: true without a truth/ folder")
    poses = read_parquet(root, "truth/poses.parquet", TRUTH_POSES_COLUMNS)
    trajectory = read_parquet(root, "truth/trajectory.parquet", fmt.POSE_COLUMNS)
    objects = read_parquet(root, fmt.TRUTH_OBJECTS_FILE)
    for name, table in (("truth/poses.parquet", poses), ("truth/trajectory.parquet", trajectory)):
        require(len(table) > 0, name, "t", "at least one pose", "an empty table")
        require_increasing(table["t"].to_numpy(np.float64), name, "t")
        require_unit_quaternions(table, name)
    _require_same_frames(poses, frames)
    for frame in frames["frame"]:
        for name in (truth_points_file(frame), truth_label_file(frame), truth_camera_ids_file(frame)):
            require_file(root, name, f"an existing truth file for frame {frame}")
    return {"poses": poses, "trajectory": trajectory, "objects": objects}, objects


def _check_annotated_truth(root: Path) -> pd.DataFrame:
    """truth/ of a real drive: truth/objects.parquet and nothing else, checked as annotated objects."""
    folder = root / "truth"
    others = sorted(f"truth/{p.name}" for p in folder.iterdir()) if folder.is_dir() else ["truth (a file)"]
    others = [name for name in others if name != fmt.TRUTH_OBJECTS_FILE]
    require(not others, "drive.yaml", "synthetic", TRUTH_EXPECTED, f"synthetic: false with {', '.join(others)}")
    require_file(root, fmt.TRUTH_OBJECTS_FILE, "an existing file (the annotated objects, the one file a real "
                  "drive's truth/ holds)")
    return check_annotated_objects(read_parquet(root, fmt.TRUTH_OBJECTS_FILE), fmt.TRUTH_OBJECTS_FILE)


def check_annotated_objects(table: pd.DataFrame, file: str) -> pd.DataFrame:
    """A real drive's annotated objects: exactly fmt.ANNOTATED_OBJECT_COLUMNS, finite ids and
    positions, parameters finite or NaN (unused), unique ids > 0, a known kind with its own class,
    a known shape (see :mod:`xdmap.drive.format`)."""
    columns = fmt.ANNOTATED_OBJECT_COLUMNS
    for name in table.columns:
        require(name in columns, file, str(name), f"only the columns {', '.join(columns)}", f"unknown column '{name}'")
    for name, dtype in columns.items():
        require(name in table.columns, file, name, f"a column of {dtype}", "the column missing")
        require(_dtype_matches(table[name], dtype), file, name, f"a column of {dtype}", f"dtype {table[name].dtype}")
    for name in ("id", "label", "instance", "x", "y", "z"):
        require_finite(table[name].to_numpy(np.float64), file, name)
    for name in ("radius", "height", "width", "length", "yaw"):
        values = table[name].to_numpy(np.float64)
        bad = np.flatnonzero(np.isinf(values))
        require(bad.size == 0, file, name, "finite values, or NaN where the shape has no such parameter",
                 f"{num(values[bad[0]])} at row {bad[0]}" if bad.size else None)
    ids = table["id"].to_numpy(np.int64)
    require_range(ids, 1, np.iinfo(np.int64).max, file, "id", "object ids > 0")
    dup = pd.Series(ids).duplicated().to_numpy()
    require(not dup.any(), file, "id", "unique object ids",
             f"id {ids[np.argmax(dup)]} again at row {int(np.argmax(dup))}" if dup.any() else None)
    for row, (kind, label, shape) in enumerate(table[["kind", "label", "shape"]].itertuples(index=False)):
        require(kind in labels.KINDS, file, "kind", f"a kind of xdmap.labels.KINDS ({', '.join(labels.KINDS)})",
                 f"{kind!r} at row {row}")
        require(int(label) == labels.KINDS[kind][0], file, "label", f"the class of the kind ({kind!r}: "
                 f"{labels.KINDS[kind][0]})", f"{label} at row {row}")
        require(shape in fmt.ANNOTATED_SHAPES, file, "shape", f"one of {', '.join(fmt.ANNOTATED_SHAPES)}",
                 f"{shape!r} at row {row}")
    return table


def _require_same_frames(poses: pd.DataFrame, frames: pd.DataFrame) -> None:
    file, expected = "truth/poses.parquet", "one pose per frame of frames.parquet, at the frame's trigger time"
    require(len(poses) == len(frames), file, "frame", expected, f"{len(poses)} poses for {len(frames)} frames")
    for column, tolerance in (("frame", 0.0), ("t", 1e-9)):
        a, b = poses[column].to_numpy(np.float64), frames[column].to_numpy(np.float64)
        bad = np.flatnonzero(np.abs(a - b) > tolerance)
        require(bad.size == 0, file, column, expected,
                 f"{column} = {num(a[bad[0]])} at row {bad[0]}, frames.parquet has {num(b[bad[0]])}" if bad.size else None)


def _check_frame_files(root: Path, meta: DriveMeta, frames: pd.DataFrame, has_truth: bool) -> tuple[int, int]:
    """Deep checks of every scan, image and per-frame truth file; returns the total point count
    and the number of empty scans."""
    size = (meta.camera.height, meta.camera.width)
    total = empty = 0
    for frame, t, lidar, camera in frames[["frame", "t", "lidar", "camera"]].itertuples(index=False):
        n = len(check_scan(load_npz(root, lidar), meta, float(t), lidar))
        check_image(load_image(root, camera), size + (3,), "uint8", camera, "an RGB image")
        if has_truth:
            check_arrays(load_npz(root, truth_points_file(frame)), fmt.TRUTH_POINT_ARRAYS, truth_points_file(frame), n)
            check_image(load_image(root, truth_camera_ids_file(frame)), size, "uint16", truth_camera_ids_file(frame),
                        "an object-id image")
            label_bytes = (root / truth_label_file(frame)).stat().st_size
            require(label_bytes == 4 * n, truth_label_file(frame), WHOLE_FILE,
                     f"{n} uint32 labels ({4 * n} bytes), one per point of the scan", f"{label_bytes} bytes")
        total += n
        empty += n == 0
    return total, empty


def main(argv: list[str] | None = None) -> int:
    """``python -m xdmap.drive.validate DRIVE_DIR [--shallow]``: exit 0 and print the summary, or
    exit 1 naming the first offending file and field."""
    import argparse
    import sys

    parser = argparse.ArgumentParser(description="Check a raw drive folder against the XD-MAP contract.")
    parser.add_argument("drive", type=Path)
    parser.add_argument("--shallow", action="store_true", help="skip loading every scan and image")
    args = parser.parse_args(argv)
    try:
        summary = validate_drive(args.drive, deep=not args.shallow)
    except DriveError as err:
        print(f"invalid drive: {err}", file=sys.stderr)
        return 1
    print(summary)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
