"""Pose quality against the truth: ATE (absolute trajectory error) and RPE over a distance.

ATE is reported twice: in the world frame as estimated (what the map inherits, GNSS bias
included), and after the rigid SE(3) alignment (Umeyama, no scale) of the estimate onto the
truth, the usual convention of trajectory benchmarks, which removes a constant offset.
RPE over d metres compares the relative motion from each frame to the first frame at least
d metres further along the true path; a constant offset does not affect it.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from xdmap.drive import RawDrive
from xdmap.geometry import se3


def align_rigid(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """[4,4] rigid transform (rotation + translation, no scale) minimising |T src - dst|^2 (Umeyama)."""
    mu_s, mu_d = src.mean(0), dst.mean(0)
    U, _, Vt = np.linalg.svd((dst - mu_d).T @ (src - mu_s))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    R = U @ D @ Vt
    return se3.make(R, mu_d - R @ mu_s)


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else float("nan")


def wrap(angle: np.ndarray) -> np.ndarray:
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


def pose_quality(T_est: np.ndarray, T_true: np.ndarray, rpe_distance_m: float = 10.0) -> dict[str, float]:
    """ATE and RPE of estimated poses [K,4,4] against true poses [K,4,4] at the same frames."""
    if T_est.shape != T_true.shape or T_est.ndim != 3:
        raise ValueError(f"pose_quality: shapes differ, {T_est.shape} vs {T_true.shape}")
    err = T_est[:, :3, 3] - T_true[:, :3, 3]
    align = align_rigid(T_est[:, :3, 3], T_true[:, :3, 3])
    aligned = align @ T_est
    yaw_err = np.degrees(wrap(se3.yaw_of(T_est) - se3.yaw_of(T_true)))
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(T_true[:, :3, 3], axis=0), axis=1))])
    j = np.searchsorted(s, s + rpe_distance_m)
    i = np.flatnonzero(j < len(s))
    j = j[i]
    rel_est = se3.compose(se3.inverse(T_est[i]), T_est[j])
    rel_true = se3.compose(se3.inverse(T_true[i]), T_true[j])
    rpe_t, rpe_r = se3.relative_error(rel_est, rel_true)
    return {
        "frames": int(len(T_est)),
        "length_m": float(s[-1]),
        "ate_trans_rmse_m": _rms(np.linalg.norm(err, axis=1)),
        "ate_xy_rmse_m": _rms(np.linalg.norm(err[:, :2], axis=1)),
        "ate_yaw_rmse_deg": _rms(yaw_err),
        "ate_aligned_trans_rmse_m": _rms(np.linalg.norm(aligned[:, :3, 3] - T_true[:, :3, 3], axis=1)),
        "ate_aligned_yaw_rmse_deg": _rms(np.degrees(wrap(se3.yaw_of(aligned) - se3.yaw_of(T_true)))),
        "rpe_pairs": int(len(i)),
        "rpe_trans_rmse_m": _rms(rpe_t),
        "rpe_rot_rmse_deg": _rms(np.degrees(rpe_r)),
    }


GOALS = {"ate_trans_rmse_m": 0.05, "rpe_trans_rmse_m": 0.01, "rpe_rot_rmse_deg": 0.05}
"""Issue goals on the default synthetic drives: ATE <= 5 cm, RPE(10 m) <= 1 cm and <= 0.05 deg."""


def sequence_quality(drive: RawDrive, poses: pd.DataFrame, rpe_distance_m: float = 10.0) -> dict:
    """Quality of a sequence's estimated poses (artifacts.POSES rows) against its drive's truth."""
    truth = drive.truth_poses()
    if not np.array_equal(poses["frame"].to_numpy(), truth["frame"].to_numpy()):
        raise ValueError(f"{drive.meta.sequence}: the estimated poses' frames differ from "
                         f"{drive.path}/truth/poses.parquet (expected the same frames)")
    _, T_est = RawDrive.poses_matrix(poses)
    _, T_true = RawDrive.poses_matrix(truth)
    motion = poses["motion"].value_counts().to_dict()
    return {**pose_quality(T_est, T_true, rpe_distance_m),
            "median_sigma_xy_m": float(np.median(np.hypot(poses["sigma_x"], poses["sigma_y"]))),
            "steps_lidar": int(motion.get("lidar", 0)), "steps_wheel": int(motion.get("wheel", 0)),
            "steps_constant_velocity": int(motion.get("constant_velocity", 0))}


def quality_table(records: dict[str, dict]) -> pd.DataFrame:
    """One row per sequence ({sequence: sequence_quality record}) plus a frame-weighted 'all' row
    (RMSEs pooled over frames / pairs)."""
    table = pd.DataFrame([{"sequence": seq, **record} for seq, record in records.items()])
    total = {"sequence": "all", "frames": int(table["frames"].sum()), "length_m": float(table["length_m"].sum()),
             "rpe_pairs": int(table["rpe_pairs"].sum())}
    for col in table.columns:
        if col.startswith("ate_"):
            total[col] = float(np.sqrt((table[col] ** 2 * table["frames"]).sum() / table["frames"].sum()))
        elif col.startswith("rpe_") and col != "rpe_pairs":
            total[col] = float(np.sqrt((table[col] ** 2 * table["rpe_pairs"]).sum() / table["rpe_pairs"].sum()))
        elif col.startswith("steps_"):
            total[col] = int(table[col].sum())
    total["median_sigma_xy_m"] = float(table["median_sigma_xy_m"].median())
    table = pd.concat([table, pd.DataFrame([total])], ignore_index=True)
    for col, goal in GOALS.items():
        table[f"{col}_meets_goal"] = table[col] <= goal
    return table
