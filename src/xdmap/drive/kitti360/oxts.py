"""The OXTS packets: GNSS fixes aligned onto the world frame, the attitude, and the odometry from
the body velocity and rates, checked against poses.txt."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from xdmap.drive.kitti360.layout import Kitti360Error
from xdmap.drive.kitti360.text import numbers, read_timestamps, seconds, text_lines
from xdmap.geometry import se3

log = logging.getLogger(__name__)


MIN_FIT_PAIRS, MIN_FIT_SPAN_M = 5, 2.0
SIGMA_XY_FLOOR_M, SIGMA_Z_FACTOR = 0.05, 2.0
SIGMA_VEL_FLOOR_MPS, SIGMA_RATE_RADPS = 0.05, np.radians(0.2)
SIGMA_TILT_RAD = np.radians(0.05)  # OXTS RT3000 datasheet: roll and pitch 0.03 deg (1-sigma); with a margin
KITTI360_ORIGIN_LATLON = (48.9843445, 8.4295857)
EARTH_RADIUS_M = 6378137.0
ODOMETRY_MAX_MEDIAN_DEG = 0.05  # per increment (0.1 s): OXTS rates against poses.txt
YAW_SIGN_MIN_DEG = 0.01  # yaw increments of poses.txt smaller than this carry no sign
OXTS_FIELDS = ("lat", "lon", "alt", "roll", "pitch", "yaw", "vn", "ve", "vf", "vl", "vu", "ax", "ay", "az", "af",
               "al", "au", "wx", "wy", "wz", "wf", "wl", "wu", "pos_accuracy", "vel_accuracy", "navstat", "numsats",
               "posmode", "velmode", "orimode")


def read_oxts(root: Path, folder: str, origin: np.datetime64, t_span: tuple[float, float]) -> pd.DataFrame:
    """One row per OXTS sample within t_span (s): index, t and the 30 OXTS_FIELDS; samples without a
    timestamp or a data file are left out (logged)."""
    t = seconds(read_timestamps(root, f"{folder}/timestamps.txt"), origin)
    wanted = np.flatnonzero(np.isfinite(t) & (t >= t_span[0]) & (t <= t_span[1]))
    rows, missing = [], []
    for i in wanted:
        rel = f"{folder}/data/{i:010d}.txt"
        if not (root / rel).is_file():
            missing.append(int(i))
            continue
        tokens = [tok for line in text_lines(root, rel) for tok in line.split()]
        rows.append([i, t[i], *numbers(tokens, len(OXTS_FIELDS), rel, "values", OXTS_FIELDS)])
    if missing:
        log.warning("%s: %d samples without a data file left out (first %d): GNSS has no fix and odometry a gap "
                    "there", folder, len(missing), missing[0])
    table = pd.DataFrame(rows, columns=["index", "t", *OXTS_FIELDS])
    table["index"] = table["index"].astype(np.int64)
    if np.any(np.diff(table["t"].to_numpy()) <= 0):
        k = int(np.flatnonzero(np.diff(table["t"].to_numpy()) <= 0)[0]) + 1
        raise Kitti360Error(f"{folder}/timestamps.txt", f"line {int(table['index'].iat[k]) + 1}",
                            "increasing times", f"{table['t'].iat[k]:.6f} s after {table['t'].iat[k - 1]:.6f} s")
    return table


def mercator_world(lat: np.ndarray, lon: np.ndarray, alt: np.ndarray) -> np.ndarray:
    """[N,3] the devkit's KITTI-360 Mercator frame (scale and origin at the Karlsruhe lake), z = alt."""
    lat0, lon0 = KITTI360_ORIGIN_LATLON
    scale = np.cos(np.radians(lat0))

    def project(la, lo):
        return (scale * EARTH_RADIUS_M * np.radians(lo),
                scale * EARTH_RADIUS_M * np.log(np.tan(np.radians(90.0 + np.asarray(la)) / 2.0)))

    x, y = project(lat, lon)
    x0, y0 = project(lat0, lon0)
    return np.stack([x - x0, y - y0, np.asarray(alt, np.float64)], axis=1)


