"""Label generation speed on one core at the paper's resolution (128 x 1812 LiDAR): 2D + 3D
XD-MAP labels per frame for the true elements of the default city within 50 m (as a map), and
the z-buffer projection against a RangeNet++-style argsort projection, in the same run.
Goals: >= 50 frames/s; the projection >= 2x faster than the argsort one."""

from __future__ import annotations


import numpy as np
import pandas as pd

from benchmarks.common import best_of, seq1_scene
from xdmap import labels, seeding
from xdmap.mapping.quality import truth_elements
from xdmap.render.range_image import project_points, project_points_argsort
from xdmap.render.xdmap_labels import LabelParams, render_xdmap
from xdmap.sim import sensors
from xdmap.sim.drive import Rig


def _map_from_truth(objects: pd.DataFrame) -> pd.DataFrame:
    t = truth_elements(objects)
    return pd.DataFrame({"element": t["truth_instance"], "class": t["label"],
                         "shape": np.where(t["shape"] == "cylinder", "cylinder", t["shape"]),
                         "x": t["x"], "y": t["y"], "z": t["z"], "radius": t["radius"], "height": t["height"],
                         "width": t["width"], "yaw": t["yaw"], "tilt_x": 0.0, "tilt_y": 0.0})


def main() -> None:
    s1 = seq1_scene()
    default, paper, city, trajectory, scene = s1.default, s1.paper, s1.city, s1.trajectory, s1.scene
    table = _map_from_truth(city.objects)
    for name, cfg in (("paper", paper), ("default", default)):
        rig = Rig.from_config(cfg["sensors"])
        t = 20.0
        scan, _ = sensors.lidar_scan(scene, rig.lidar, rig.T_vehicle_lidar, trajectory, t, rig.lidar_noise,
                                     seeding.rng(0, "bench-labels"), 1)
        T_wl = trajectory.poses(np.array([t]))[0] @ rig.T_vehicle_lidar
        near = np.hypot(table["x"] - T_wl[0, 3], table["y"] - T_wl[1, 3]) <= 50
        xyz = scan.xyz.astype(np.float64)
        t_labels, _ = best_of(lambda: render_xdmap(xyz, T_wl, table, rig.lidar, 50.0, LabelParams()), 5)
        t_zbuf, _ = best_of(lambda: project_points(xyz, rig.lidar), 5)
        t_argsort, _ = best_of(lambda: project_points_argsort(xyz, rig.lidar), 5)
        t_angles, _ = best_of(lambda: rig.lidar.project(xyz), 5)  # the pixel of each point, which both share
        out = render_xdmap(xyz, T_wl, table, rig.lidar, 50.0, LabelParams())
        zbuf, (a_index, a_range) = project_points(xyz, rig.lidar), project_points_argsort(xyz, rig.lidar)
        differ = zbuf.index != a_index
        ties = int((differ & (zbuf.range == a_range)).sum())
        print(f"labels {name} {rig.lidar.rows}x{rig.lidar.columns}, {len(xyz) / 1e3:.0f}k points, {int(near.sum())} "
              f"elements within 50 m: {1 / t_labels:.1f} frames/s ({1e3 * t_labels:.0f} ms, 2D + 3D; "
              f"{int((out.point_semantic != labels.BACKGROUND).sum())} points labelled); projection z-buffer "
              f"{1e3 * t_zbuf:.1f} ms vs argsort {1e3 * t_argsort:.1f} ms ({t_argsort / t_zbuf:.2f}x; both include "
              f"the {1e3 * t_angles:.1f} ms of SphericalLidar.project; {int(differ.sum())} pixels hold another point, "
              f"{ties} of them at an equal range)")
    print("  goals (paper resolution, one core): labels >= 50 frames/s; projection >= 2x faster than argsort")
