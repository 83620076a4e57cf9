"""Deterministic, atomic file writing: the same data always gives the same bytes.

``np.savez`` stamps the current time into its zip entries, so two runs of the same seed
would differ byte for byte; :func:`save_npz` writes fixed timestamps instead. Every
writer goes to a temporary sibling first and renames it into place, so a crash never
leaves a half-written file under the final name.

A temporary is named ``.<name>.<pid>@<host>.<random>.tmp`` (``.old`` for a replaced folder on
its way out). A writer killed outright (kill -9, an out-of-memory kill) cannot remove its own,
so the next writer of the same path removes every one whose process is gone on this host
(:func:`remove_stale`), and logs it: a rerun of a killed job leaves nothing behind.
"""

from __future__ import annotations

import contextlib
import errno
import glob
import io
import logging
import os
import re
import shutil
import socket
import tempfile
import zipfile
from pathlib import Path
from typing import Callable, Iterator

import cv2
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import yaml

_ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)
log = logging.getLogger(__name__)


def _host() -> str:
    return re.sub(r"[^A-Za-z0-9_-]", "_", socket.gethostname())


_TEMPORARY = re.compile(r"^\..+\.\d+@[A-Za-z0-9_-]+\..+\.tmp$")


def _tmp_prefix(path: Path) -> str:
    return f".{path.name}.{os.getpid()}@{_host()}."


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def remove_stale(path: str | Path) -> list[Path]:
    """Remove the temporaries of ``path`` that writers killed on this host left behind (their
    process no longer runs); return them. Those of running writers and other hosts stay."""
    path = Path(path)
    if any(_TEMPORARY.match(p.name) for p in path.parents):  # inside a fresh temporary folder: nothing is stale
        return []
    pattern = re.compile(rf"^\.{re.escape(path.name)}\.(\d+)@([A-Za-z0-9_-]+)\.")
    removed = []
    for sibling in sorted(path.parent.glob(f".{glob.escape(path.name)}.*")):
        m = pattern.match(sibling.name)
        if m is None or m.group(2) != _host() or _running(int(m.group(1))):
            continue
        if sibling.is_dir() and not sibling.is_symlink():
            shutil.rmtree(sibling, ignore_errors=True)
        else:
            sibling.unlink(missing_ok=True)
        log.warning("removed %s, left by a writer of %s that was killed (process %s)", sibling, path, m.group(1))
        removed.append(sibling)
    return removed


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


STORAGE_ERRORS = {errno.ENOSPC: "the disk is full", errno.EDQUOT: "the disk quota is used up",
                  errno.EROFS: "the file system is read-only", errno.EFBIG: "the file is larger than the file system allows"}
"""OSError numbers that say the results' storage refused a write, whatever the writer."""


