"""The parsers of KITTI-360's text files: lines, numbers with their field names, keyed lines and
timestamps; rotations read from text are checked orthonormal and projected onto SO(3)."""

from __future__ import annotations

import functools
import re
from pathlib import Path

import numpy as np

from xdmap.drive import checks
from xdmap.drive.kitti360.layout import Kitti360Error, WHOLE_FILE
from xdmap.geometry import se3


ROTATION_TOLERANCE = 1e-3
_TIMESTAMP = re.compile(r"^(\d{4}-\d{2}-\d{2}) (\d{2}:\d{2}:\d{2}(?:\.\d{1,9})?)$")


short = functools.partial(checks.short, limit=60)
"""repr(value), cut to 60 characters (xdmap.drive.checks.short)."""


def text_lines(root: Path, rel: str) -> list[str]:
    path = root / rel
    if not path.is_file():
        raise Kitti360Error(rel, WHOLE_FILE, "an existing file", "no such file")
    try:
        return path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise Kitti360Error(rel, WHOLE_FILE, "a readable text file", f"{type(e).__name__}: {e}") from e


def numbers(tokens: list[str], count: int, rel: str, field: str, names: tuple[str, ...] | None = None) -> np.ndarray:
    """[count] float64 from text tokens; an error names the value (by ``names`` or position)."""
    if len(tokens) != count:
        raise Kitti360Error(rel, field, f"{count} numbers", f"{len(tokens)} values")
    out = np.empty(count)
    for i, token in enumerate(tokens):
        try:
            out[i] = float(token)
        except ValueError:
            out[i] = np.nan
        if not np.isfinite(out[i]):
            where = f"{field}: {names[i]}" if names else field
            raise Kitti360Error(rel, where, "a finite number" if names else f"{count} finite numbers",
                                short(token) if names else f"value {i + 1} = {short(token)}")
    return out


def keyed_lines(root: Path, rel: str) -> dict[str, list[str]]:
    """'name: values' lines -> {name: value tokens} (blank lines skipped)."""
    out = {}
    for n, line in enumerate(text_lines(root, rel), 1):
        if not line.strip():
            continue
        key, sep, rest = line.partition(":")
        if not sep:
            raise Kitti360Error(rel, f"line {n}", "'name: values'", short(line))
        out[key.strip()] = rest.split()
    return out


def checked_rotation(R: np.ndarray, rel: str, field: str) -> np.ndarray:
    """The nearest rotation to R (SVD), if R is one within ROTATION_TOLERANCE."""
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    if err > ROTATION_TOLERANCE or np.linalg.det(R) <= 0:
        raise Kitti360Error(rel, field, f"a rotation (R^T R = I within {ROTATION_TOLERANCE:g}, det R = +1)",
                            f"max |R^T R - I| = {err:.3g}, det R = {np.linalg.det(R):.6g}")
    u, _, vt = np.linalg.svd(R)
    return u @ vt


def checked_rigid(values: np.ndarray, rel: str, field: str) -> np.ndarray:
    """[4,4] from 12 row-major numbers of a 3x4 [R | t]."""
    M = values.reshape(3, 4)
    return se3.make(checked_rotation(M[:, :3], rel, field), M[:, 3])


def read_timestamps(root: Path, rel: str) -> np.ndarray:
    """[N] datetime64[ns] of the file's lines, NaT where a line is empty (no sample)."""
    values = []
    for n, line in enumerate(text_lines(root, rel), 1):
        text = line.strip()
        if not text:
            values.append(np.datetime64("NaT"))
            continue
        match = _TIMESTAMP.match(text)
        if match is None:
            raise Kitti360Error(rel, f"line {n}", "a time 'YYYY-MM-DD HH:MM:SS.fffffffff'", short(text))
        try:
            values.append(np.datetime64(f"{match.group(1)}T{match.group(2)}", "ns"))
        except ValueError as e:
            raise Kitti360Error(rel, f"line {n}", "a valid date and time", short(text)) from e
    return np.array(values, dtype="datetime64[ns]")


def seconds(times: np.ndarray, origin: np.datetime64) -> np.ndarray:
    """[N] float64 seconds since ``origin``, NaN for NaT."""
    ns = (times - origin).astype("timedelta64[ns]").astype(np.int64).astype(np.float64) / 1e9
    return np.where(np.isnat(times), np.nan, ns)