@dataclass(frozen=True)
class GnssAlignment:
    """T_world_mercator applied to the fixes, the pairs it was fitted on and the residual RMS (m)."""

    T: np.ndarray
    pairs: int
    rms_m: float


def align_gnss(merc: np.ndarray, t: np.ndarray, pose_t: np.ndarray, poses: np.ndarray) -> GnssAlignment:
    """The rigid transform (yaw, xy shift, z shift) taking the Mercator fixes onto the poses' positions."""
    inside = (t >= pose_t[0]) & (t <= pose_t[-1])
    src = merc[inside]
    if not inside.any():
        log.warning("GNSS: no OXTS sample inside the posed span: fixes left in the devkit's Mercator frame")
        return GnssAlignment(np.eye(4), 0, float("nan"))
    dst = se3.interpolate(pose_t, poses, t[inside])[:, :3, 3]
    span = float(np.linalg.norm(np.ptp(src[:, :2], axis=0)))
    dz = float(np.median(dst[:, 2] - src[:, 2]))
    if len(src) >= MIN_FIT_PAIRS and span >= MIN_FIT_SPAN_M:
        yaw, shift = se3.fit_rigid_2d(src[:, :2], dst[:, :2])
    else:
        yaw, shift = 0.0, np.median(dst[:, :2] - src[:, :2], axis=0)
        log.warning("GNSS: %d pairs over %.1f m, too few to fit a rotation (>= %d over >= %.0f m): shift only",
                    len(src), span, MIN_FIT_PAIRS, MIN_FIT_SPAN_M)
    T = se3.from_xyz_yaw(np.array([shift[0], shift[1], dz]), yaw)
    rms = float(np.sqrt(np.mean(np.sum((se3.apply(T, src) - dst) ** 2, axis=1))))
    log.info("GNSS: world <- Mercator: yaw %.4f deg, shift (%.3f, %.3f, %.3f) m; residual RMS %.3f m over %d "
             "pairs", np.degrees(se3.yaw_of(T)), *T[:3, 3], rms, len(src))
    return GnssAlignment(T, len(src), rms)


def attitude_table(oxts: pd.DataFrame) -> pd.DataFrame:
    """attitude.parquet rows: the OXTS roll and pitch at every sample (see the package doc, xdmap.drive.kitti360)."""
    return pd.DataFrame({"t": oxts["t"].to_numpy(np.float64), "roll": oxts["roll"].to_numpy(np.float64),
                         "pitch": oxts["pitch"].to_numpy(np.float64),
                         "sigma": np.full(len(oxts), SIGMA_TILT_RAD)})


def gnss_table(oxts: pd.DataFrame, alignment: np.ndarray) -> pd.DataFrame:
    xyz = se3.apply(alignment, mercator_world(oxts["lat"], oxts["lon"], oxts["alt"]))
    sigma_xy = np.maximum(oxts["pos_accuracy"].to_numpy(np.float64), SIGMA_XY_FLOOR_M)
    return pd.DataFrame({"t": oxts["t"].to_numpy(np.float64), "x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2],
                         "sigma_xy": sigma_xy, "sigma_z": SIGMA_Z_FACTOR * sigma_xy})


def body_velocity(oxts: pd.DataFrame) -> np.ndarray:
    """[N,3] velocity in the vehicle frame from the level-frame vf, vl, vu, roll and pitch."""
    angles = np.stack([oxts["pitch"].to_numpy(np.float64), oxts["roll"].to_numpy(np.float64)], axis=1)
    tilt = Rotation.from_euler("YX", angles)  # intrinsic: Ry(pitch) @ Rx(roll)
    return tilt.inv().apply(oxts[["vf", "vl", "vu"]].to_numpy(np.float64, copy=True))


