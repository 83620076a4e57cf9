"""The checks every reader of a raw drive applies (the validator at once, the reader one file
at a time): the requirement helpers that raise :class:`DriveError` naming the file, the field,
what was expected and what was found, and the loaders and checks of one frame's files (the scan
NPZ, the images, the truth arrays)."""

from __future__ import annotations

import zipfile
import zlib
from pathlib import Path

import numpy as np
import pandas as pd

from xdmap import io
from xdmap.drive import format as fmt
from xdmap.drive.format import WHOLE_FILE, DriveError, DriveMeta, Scan

QUATERNION_TOLERANCE = 1e-6
SWEEP_TOLERANCE_S = 1e-6
RANGE_TOLERANCE_M, RANGE_TOLERANCE_REL = 1e-4, 1e-6  # float32 xyz round a range by ~1e-5 m at 100 m


def require(ok: bool, file: str | Path, field: str, expected: str, found: str | None = None) -> None:
    if not ok:
        raise DriveError(file, field, expected, found)


def short(value: object, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def num(x: object) -> str:
    return f"{x:.9g}"


def require_file(root: Path, name: str, expected: str = "an existing file") -> Path:
    path = root / name
    require(path.is_file(), name, WHOLE_FILE, expected, "no such file")
    return path


def require_finite(values: np.ndarray, file: str, field: str) -> None:
    bad = ~np.isfinite(values)
    if np.any(bad):
        n_nan = int(np.count_nonzero(np.isnan(values)))
        first = int(np.argwhere(bad)[0][0])
        raise DriveError(file, field, "finite values (no NaN or inf)",
                         f"{n_nan} NaN and {int(bad.sum()) - n_nan} infinite of {values.size} values "
                         f"(first at index {first})")


def require_increasing(values: np.ndarray, file: str, field: str, strict: bool = True,
                        labels: np.ndarray | None = None) -> None:
    step = np.diff(values)
    bad = np.flatnonzero(step <= 0 if strict else step < 0)
    if bad.size:
        i = int(bad[0]) + 1
        where = f"row {i}" + (f" (frame {labels[i]})" if labels is not None else "")
        raise DriveError(file, field, "strictly increasing values" if strict else "non-decreasing values",
                         f"{field} = {num(values[i])} at {where} after {num(values[i - 1])} at row {i - 1}")


def require_range(values: np.ndarray, low: float, high: float, file: str, field: str, expected: str,
                   what: str | None = None) -> None:
    """All values in [low, high]; ``what`` names the checked quantity in the message (default: field)."""
    bad = np.flatnonzero((values < low) | (values > high))
    if bad.size:
        i = int(bad[0])
        raise DriveError(file, field, expected,
                         f"{bad.size} of {values.size} values outside, the first {what or field}[{i}] = {num(values[i])}")


def require_positive(table: pd.DataFrame, column: str, file: str) -> None:
    values = table[column].to_numpy(np.float64)
    require_range(values, np.nextafter(0.0, 1.0), np.inf, file, column, "values > 0")


def require_unit_quaternions(table: pd.DataFrame, file: str) -> None:
    norm = np.linalg.norm(table[["qx", "qy", "qz", "qw"]].to_numpy(np.float64), axis=1)
    require_range(norm, 1.0 - QUATERNION_TOLERANCE, 1.0 + QUATERNION_TOLERANCE, file, "qx,qy,qz,qw",
                   f"unit quaternions (norm 1 within {QUATERNION_TOLERANCE:g})", what="|q|")


_NPZ_ERRORS = (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error)


def load_npz(root: Path, name: str) -> dict[str, np.ndarray]:
    """All arrays of an NPZ archive, loaded eagerly (decompression errors surface here)."""
    path = require_file(root, name)
    try:
        archive = np.load(path, allow_pickle=False)
    except _NPZ_ERRORS as e:
        raise DriveError(name, WHOLE_FILE, "a readable NPZ archive", f"{type(e).__name__}: {e}") from e
    require(isinstance(archive, np.lib.npyio.NpzFile), name, WHOLE_FILE, "an NPZ archive", "a single .npy array")
    with archive:
        try:
            return {key: archive[key] for key in archive.files}
        except _NPZ_ERRORS as e:
            raise DriveError(name, WHOLE_FILE, "a readable NPZ archive", f"{type(e).__name__}: {e}") from e


def load_image(root: Path, name: str) -> np.ndarray:
    path = require_file(root, name)
    try:
        return io.load_png(path)
    except OSError as e:
        raise DriveError(name, WHOLE_FILE, "a readable PNG image", str(e)) from e


def check_arrays(arrays: dict[str, np.ndarray], spec: dict[str, tuple[str, tuple[int, ...]]], file: str,
                 n: int | None = None) -> int:
    """Check that ``arrays`` holds exactly the arrays of ``spec`` with their dtypes and shapes
    [N, ...], the same N for all (and N == n when given). Returns N."""
    for name in arrays:
        require(name in spec, file, name, f"only the arrays {', '.join(spec)}", f"an unknown array '{name}'")
    for name in spec:
        require(name in arrays, file, name, "an array of this name", "the array missing")
    first = next(iter(spec))
    for name, (dtype, trailing) in spec.items():
        a = arrays[name]
        shape = "(" + ", ".join(["N", *map(str, trailing)]) + ("" if trailing else ",") + ")"
        require(a.dtype == np.dtype(dtype), file, name, f"dtype {dtype}", f"dtype {a.dtype}")
        require(a.ndim == 1 + len(trailing) and a.shape[1:] == trailing, file, name, f"shape {shape}", f"shape {a.shape}")
        require(len(a) == len(arrays[first]), file, name, f"N = {len(arrays[first])} like '{first}'", f"N = {len(a)}")
    count = len(arrays[first])
    require(n is None or count == n, file, first, f"N = {n}, the point count of the frame's scan", f"N = {count}")
    return count


def check_scan(arrays: dict[str, np.ndarray], meta: DriveMeta, frame_t: float, file: str) -> Scan:
    """Check one scan's arrays against the contract and drive.yaml; return them as a Scan."""
    # an empty scan (N = 0) is valid: a real sensor drops sweeps; the pipeline bridges it (logged)
    check_arrays(arrays, fmt.SCAN_ARRAYS, file)
    for name in ("xyz", "intensity", "t"):
        require_finite(arrays[name], file, name)
    require_range(arrays["intensity"], 0.0, 1.0, file, "intensity", "reflectance in [0, 1]")
    lidar = meta.lidar
    tol = RANGE_TOLERANCE_M + RANGE_TOLERANCE_REL * lidar.max_range_m
    require_range(np.linalg.norm(arrays["xyz"].astype(np.float64), axis=1), lidar.min_range_m - tol,
                   lidar.max_range_m + tol, file, "xyz",
                   f"ranges within drive.yaml [lidar.min_range_m, lidar.max_range_m] = [{num(lidar.min_range_m)}, "
                   f"{num(lidar.max_range_m)}] m", what="range |xyz|")
    rows, columns = meta.lidar.rows, meta.lidar.columns
    require_range(arrays["ring"], 0, rows - 1, file, "ring", f"beam indices < {rows} (lidar.elevations_deg)")
    require_range(arrays["column"], 0, columns - 1, file, "column", f"column indices < {columns} (lidar.columns)")
    half = meta.lidar.sweep_period_s / 2.0 + SWEEP_TOLERANCE_S
    require_range(arrays["t"], frame_t - half, frame_t + half, file, "t",
                   f"times within the sweep [{num(frame_t - half)}, {num(frame_t + half)}] s "
                   f"(trigger t = {num(frame_t)} s +- sweep_period_s / 2)")
    return Scan(**arrays)


def check_image(image: np.ndarray, shape: tuple[int, ...], dtype: str, file: str, what: str) -> np.ndarray:
    require(image.shape == shape and image.dtype == np.dtype(dtype), file, "image",
             f"{what}: {dtype} of shape {shape} (drive.yaml camera.height, camera.width)",
             f"{image.dtype} of shape {image.shape}")
    return image
