"""The calibration (calibration/): T_vehicle_lidar, T_vehicle_camera and K of the rectified camera
00, with the frame conventions of the package docstring."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from xdmap.drive.kitti360.layout import Kitti360Error
from xdmap.drive.kitti360.text import checked_rigid, checked_rotation, keyed_lines, numbers, short, text_lines
from xdmap.geometry import se3


F_POSE_VEHICLE = np.diag([1.0, -1.0, -1.0, 1.0])  # T_pose_vehicle = T_vehicle_pose: x forward, y right/left, z down/up


@dataclass(frozen=True)
class Calibration:
    """T_pose_cam00, T_velo_cam00 (unrectified camera 00), R_rect [3,3] (p_rect = R_rect p_cam00),
    P_rect [3,4], size (width, height) of the rectified images."""

    T_pose_cam00: np.ndarray
    T_velo_cam00: np.ndarray
    R_rect: np.ndarray
    P_rect: np.ndarray
    size: tuple[int, int]

    @property
    def T_vehicle_lidar(self) -> np.ndarray:
        return se3.compose(F_POSE_VEHICLE, self.T_pose_cam00, se3.inverse(self.T_velo_cam00))

    @property
    def K(self) -> np.ndarray:
        return self.P_rect[:, :3].copy()

    @property
    def T_vehicle_camera(self) -> np.ndarray:
        """Rectified camera 00 -> vehicle; P_rect[:, 3] = K b puts the projection centre at -b."""
        b = np.linalg.solve(self.K, self.P_rect[:, 3])
        return se3.compose(F_POSE_VEHICLE, self.T_pose_cam00, se3.make(self.R_rect.T, np.zeros(3)),
                           se3.make(np.eye(3), -b))


def read_calibration(root: Path) -> Calibration:
    pose_rel, velo_rel, persp_rel = ("calibration/calib_cam_to_pose.txt", "calibration/calib_cam_to_velo.txt",
                                     "calibration/perspective.txt")
    cam_to_pose = keyed_lines(root, pose_rel)
    if "image_00" not in cam_to_pose:
        raise Kitti360Error(pose_rel, "image_00", "a line 'image_00: 12 numbers'", "no such line")
    T_pose_cam00 = checked_rigid(numbers(cam_to_pose["image_00"], 12, pose_rel, "image_00"), pose_rel, "image_00")
    velo = [token for line in text_lines(root, velo_rel) for token in line.split()]
    T_velo_cam00 = checked_rigid(numbers(velo, 12, velo_rel, "values"), velo_rel, "values")
    persp = keyed_lines(root, persp_rel)
    for key in ("S_rect_00", "R_rect_00", "P_rect_00"):
        if key not in persp:
            raise Kitti360Error(persp_rel, key, f"a line '{key}: numbers'", "no such line")
    size = numbers(persp["S_rect_00"], 2, persp_rel, "S_rect_00")
    if np.any(size < 1) or np.any(size != np.round(size)):
        raise Kitti360Error(persp_rel, "S_rect_00", "two positive integers (width height)", short(size.tolist()))
    R_rect = checked_rotation(numbers(persp["R_rect_00"], 9, persp_rel, "R_rect_00").reshape(3, 3), persp_rel, "R_rect_00")
    P_rect = numbers(persp["P_rect_00"], 12, persp_rel, "P_rect_00").reshape(3, 4)
    K = P_rect[:, :3]
    if not (K[0, 0] > 0 and K[1, 1] > 0 and np.allclose(K[2], [0.0, 0.0, 1.0]) and K[1, 0] == 0 and K[2, 0] == 0):
        raise Kitti360Error(persp_rel, "P_rect_00", "a 3x4 projection [K | K b] with fx, fy > 0 and K's last row "
                            "0 0 1", short(P_rect.tolist()))
    calib = Calibration(T_pose_cam00, T_velo_cam00, R_rect, P_rect, (int(size[0]), int(size[1])))
    lidar_up, camera_down = calib.T_vehicle_lidar[2, 2], calib.T_vehicle_camera[2, 1]
    if not lidar_up > 0:
        raise Kitti360Error(pose_rel, "image_00", "a Velodyne upright in the vehicle frame (z up) after the pose "
                            "frame's conversion (KITTI-360's pose frame: x forward, y right, z down)",
                            f"the Velodyne's z axis at vertical component {lidar_up:+.3f} (with {velo_rel})")
    if not camera_down < 0:
        raise Kitti360Error(pose_rel, "image_00", "camera 00 upright in the vehicle frame (image y down) after "
                            "the pose frame's conversion (KITTI-360's pose frame: x forward, y right, z down)",
                            f"the camera's y axis at vertical component {camera_down:+.3f}")
    return calib
