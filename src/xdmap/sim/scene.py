"""The city as a ray-castable scene: static objects as one Open3D RaycastingScene (Embree),
moving cars as oriented boxes intersected analytically at each ray's own time."""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import open3d as o3d
import pandas as pd

from xdmap import labels
from xdmap.sim import polyline
from xdmap.sim.city import PLATE_THICKNESS_M, ROAD_ID, SIDEWALK_ID, City

CYLINDER_SEGMENTS = 24


def _unit_meshes() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Templates: cylinder r=1 from z=0 to 1; box 1x1x1 centred in x, y with z in [0,1]; unit sphere;
    plates in their own frame: front normal +x, width along y, height along z, centred."""
    def arrays(mesh):
        return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.triangles, dtype=np.int64)

    cyl_v, cyl_t = arrays(o3d.geometry.TriangleMesh.create_cylinder(1.0, 1.0, CYLINDER_SEGMENTS, 1))
    cyl_v[:, 2] += 0.5
    box_v, box_t = arrays(o3d.geometry.TriangleMesh.create_box(1.0, 1.0, 1.0))
    box_v -= [0.5, 0.5, 0.0]
    sph_v, sph_t = arrays(o3d.geometry.TriangleMesh.create_sphere(1.0, 8))
    disc_v = cyl_v[:, [2, 0, 1]] * [1.0, 0.5, 0.5] - [0.5, 0.0, 0.0]  # axis along x, diameter 1, thickness 1
    tri2d = np.array([[-0.5, -0.5], [0.5, -0.5], [0.0, 0.5]])  # (y, z): width 1, height 1, apex up
    tri_v = np.array([[x, y, z] for x in (-0.5, 0.5) for y, z in tri2d])
    tri_t = np.array([[0, 2, 1], [3, 4, 5], [0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4], [2, 0, 3], [2, 3, 5]])
    rect_v = box_v - [0.0, 0.0, 0.5]
    return {"cylinder": (cyl_v, cyl_t), "box": (box_v, box_t), "sphere": (sph_v, sph_t),
            "circle": (disc_v, cyl_t), "triangle": (tri_v, tri_t), "rectangle": (rect_v, box_t)}


def _rotz(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def object_mesh(row, templates) -> tuple[np.ndarray, np.ndarray]:
    """World-frame vertices and triangles of one object row."""
    v, t = templates[row.shape]
    if row.shape == "cylinder":
        v = v * [row.radius, row.radius, row.height] + [row.x, row.y, row.z]
    elif row.shape == "sphere":
        v = v * row.radius + [row.x, row.y, row.z]
    elif row.shape == "box":
        v = (v * [row.length, row.width, row.height]) @ _rotz(row.yaw).T + [row.x, row.y, row.z]
    else:  # plates
        v = (v * [PLATE_THICKNESS_M, row.width, row.height]) @ _rotz(row.yaw).T + [row.x, row.y, row.z]
    return v, t


def _sidewalk_strips(city: City) -> tuple[np.ndarray, np.ndarray]:
    """Raised sidewalks with a vertical curb face on both sides of every road, stopped short of junctions."""
    p = city.params
    verts, tris, base = [], [], 0
    for points in city.polylines.values():
        s = polyline.arc_length(points)
        keep = (s > p.junction_clear_m - 1.0) & (s < s[-1] - p.junction_clear_m + 1.0)
        if keep.sum() < 2:
            continue
        q = points[keep]
        left = polyline.left_normals(q)
        for side in (1, -1):
            inner = q - side * left * p.road_half_m
            outer = q - side * left * (p.road_half_m + p.sidewalk_m)
            n = len(q)
            ring = np.concatenate([np.c_[inner, np.zeros(n)], np.c_[inner, np.full(n, p.curb_height_m)],
                                   np.c_[outer, np.full(n, p.curb_height_m)]])
            k = np.arange(n - 1)
            for lo, hi in ((0, n), (n, 2 * n)):  # curb face, then the walking surface
                a, b = lo + k, hi + k
                tris.append(np.c_[a, a + 1, b] + base)
                tris.append(np.c_[a + 1, b + 1, b] + base)
            verts.append(ring)
            base += len(ring)
    return np.concatenate(verts), np.concatenate(tris)


@dataclass
class MovingCars:
    """Cars driving along their edge at constant speed, wrapping round at the edge's end."""

    ids: np.ndarray  # [C] int64
    edge_points: list[np.ndarray]  # per car: its lane's polyline, in the car's direction of travel
    s0: np.ndarray
    speed: np.ndarray
    size: np.ndarray  # [C, 3] length, width, height

    @staticmethod
    def from_city(city: City, exclude: set[tuple[int, int]]) -> tuple["MovingCars", int]:
        """Cars in lanes the ego drives itself are left out (no car-following model): returns the count."""
        rows = [r for r in city.moving.itertuples() if (int(r.edge), int(r.direction)) not in exclude]
        lanes = []
        for r in rows:
            pts = city.polylines[int(r.edge)]
            pts = pts if r.direction > 0 else pts[::-1]
            lanes.append(pts - polyline.left_normals(pts) * city.params.lane_width_m / 2.0)
        return MovingCars(
            ids=np.array([r.id for r in rows], dtype=np.int64), edge_points=lanes,
            s0=np.array([r.s0 for r in rows]), speed=np.array([r.speed for r in rows]),
            size=np.array([[r.length, r.width, r.height] for r in rows]).reshape(-1, 3),
        ), len(city.moving) - len(rows)

    def state(self, k: int, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bottom-centre xy [..., 2] and yaw [...] of car k at the given times."""
        pts = self.edge_points[k]
        length = polyline.arc_length(pts)[-1]
        s = np.mod(self.s0[k] + self.speed[k] * np.asarray(times, dtype=np.float64), length)
        xy, t = polyline.at(pts, s)
        return xy, np.arctan2(t[..., 1], t[..., 0])


def ray_box(origins: np.ndarray, dirs: np.ndarray, centre_xy: np.ndarray, yaw: np.ndarray,
            size: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Slab test of rays against an upright box (bottom centre, yaw, [length, width, height]).

    Arrays broadcast over leading dimensions: origins/dirs [..., 3], centre_xy [..., 2], yaw [...].
    Returns distance [...] (inf on a miss) and the outward unit normal [..., 3] at the hit.
    """
    shape = np.broadcast_shapes(origins.shape[:-1], dirs.shape[:-1], centre_xy.shape[:-1], np.shape(yaw))
    c, s = np.broadcast_to(np.cos(yaw), shape), np.broadcast_to(np.sin(yaw), shape)
    rel = origins[..., :2] - centre_xy
    # rays in the box frame: rotate by -yaw about z
    o = np.stack(np.broadcast_arrays(c * rel[..., 0] + s * rel[..., 1], -s * rel[..., 0] + c * rel[..., 1],
                                     origins[..., 2]), axis=-1)
    d = np.stack(np.broadcast_arrays(c * dirs[..., 0] + s * dirs[..., 1], -s * dirs[..., 0] + c * dirs[..., 1],
                                     dirs[..., 2]), axis=-1)
    lo = np.array([-size[0] / 2, -size[1] / 2, 0.0])
    hi = np.array([size[0] / 2, size[1] / 2, size[2]])
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1, t2 = (lo - o) * inv, (hi - o) * inv
    t_near = np.nanmax(np.minimum(t1, t2), axis=-1)
    t_far = np.nanmin(np.maximum(t1, t2), axis=-1)
    hit = (t_near <= t_far) & (t_near > 0.0)
    dist = np.where(hit, t_near, np.inf)
    normal = np.zeros(dist.shape + (3,))
    if np.any(hit):
        axis = np.argmax(np.minimum(t1, t2), axis=-1)
        local = np.zeros(dist.shape + (3,))
        np.put_along_axis(local, axis[..., None], -np.sign(np.take_along_axis(d, axis[..., None], -1)), axis=-1)
        normal = np.stack([c * local[..., 0] - s * local[..., 1], s * local[..., 0] + c * local[..., 1], local[..., 2]],
                          axis=-1)
    return dist, normal


@dataclass
class Hits:
    """Ray-cast result: distance [...] float64 (inf = no hit), object [...] int64 (0 = none),
    normal [...,3] float64 world frame."""

    distance: np.ndarray
    object: np.ndarray
    normal: np.ndarray


class Scene:
    def __init__(self, city: City, moving: MovingCars):
        self.city, self.moving = city, moving
        self.templates = templates = _unit_meshes()
        verts, tris, owner = [], [], []
        base = 0
        static = city.objects[city.objects["kind"] != "moving_car"]
        for row in static.itertuples():
            v, t = object_mesh(row, templates)
            verts.append(v)
            tris.append(t + base)
            owner.append(np.full(len(t), row.id, dtype=np.int64))
            base += len(v)
        sv, st = _sidewalk_strips(city)
        verts.append(sv), tris.append(st + base), owner.append(np.full(len(st), SIDEWALK_ID, dtype=np.int64))
        base += len(sv)
        lo = np.min(city.nodes[["x", "y"]].to_numpy(), axis=0) - 500.0
        hi = np.max(city.nodes[["x", "y"]].to_numpy(), axis=0) + 500.0
        ground = np.array([[lo[0], lo[1], 0.0], [hi[0], lo[1], 0.0], [hi[0], hi[1], 0.0], [lo[0], hi[1], 0.0]])
        verts.append(ground), tris.append(np.array([[0, 1, 2], [0, 2, 3]]) + base), owner.append(np.full(2, ROAD_ID))
        self.triangle_owner = np.concatenate(owner)
        self.n_triangles = len(self.triangle_owner)
        self.raycaster = o3d.t.geometry.RaycastingScene()
        self.raycaster.add_triangles(o3d.core.Tensor(np.concatenate(verts).astype(np.float32)),
                                     o3d.core.Tensor(np.concatenate(tris).astype(np.uint32)))
        # per object id: kind index, for labels and materials
        kinds = pd.Series(range(len(labels.KIND_NAMES)), index=labels.KIND_NAMES)
        self.kind_of = np.full(int(city.objects["id"].max()) + 1, -1, dtype=np.int64)
        self.kind_of[ROAD_ID] = kinds["road"]
        self.kind_of[SIDEWALK_ID] = kinds["sidewalk"]
        self.kind_of[city.objects["id"].to_numpy()] = kinds[city.objects["kind"]].to_numpy()
        self.instance_of = np.zeros_like(self.kind_of)
        self.instance_of[city.objects["id"].to_numpy()] = city.objects["instance"].to_numpy()

    @staticmethod
    def _rays(origins: np.ndarray, dirs: np.ndarray) -> o3d.core.Tensor:
        """[N,6] float32 Open3D rays, built once per cast and shared by every scene cast against
        (written straight into float32: a paper-size image has 6.3 M rays)."""
        rays = np.empty(dirs.shape[:-1] + (6,), np.float32)
        rays[..., :3] = origins
        rays[..., 3:] = dirs
        return o3d.core.Tensor(rays.reshape(-1, 6))

    def _cast_static(self, rays: o3d.core.Tensor, shape: tuple[int, ...], nthreads: int) -> Hits:
        out = self.raycaster.cast_rays(rays, nthreads=nthreads)
        dist = out["t_hit"].numpy().astype(np.float64).reshape(shape)
        hit = np.isfinite(dist)
        prim = out["primitive_ids"].numpy().reshape(shape).astype(np.int64)
        obj = np.where(hit, self.triangle_owner[np.where(hit, prim, 0)], 0)
        normal = out["primitive_normals"].numpy().astype(np.float64).reshape(shape + (3,))
        dist[~hit] = np.inf
        return Hits(dist, obj, normal)

    def _cars_near(self, xy: np.ndarray, t: float, radius: float) -> list[int]:
        return [k for k in range(len(self.moving.ids)) if np.linalg.norm(self.moving.state(k, t)[0] - xy) <= radius]

    def car_meshes(self, origin_xy: np.ndarray, t: float, radius: float) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """(object id, world vertices [V,3], triangles) of the moving cars within radius of
        origin_xy at time t."""
        out = []
        for k in self._cars_near(np.asarray(origin_xy)[:2], t, radius):
            xy, yaw = self.moving.state(k, t)
            length, width, height = self.moving.size[k]
            row = SimpleNamespace(shape="box", x=xy[0], y=xy[1], z=0.0, length=length, width=width, height=height,
                                  yaw=float(yaw))
            out.append((int(self.moving.ids[k]), *object_mesh(row, self.templates)))
        return out

    def cast_at(self, origin: np.ndarray, dirs: np.ndarray, t: float, max_range: float, nthreads: int = 0,
                may_meet_cars=None) -> Hits:
        """Rays from one origin [3] along dirs [..., 3] at one instant (a global-shutter camera).
        Moving cars in range are meshed at time t into a second Embree scene. may_meet_cars: a
        function of those meshes that gives the rays [...] bool that can meet one of them (a
        superset; the others are not cast again), or None: every ray."""
        rays = self._rays(origin, dirs)
        hits = self._cast_static(rays, dirs.shape[:-1], nthreads)
        meshes = self.car_meshes(origin, t, max_range + 10.0)
        if not meshes:
            return hits
        cars = o3d.t.geometry.RaycastingScene()
        for _, v, tri in meshes:
            cars.add_triangles(o3d.core.Tensor(v.astype(np.float32)), o3d.core.Tensor(tri.astype(np.uint32)))
        shape = hits.distance.shape
        todo = np.flatnonzero(may_meet_cars(meshes)) if may_meet_cars is not None else np.arange(hits.distance.size)
        if not len(todo):
            return hits
        subset = rays if len(todo) == hits.distance.size else o3d.core.Tensor(rays.numpy()[todo])
        out = cars.cast_rays(subset, nthreads=nthreads)
        d = out["t_hit"].numpy()
        nearer = d < hits.distance.reshape(-1)[todo]  # float32 against float64: compared exactly, as after a cast
        at = np.unravel_index(todo[nearer], shape)
        owner = np.array([m[0] for m in meshes], dtype=np.int64)
        hits.distance[at] = d[nearer]
        hits.object[at] = owner[out["geometry_ids"].numpy()[nearer].astype(np.int64)]
        hits.normal[at] = out["primitive_normals"].numpy()[nearer]
        return hits

    def cast_sweep(self, origins: np.ndarray, dirs: np.ndarray, times: np.ndarray, max_range: float,
                   nthreads: int = 0) -> Hits:
        """A rolling-shutter sweep: column w fires from origins [W,3] along dirs [H,W,3] at times [W].
        Moving cars are intersected exactly at each column's own time, on candidate columns only:
        those whose azimuth falls within the car's angular extent seen from that column's origin."""
        hits = self._cast_static(self._rays(origins[None, :, :], dirs), dirs.shape[:-1], nthreads)
        # azimuth per column from the middle row; the top and bottom rows bound how far the other
        # rows stray from it (0 for an upright sensor, small for a tilted one)
        az_rows = np.arctan2(dirs[[0, len(dirs) // 2, -1], :, 1], dirs[[0, len(dirs) // 2, -1], :, 0])
        az_column = az_rows[1]
        az_spread = np.max(np.abs(np.angle(np.exp(1j * (az_rows - az_column))))) + 1e-3
        step = 2.0 * np.pi / dirs.shape[1]
        for k in self._cars_near(origins[len(origins) // 2, :2], float(np.median(times)), max_range + 10.0):
            cxy, cyaw = self.moving.state(k, times)
            rel = cxy - origins[:, :2]
            dist = np.linalg.norm(rel, axis=1)
            reach = np.hypot(*self.moving.size[k][:2]) / 2.0 + 0.1
            half = np.arcsin(np.clip(reach / np.maximum(dist, 1e-9), 0.0, 1.0))
            half = np.where(dist <= reach, np.pi, half)
            off = np.abs(np.angle(np.exp(1j * (az_column - np.arctan2(rel[:, 1], rel[:, 0])))))
            cols = np.flatnonzero(off <= half + az_spread + step)
            if not len(cols):
                continue
            d, n = ray_box(origins[None, cols], dirs[:, cols], cxy[None, cols], cyaw[None, cols], self.moving.size[k])
            sub = hits.distance[:, cols]
            nearer = d < sub
            if np.any(nearer):
                rows_, cols_ = np.nonzero(nearer)
                hits.distance[rows_, cols[cols_]] = d[nearer]
                hits.object[rows_, cols[cols_]] = self.moving.ids[k]
                hits.normal[rows_, cols[cols_]] = n[nearer]
        return hits
