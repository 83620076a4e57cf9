"""The map as a triangle mesh (PLY) for viewers: cylinders and plates coloured by class."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import open3d as o3d
import pandas as pd

from xdmap import io, labels
from xdmap.geometry.primitives import CYLINDER, cylinder_axis, plate_corners


EMPTY_PLY = ("ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\n"
             "element face 0\nproperty list uchar int vertex_indices\nend_header\n")


def map_mesh(table: pd.DataFrame) -> o3d.geometry.TriangleMesh:
    mesh = o3d.geometry.TriangleMesh()
    for _, row in table.iterrows():
        colour = np.array(labels.CLASSES[int(row["class"])][1]) / 255.0
        if row["shape"] == CYLINDER:
            part = o3d.geometry.TriangleMesh.create_cylinder(row["radius"], row["height"], 24, 1)
            foot, top = cylinder_axis(row)
            axis = (top - foot) / np.linalg.norm(top - foot)
            v = np.cross([0.0, 0.0, 1.0], axis)
            angle = np.arccos(np.clip(axis[2], -1, 1))
            R = o3d.geometry.get_rotation_matrix_from_axis_angle(v / max(np.linalg.norm(v), 1e-12) * angle)
            part.rotate(R, center=np.zeros(3))
            part.translate((foot + top) / 2)
        else:
            corners = plate_corners(row)
            centre = corners.mean(0)
            verts = np.vstack([centre, corners])
            k = len(corners)
            tris = [[0, 1 + i, 1 + (i + 1) % k] for i in range(k)] + [[0, 1 + (i + 1) % k, 1 + i] for i in range(k)]
            part = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(verts), o3d.utility.Vector3iVector(tris))
        part.paint_uniform_color(colour)
        mesh += part
    return mesh


def save_ply(path: str | Path, table: pd.DataFrame) -> None:
    """Write the map mesh atomically (an empty map gives a valid, empty PLY)."""
    mesh = map_mesh(table)
    with io.atomic_path(path) as tmp:
        if len(mesh.vertices) == 0:  # Open3D refuses to write an empty mesh; an empty PLY is valid
            tmp.write_text(EMPTY_PLY)
        elif not o3d.io.write_triangle_mesh(str(tmp), mesh):
            raise OSError(f"{path}: Open3D could not write the PLY mesh")
