"""Pose estimation and detection speed on one core.

- LiDAR odometry frames/s at default size (32 x 1024) and paper size (128 x 1812), on scans
  simulated along seq1 of the default city, each step predicted by the rig's simulated wheel
  odometry (benchmarks/bench_odometry.py compares other libraries);
- GTSAM batch optimisation (with marginals) at the paper's scale, 5,000 frames per sequence;
- detector throughput: the simulated detector at default and paper camera size, and the
  Mask2Former architecture with a Swin-Tiny backbone (random weights: the compute does not
  depend on them) at default camera size.
"""

from __future__ import annotations

import time

import numpy as np
import pandas as pd

from benchmarks.common import seq1_scene
from xdmap import seeding
from xdmap.geometry import se3
from xdmap.poses import graph
from xdmap.poses.estimate import PoseParams
from xdmap.poses.lidar_odometry import LidarOdometry
from xdmap.poses.quality import pose_quality
from xdmap.poses.wheel import WheelOdometry
from xdmap.sim import sensors
from xdmap.sim.drive import Rig


def odometry(default, paper, trajectory, scene, n_frames: int = 30) -> None:
    for name, cfg in (("default", default), ("paper", paper)):
        rig = Rig.from_config(cfg["sensors"])
        times = 5.0 + np.arange(n_frames) / rig.frame_rate_hz
        scans = [sensors.lidar_scan(scene, rig.lidar, rig.T_vehicle_lidar, trajectory, t, rig.lidar_noise,
                                    seeding.rng(0, "bench", k), 1)[0] for k, t in enumerate(times)]
        # the rig's simulated wheel odometry predicts each step, as in the workflow: without a
        # prediction the first step starts 1 m off at 10 m/s and the ICP never locks on
        wheel = WheelOdometry(sensors.odometry(trajectory, rig.odometry, seeding.rng(0, "bench", "odometry")))
        lo = LidarOdometry(rig.T_vehicle_lidar, rig.lidar.sweep_period_s, wheel, PoseParams().icp)
        start = time.perf_counter()
        steps = [lo.step(s.xyz, s.t, float(t)) for s, t in zip(scans, times)][1:]
        elapsed = time.perf_counter() - start
        T = trajectory.poses(times)
        err_t, _ = se3.relative_error(np.stack([s.T for s in steps]), se3.compose(se3.inverse(T[:-1]), T[1:]))
        print(f"odometry {name} {rig.lidar.rows}x{rig.lidar.columns} ({np.mean([len(s) for s in scans]) / 1e3:.0f}k "
              f"points/scan): {n_frames / elapsed:.1f} frames/s ({1e3 * elapsed / n_frames:.0f} ms/frame), "
              f"median step error {1e3 * np.median(err_t):.1f} mm")


def fusion(n_frames: int = 5000) -> None:
    rng = np.random.default_rng(0)
    t = 0.05 + 0.1 * np.arange(n_frames)
    yaw = 0.3 * np.sin(t / 30.0)  # a winding 5 km drive at 10 m/s
    heading = np.cumsum(np.r_[0.0, np.diff(yaw)]) + yaw[0]
    xy = np.cumsum(np.stack([np.cos(heading), np.sin(heading)], axis=1), axis=0)
    T = se3.from_xyz_yaw(np.c_[xy, np.zeros(n_frames)], heading)
    rel = se3.compose(se3.inverse(T[:-1]), T[1:])
    motions = [graph.Motion(r @ se3.from_xyz_yaw(rng.normal(0, 0.002, 3), rng.normal(0, 1e-4)), 0.005, 1.7e-4)
               for r in rel]
    fix_t = np.arange(0.0, t[-1], 0.1)
    fixes = np.stack([np.interp(fix_t, t, T[:, i, 3]) for i in range(3)], axis=1) + rng.normal(0, 0.3, (len(fix_t), 3))
    gnss = pd.DataFrame({"t": fix_t, "x": fixes[:, 0], "y": fixes[:, 1], "z": fixes[:, 2], "sigma_xy": 0.3, "sigma_z": 0.3})
    for bias in (0.5, 0.0):
        params = graph.FusionParams(gnss_bias_sigma_m=bias)
        start = time.perf_counter()
        fused = graph.fuse(t, motions, gnss, params)
        elapsed = time.perf_counter() - start
        q = pose_quality(fused.T, T)
        print(f"fusion {n_frames} frames, {fused.n_gnss_factors} GNSS factors, bias states {'on' if bias else 'off'}: "
              f"{elapsed:.1f} s including marginals ({fused.iterations} LM iterations); "
              f"ATE {100 * q['ate_trans_rmse_m']:.1f} cm")


def detectors(default, paper, city, trajectory, scene) -> None:
    from xdmap.detect.simulated import ErrorModel, SimulatedDetector

    for name, cfg in (("default", default), ("paper", paper)):
        rig = Rig.from_config(cfg["sensors"])
        rays = rig.camera.pixel_rays()
        frames = [sensors.camera_image(scene, rig.camera, rays, rig.T_vehicle_camera, trajectory, 5.0 + k, 0.0,
                                       seeding.rng(0, "bench", k), 1)[1] for k in range(5)]
        det = SimulatedDetector(city.objects, lambda f: frames[f], "bench", ErrorModel(), 0)
        start = time.perf_counter()
        found = sum(len(det.detect(f, None)) for f in range(len(frames)))
        elapsed = time.perf_counter() - start
        print(f"detector simulated {rig.camera.width}x{rig.camera.height}: {len(frames) / elapsed:.1f} images/s "
              f"({found / len(frames):.0f} detections/image)")
    _mask2former(Rig.from_config(default["sensors"]))


def _mask2former(rig) -> None:
    import torch
    from transformers import Mask2FormerConfig, Mask2FormerForUniversalSegmentation, SwinConfig

    torch.set_num_threads(1)
    backbone = SwinConfig(embed_dim=96, depths=[2, 2, 6, 2], num_heads=[3, 6, 12, 24], window_size=7,
                          out_features=["stage1", "stage2", "stage3", "stage4"])
    model = Mask2FormerForUniversalSegmentation(Mask2FormerConfig(backbone_config=backbone, num_labels=65,
                                                                  use_pretrained_backbone=False)).eval()
    h, w = rig.camera.height // 32 * 32, rig.camera.width // 32 * 32
    pixels = torch.rand(1, 3, h, w)
    with torch.no_grad():
        model(pixel_values=pixels)
        start = time.perf_counter()
        for _ in range(2):
            model(pixel_values=pixels)
    elapsed = (time.perf_counter() - start) / 2
    print(f"detector mask2former (Swin-T architecture, random weights) {w}x{h} on 1 CPU thread: "
          f"{1 / elapsed:.2f} images/s ({elapsed:.1f} s/image)")


def main() -> None:
    s1 = seq1_scene()
    odometry(s1.default, s1.paper, s1.trajectory, s1.scene)
    fusion()
    detectors(s1.default, s1.paper, s1.city, s1.trajectory, s1.scene)
