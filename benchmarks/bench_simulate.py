"""Simulation speed at paper size (128 x 1812 LiDAR, 4096 x 1536 camera) and default size,
on one core (Embree with nthreads=1), and the simulated detector on the simulated images.
Goals: a paper-size scan <= 50 ms, a paper-size image <= 1 s."""

from __future__ import annotations


import numpy as np

from benchmarks.common import best_of, seq1_scene
from xdmap import seeding
from xdmap.detect.simulated import ErrorModel, SimulatedDetector
from xdmap.sim import sensors
from xdmap.sim.drive import Rig


def main() -> None:
    s1 = seq1_scene()
    default, paper, trajectory, scene = s1.default, s1.paper, s1.trajectory, s1.scene
    times = np.linspace(2.0, trajectory.duration - 2.0, 5)
    print(f"simulate: city 'town' with {scene.n_triangles} static triangles, {len(scene.moving.ids)} moving cars; "
          f"best of 5 frames along seq1, nthreads=1")
    for name, cfg in (("paper", paper), ("default", default)):
        rig = Rig.from_config(cfg["sensors"])
        rng = seeding.rng(0, "bench")
        rays = rig.camera.pixel_rays()
        scan_s, scan = best_of(lambda: [sensors.lidar_scan(scene, rig.lidar, rig.T_vehicle_lidar, trajectory, t,
                                                         rig.lidar_noise, rng, 1) for t in times], 2)
        image_s, shot = best_of(lambda: [sensors.camera_image(scene, rig.camera, rays, rig.T_vehicle_camera, trajectory, t,
                                                            rig.camera_noise_dn, rng, 1) for t in times], 1)
        detector = SimulatedDetector(s1.city.objects, lambda k: shot[k][1], "bench",
                                     ErrorModel(**cfg["detector"]["simulated"]), 0)
        detect_s, found = best_of(lambda: [detector.detect(k, shot[k][0]) for k in range(len(times))], 2)
        per_scan, per_image = scan_s / len(times), image_s / len(times)
        h, w = rig.lidar.shape
        print(f"  {name:8s} LiDAR {h}x{w} ({h * w / 1e3:.0f}k rays, {np.mean([len(s[0]) for s in scan]) / 1e3:.0f}k returns):"
              f" {per_scan * 1e3:7.1f} ms/scan  ({1 / per_scan:6.1f} scans/s)")
        print(f"  {name:8s} camera {rig.camera.width}x{rig.camera.height}: {per_image * 1e3:7.1f} ms/image"
              f" ({1 / per_image:6.1f} images/s); frame (scan + image) {1 / (per_scan + per_image):6.2f} frames/s")
        print(f"  {name:8s} simulated detector on those images: {detect_s / len(times) * 1e3:7.1f} ms/image"
              f" ({np.mean([len(f) for f in found]):.0f} detections each)")
    print("  goals (paper size, one core): scan <= 50 ms, image <= 1000 ms")


if __name__ == "__main__":
    main()
