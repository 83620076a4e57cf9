"""Velodyne scans: the .bin files as the contract's scans (a point's time from its azimuth, its
ring from its elevation), the sweep period from the triggers, and the scans' statistics."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from xdmap.drive.format import Scan
from xdmap.drive.kitti360.layout import Kitti360Error, WHOLE_FILE
from xdmap.geometry.spherical import SphericalLidar

log = logging.getLogger(__name__)


NOMINAL_SWEEP_S = 0.1
DEFAULT_COLUMNS = 2048  # RangeNet++'s width for the HDL-64E (~2083 firings per turn at 10 Hz)
MAX_RANGE_M = 120.0  # HDL-64E datasheet
_UPPER = 2.0 - np.arange(32) / 3.0
HDL64E_ELEVATIONS_DEG = np.concatenate([_UPPER, _UPPER[-1] - 0.5 * (np.arange(32) + 1.0)])
CHECK_RANGE_M, MAX_RESIDUAL_SAMPLES = 20.0, 200_000
JITTER_TOLERANCE_S = 1e-7  # intervals this close to the nominal sweep count as equal (ns timestamps, float s)


def read_velodyne(root: Path, rel: str) -> np.ndarray:
    """[N,4] float32 (x, y, z, reflectance) of a .bin, every value finite. The reflectance is as stored:
    the devkit states no range; velodyne_scan clips it to the contract's [0, 1] and counts."""
    path = root / rel
    if not path.is_file():
        raise Kitti360Error(rel, WHOLE_FILE, "an existing file", "no such file")
    size = path.stat().st_size
    if size % 16:
        raise Kitti360Error(rel, WHOLE_FILE, "float32 N x 4 (x, y, z, reflectance): a size that is a multiple of "
                            "16 bytes", f"{size} bytes")
    points = np.fromfile(path, dtype="<f4").reshape(-1, 4)
    bad = ~np.isfinite(points)
    if bad.any():
        raise Kitti360Error(rel, ("x", "y", "z", "reflectance")[int(np.argwhere(bad)[0][1])], "finite values",
                            f"{int(bad.sum())} NaN or inf, the first at point {int(np.argwhere(bad)[0][0])}")
    return points.astype(np.float32, copy=False)


def sweep_period(triggers: np.ndarray, nominal: float = NOMINAL_SWEEP_S) -> float:
    """The nominal sweep, shortened to the shortest trigger interval if jitter brings two closer."""
    gaps = np.diff(np.asarray(triggers, np.float64))
    sweep = float(gaps.min()) if gaps.size and gaps.min() < nominal - JITTER_TOLERANCE_S else nominal
    if sweep < nominal:
        log.info("sweep period %.6f s instead of the nominal %.3f s: the shortest trigger interval (timestamp "
                 "jitter; points' times at the rear are off by up to %.1f ms)", sweep, nominal, (nominal - sweep) * 500)
    return sweep


def nearest_ring(elevation_deg: np.ndarray, elevations_deg: np.ndarray) -> np.ndarray:
    """[N] uint16 index of the nearest beam (0 = highest), clamped to the end beams."""
    bounds = (elevations_deg[:-1] + elevations_deg[1:]) / 2.0
    return np.searchsorted(-bounds, -np.asarray(elevation_deg), side="right").astype(np.uint16)


@dataclass
class ScanStats:
    """Counts over the converted scans (logged at the end)."""

    points: int = 0
    at_origin_or_far: int = 0
    outside_fov: int = 0
    reflectance_clipped: int = 0  # points whose reflectance lay outside [0, 1] (clipped into it)
    reflectance_range: tuple[float, float] = (np.inf, -np.inf)  # as stored, over the kept points
    residuals: list = field(default_factory=list)  # |elevation - beam| (deg) of far points, a sample


def velodyne_scan(points: np.ndarray, t_trigger: float, lidar: SphericalLidar, stats: ScanStats) -> Scan:
    """A contract Scan from [N,4] velodyne points: per-point time, ring and column (see the package doc, xdmap.drive.kitti360)."""
    xyz64 = points[:, :3].astype(np.float64)
    rng = np.linalg.norm(xyz64, axis=1)
    keep = (rng > 0.0) & (rng >= lidar.min_range_m) & (rng <= lidar.max_range_m)
    stats.points += len(points)
    stats.at_origin_or_far += int((~keep).sum())
    points, xyz64, rng = points[keep], xyz64[keep], rng[keep]
    _, column, _, valid, az, elevation = lidar.project_angles(xyz64)
    ring = nearest_ring(elevation, lidar.elevations_deg)
    stats.outside_fov += int((~valid).sum())
    if sum(len(r) for r in stats.residuals) < MAX_RESIDUAL_SAMPLES:
        far = rng > CHECK_RANGE_M
        stats.residuals.append(np.abs(elevation[far] - lidar.elevations_deg[ring[far]])[::10])
    t = t_trigger + lidar.sweep_period_s * ((np.pi - az) / (2.0 * np.pi) - 0.5)
    reflectance = points[:, 3]
    if len(reflectance):
        low, high = stats.reflectance_range
        stats.reflectance_range = (min(low, float(reflectance.min())), max(high, float(reflectance.max())))
        stats.reflectance_clipped += int(((reflectance < 0) | (reflectance > 1)).sum())
    return Scan(xyz=np.ascontiguousarray(points[:, :3], dtype=np.float32),
                intensity=np.clip(reflectance, 0.0, 1.0).astype(np.float32),
                t=t.astype(np.float64), ring=ring, column=column.astype(np.uint16))


def log_scans(drive: str, stats: ScanStats) -> None:
    residual = np.concatenate(stats.residuals) if stats.residuals else np.zeros(0)
    log.info("%s: reflectance as stored in [%.4g, %.4g]", drive, *stats.reflectance_range)
    if stats.reflectance_clipped:
        log.warning("%s: %d points' reflectance outside [0, 1], clipped into it (the contract's range)", drive,
                    stats.reflectance_clipped)
    log.info("%s: %d points, %d dropped (at the origin or beyond max range), %d outside the beam table's vertical "
             "FOV (kept on the end rings); median |elevation - beam| beyond %.0f m: %s deg", drive, stats.points,
             stats.at_origin_or_far, stats.outside_fov, CHECK_RANGE_M,
             f"{np.median(residual):.3f}" if residual.size else "n/a")