def odometry_table(oxts: pd.DataFrame) -> pd.DataFrame:
    """Increments between consecutive OXTS samples (see the package doc, xdmap.drive.kitti360)."""
    index, t = oxts["index"].to_numpy(), oxts["t"].to_numpy(np.float64)
    pair = np.flatnonzero(np.diff(index) == 1)
    v, w = body_velocity(oxts), oxts[["wx", "wy", "wz"]].to_numpy(np.float64)
    dt = t[pair + 1] - t[pair]
    T = se3.exp(0.5 * (v[pair] + v[pair + 1]) * dt[:, None], 0.5 * (w[pair] + w[pair + 1]) * dt[:, None])
    xyz, q = se3.to_xyz_quat(T)
    vel_acc = np.maximum(0.5 * (oxts["vel_accuracy"].to_numpy()[pair] + oxts["vel_accuracy"].to_numpy()[pair + 1]),
                         SIGMA_VEL_FLOOR_MPS)
    return pd.DataFrame({"t0": t[pair], "t1": t[pair + 1], "dx": xyz[:, 0], "dy": xyz[:, 1], "dz": xyz[:, 2],
                         "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2], "qw": q[:, 3],
                         "sigma_trans": vel_acc * dt, "sigma_rot": SIGMA_RATE_RADPS * dt})


@dataclass(frozen=True)
class OdometryCheck:
    """The OXTS increments against poses.txt's motion over the same intervals: how many were compared,
    the median translation (m) and rotation (deg) differences, and of the increments whose poses.txt
    yaw turns by more than YAW_SIGN_MIN_DEG, how many the OXTS turns the other way."""

    increments: int
    median_m: float
    median_deg: float
    turning: int
    yaw_sign_disagreements: int


def check_odometry(odometry: pd.DataFrame, pose_t: np.ndarray, poses: np.ndarray, oxts_folder: str,
                   poses_file: str) -> OdometryCheck:
    """Compare the OXTS increments with poses.txt (T_world_vehicle) over the posed span; raise
    Kitti360Error naming both files when they disagree (see the package doc, xdmap.drive.kitti360), warn when nothing overlaps."""
    t0, t1 = odometry["t0"].to_numpy(), odometry["t1"].to_numpy()
    inside = (t0 >= pose_t[0]) & (t1 <= pose_t[-1])
    if not inside.any():
        log.warning("odometry vs %s: no OXTS increment inside the posed span, the frame conventions are unchecked",
                    poses_file)
        return OdometryCheck(0, float("nan"), float("nan"), 0, 0)
    rel = se3.from_xyz_quat(odometry[["dx", "dy", "dz"]].to_numpy()[inside],
                            odometry[["qx", "qy", "qz", "qw"]].to_numpy()[inside])
    P0, P1 = se3.interpolate(pose_t, poses, t0[inside]), se3.interpolate(pose_t, poses, t1[inside])
    truth = se3.compose(se3.inverse(P0), P1)
    err_t, err_r = se3.relative_error(rel, truth)
    yaw_oxts, yaw_poses = se3.yaw_of(rel), se3.yaw_of(truth)
    turning = np.abs(yaw_poses) > np.radians(YAW_SIGN_MIN_DEG)
    disagree = int((np.sign(yaw_oxts[turning]) != np.sign(yaw_poses[turning])).sum())
    check = OdometryCheck(int(inside.sum()), float(np.median(err_t)), float(np.degrees(np.median(err_r))),
                          int(turning.sum()), disagree)
    log.info("odometry vs poses.txt over %d increments: median %.4f m, %.4f deg; yaw turns the other way in %d "
             "of %d turning increments", check.increments, check.median_m, check.median_deg, disagree,
             check.turning)
    if check.median_deg > ODOMETRY_MAX_MEDIAN_DEG or 2 * disagree > check.turning > 0:
        raise Kitti360Error(f"{oxts_folder}/data", "wx, wy, wz, vf, vl, vu", f"increments that agree with "
                            f"{poses_file} (a median rotation difference <= {ODOMETRY_MAX_MEDIAN_DEG:g} deg per "
                            "increment, yaw turning the same way): KITTI-360's pose frame is x forward, y right, "
                            "z down", f"a median of {check.median_deg:.4f} deg over {check.increments} increments, "
                            f"yaw the other way in {disagree} of {check.turning}")
    return check