@contextlib.contextmanager
def _storage_named(path: Path) -> Iterator[None]:
    """Re-raise a write refused by the storage (STORAGE_ERRORS) as an OSError that names the result
    being written, not the temporary, and says that nothing took its name."""
    try:
        yield
    except OSError as err:
        if err.errno not in STORAGE_ERRORS or str(path) in str(err.args[-1]):
            raise
        raise OSError(err.errno, f"{path}: not written: {STORAGE_ERRORS[err.errno]} ({os.strerror(err.errno)}); "
                                 "nothing was left under its name, and the previous version, if any, is kept "
                                 "(expected a writable results folder with free space)") from err


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; move it onto ``path`` only on success. The result
    gets the permissions of a normally created file (mkstemp's are owner-only). A full or read-only
    disk is an OSError naming ``path`` (:data:`STORAGE_ERRORS`)."""
    path = Path(path)
    with _storage_named(path):
        path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale(path)
        fd, tmp = tempfile.mkstemp(prefix=_tmp_prefix(path), suffix=".tmp" + path.suffix, dir=path.parent)
        os.close(fd)
        tmp_path = Path(tmp)
        try:
            yield tmp_path
            os.chmod(tmp_path, 0o666 & ~_umask())
            os.replace(tmp_path, path)
        finally:
            tmp_path.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_dir(path: str | Path) -> Iterator[Path]:
    """Yield a fresh temporary directory beside ``path``; it replaces ``path`` on success, with the
    permissions of a normally created folder (mkdtemp's are owner-only). A full or read-only disk
    is an OSError naming ``path``."""
    path = Path(path)
    with _storage_named(path):
        path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale(path)
        tmp = Path(tempfile.mkdtemp(prefix=_tmp_prefix(path), suffix=".tmp", dir=path.parent))
        try:
            yield tmp
            os.chmod(tmp, 0o777 & ~_umask())
            old = None
            if path.exists() or path.is_symlink():
                # move the old folder aside first: a crash in between never loses both versions
                old = Path(tempfile.mkdtemp(prefix=_tmp_prefix(path), suffix=".old", dir=path.parent))
                os.replace(path, old / "previous")
            os.replace(tmp, path)
            if old is not None:
                shutil.rmtree(old)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp)


@contextlib.contextmanager
def npz_writer(path: str | Path) -> Iterator[Callable[[str, np.ndarray], None]]:
    """Stream arrays one at a time into a compressed NPZ: yields ``add(name, array)``. Fixed zip
    timestamps (the same arrays in the same order give the same bytes); the file appears under
    its name only when the block ends without error. Memory holds one array, not the archive."""
    with atomic_path(path) as tmp, zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        added: set[str] = set()

        def add(name: str, array: np.ndarray) -> None:
            if name in added:
                raise ValueError(f"{path}: array {name!r} written twice")
            added.add(name)
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.ascontiguousarray(array), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_EPOCH)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, buf.getvalue())

        yield add


def save_npz(path: str | Path, **arrays: np.ndarray) -> None:
    """Compressed NPZ with fixed zip timestamps (byte-identical for identical arrays)."""
    with npz_writer(path) as add:
        for name in sorted(arrays):
            add(name, arrays[name])


class NpzMembers:
    """Random access to the arrays of an NPZ archive, one member at a time: the zip's directory
    is read once, and each :meth:`read` inflates only that member. The file stays open; a
    forked or unpickled copy opens its own."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._zip: zipfile.ZipFile | None = None
        self._pid = -1
        self.names = frozenset(n[:-4] for n in self._open().namelist() if n.endswith(".npy"))

    def _open(self) -> zipfile.ZipFile:
        if self._zip is None or self._pid != os.getpid():
            self._zip, self._pid = zipfile.ZipFile(self.path), os.getpid()
        return self._zip

    def read(self, name: str) -> np.ndarray:
        """The member's array; KeyError if there is none, ValueError/OSError if it is corrupt."""
        with self._open().open(f"{name}.npy") as f:
            return np.lib.format.read_array(f, allow_pickle=False)

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_zip": None, "_pid": -1}


def link_or_copy(src: str | Path, dst: str | Path) -> None:
    """``dst`` as a hard link of ``src`` (a copy across file systems), its folder made."""
    dst = Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


def save_parquet(path: str | Path, table: pd.DataFrame) -> None:
    """Parquet without the pandas index, written atomically, with a CRC-32 of every page (readers
    verify them: a flipped bit fails the read instead of changing a value)."""
    with atomic_path(path) as tmp:
        pq.write_table(pa.Table.from_pandas(table, preserve_index=False), tmp, write_page_checksum=True)


def save_yaml(path: str | Path, data: dict) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(yaml.safe_dump(data, sort_keys=False, default_flow_style=None))


def save_png(path: str | Path, image: np.ndarray) -> None:
    """PNG of a [H,W] or [H,W,3] RGB / [H,W,4] RGBA uint8 or [H,W] uint16 image (RGB order, not
    OpenCV's BGR)."""
    image = np.ascontiguousarray(image)
    if image.ndim == 3:
        image = np.ascontiguousarray(image[..., [2, 1, 0, 3][: image.shape[2]]])
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise OSError(f"could not encode PNG for {path}")
    with atomic_path(path) as tmp:
        tmp.write_bytes(data.tobytes())


def load_png(path: str | Path) -> np.ndarray:
    """Inverse of :func:`save_png`: [H,W] grey, [H,W,3] RGB or [H,W,4] RGBA (OpenCV reads BGR(A));
    raises OSError naming the file when it cannot be decoded."""
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise OSError(f"{path}: not a readable PNG image")
    if image.ndim == 3:
        return image[..., [2, 1, 0, 3][: image.shape[2]]].copy()
    return image
