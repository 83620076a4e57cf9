"""A synthetic city: a perturbed grid of junctions joined by curved two-lane roads, lined
with the three object classes and with look-alike distractors, in one metric world frame.

Object table (one row per rigid part; ``instance`` groups the parts of one physical object):

    id        int64   object id (0 nothing, 1 road surface, 2 sidewalks/curbs, 3.. objects)
    kind      str     a key of labels.KINDS
    label     uint8   semantic class (labels.py)
    instance  int64   id of the physical object the part belongs to (a mast arm -> its mast)
    shape     str     cylinder | box | sphere | rectangle | circle | triangle
    x, y, z   float64 cylinder/box: bottom centre; sphere and plates: centre (m)
    radius    float64 cylinder, sphere (m)
    height    float64 cylinder, box, plates (m)
    width     float64 box (across), plates (m)
    length    float64 box (along yaw) (m)
    yaw       float64 box heading; plates: facing direction, the azimuth of the front normal (rad)
Unused parameters are NaN. Moving cars have NaN position: they move (see ``moving``).
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import yaml
from scipy.spatial import cKDTree

from xdmap import io, labels
from xdmap.artifacts import ArtifactError
from xdmap.sim import polyline

log = logging.getLogger(__name__)

ROAD_ID, SIDEWALK_ID, FIRST_OBJECT_ID = 1, 2, 3
PLATE_THICKNESS_M = 0.02
OBJECT_COLUMNS = ["id", "kind", "label", "instance", "shape", "x", "y", "z", "radius", "height", "width", "length", "yaw"]


@dataclass(frozen=True)
class CityParams:
    nx: int
    ny: int
    block_m: float
    jitter_m: float
    curve_m: float
    lane_width_m: float
    parking_lane_m: float
    sidewalk_m: float
    curb_height_m: float
    density_per_km: dict[str, float]
    tl_junction_fraction: float
    tl_mast_fraction: float
    tl_crossings_per_km: float
    sign_away_fraction: float
    setback_m: float
    building_height_m: tuple[float, float]
    moving_cars: int

    @staticmethod
    def from_config(city: dict) -> "CityParams":
        g, r, tl, b = city["grid"], city["road"], city["traffic_lights"], city["buildings"]
        return CityParams(
            nx=g["nx"], ny=g["ny"], block_m=g["block_m"], jitter_m=g["jitter_m"], curve_m=g["curve_m"],
            lane_width_m=r["lane_width_m"], parking_lane_m=r["parking_lane_m"], sidewalk_m=r["sidewalk_m"],
            curb_height_m=r["curb_height_m"], density_per_km=dict(city["density_per_km"]),
            tl_junction_fraction=tl["junction_fraction"], tl_mast_fraction=tl["mast_fraction"],
            tl_crossings_per_km=tl["crossings_per_km"],
            sign_away_fraction=city["sign_away_fraction"], setback_m=b["setback_m"],
            building_height_m=tuple(b["height_m"]), moving_cars=city["moving_cars"],
        )

    @property
    def road_half_m(self) -> float:
        """Centre line to curb."""
        return self.lane_width_m + self.parking_lane_m

    @property
    def junction_clear_m(self) -> float:
        """Distance from a junction centre inside which nothing is placed along an edge."""
        return self.road_half_m + self.sidewalk_m + 1.0


@dataclass
class City:
    """nodes: node, i, j, x, y. edges: edge, a, b, length. polylines: edge -> [K,2] (a to b).
    objects: the object table above. moving: id, edge, s0, speed, direction (+1 a->b), length, width, height."""

    name: str
    params: CityParams
    nodes: pd.DataFrame
    edges: pd.DataFrame
    polylines: dict[int, np.ndarray]
    objects: pd.DataFrame
    moving: pd.DataFrame

    def node_index(self, i: int, j: int) -> int:
        return int(i * self.params.ny + j)

    def save(self, folder: str | Path) -> None:
        """The city folder, atomically: city.yaml (its name and parameters: loading needs no
        config) and its tables as Parquet."""
        roads = pd.concat([pd.DataFrame({"edge": e, "k": np.arange(len(p)), "x": p[:, 0], "y": p[:, 1]})
                           for e, p in sorted(self.polylines.items())], ignore_index=True)
        parts = {"nodes": self.nodes, "edges": self.edges, "roads": roads, "objects": self.objects,
                 "moving": self.moving}
        params = {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self.params).items()}
        with io.atomic_dir(folder) as tmp:
            io.save_yaml(tmp / "city.yaml", {"artifact": "city", "name": self.name, "params": params})
            for name, table in parts.items():
                io.save_parquet(tmp / f"{name}.parquet", table[list(_CITY_TABLES[name])])

    @staticmethod
    def load(folder: str | Path) -> "City":
        """A city folder written by :meth:`save`, checked (ArtifactError naming the file and field)."""
        folder = Path(folder)
        try:
            meta = yaml.safe_load((folder / "city.yaml").read_text())
        except (OSError, yaml.YAMLError) as err:
            raise ArtifactError(folder / "city.yaml", "file", "the city's name and parameters (YAML)", str(err)) from err
        if not isinstance(meta, dict) or meta.get("artifact") != "city":
            raise ArtifactError(folder / "city.yaml", "artifact", "a city artifact", repr(meta))
        try:
            params = CityParams(**{**meta["params"], "building_height_m": tuple(meta["params"]["building_height_m"])})
        except (KeyError, TypeError) as err:
            raise ArtifactError(folder / "city.yaml", "params", "every CityParams field", repr(err)) from err
        read = {}
        for name, columns in _CITY_TABLES.items():
            path = folder / f"{name}.parquet"
            try:
                read[name] = pd.read_parquet(path)
            except (OSError, pa.ArrowException) as err:
                raise ArtifactError(path, "file", f"the city's {name} table", str(err)) from err
            missing = [c for c in columns if c not in read[name].columns]
            if missing:
                raise ArtifactError(path, missing[0], f"the columns {list(columns)}", "missing")
        polylines = {int(e): g.sort_values("k")[["x", "y"]].to_numpy() for e, g in read["roads"].groupby("edge")}
        return City(str(meta["name"]), params, read["nodes"], read["edges"], polylines, read["objects"],
                    read["moving"])


_CITY_TABLES = {
    "nodes": ("node", "i", "j", "x", "y"),
    "edges": ("edge", "a", "b", "length"),
    "roads": ("edge", "k", "x", "y"),
    "objects": ("id", "kind", "label", "instance", "shape", "x", "y", "z", "radius", "height", "width", "length", "yaw"),
    "moving": ("id", "edge", "s0", "speed", "direction", "length", "width", "height"),
}
"""The city folder's tables (``{name}.parquet``) and the columns each holds."""


def build_city(name: str, params: CityParams, rng: np.random.Generator) -> City:
    """Roads first, then the objects beside them, then the facades behind the sidewalks."""
    nodes = _junctions(params, rng)
    edges, polylines = _roads(nodes, params, rng)
    placer = _Placer(params, polylines, rng)
    placer.traffic_lights(nodes, edges)
    placer.along_roads()
    placer.buildings()
    objects = placer.table()
    moving = _moving_cars(edges, params, rng, first_id=int(objects["id"].max()) + 1 if len(objects) else FIRST_OBJECT_ID)
    car_rows = pd.DataFrame({"id": moving["id"], "kind": "moving_car", "label": labels.BACKGROUND, "instance": moving["id"],
                             "shape": "box", "length": moving["length"], "width": moving["width"], "height": moving["height"]})
    objects = pd.concat([objects, car_rows], ignore_index=True)[OBJECT_COLUMNS]
    objects = objects.astype({"id": "int64", "label": "uint8", "instance": "int64"})
    counts = objects["kind"].value_counts().to_dict()
    log.info("city %s: %d junctions, %d roads (%.2f km), objects %s; %d placements refused (too close to "
             "another object, or a facade reaching a road)", name, len(nodes), len(edges),
             edges["length"].sum() / 1000.0, dict(sorted(counts.items())), placer.rejected)
    return City(name, params, nodes, edges, polylines, objects, moving)


def _junctions(p: CityParams, rng: np.random.Generator) -> pd.DataFrame:
    i, j = np.meshgrid(np.arange(p.nx), np.arange(p.ny), indexing="ij")
    xy = np.stack([i.ravel(), j.ravel()], axis=1) * p.block_m + rng.uniform(-p.jitter_m, p.jitter_m, (i.size, 2))
    return pd.DataFrame({"node": np.arange(i.size), "i": i.ravel(), "j": j.ravel(), "x": xy[:, 0], "y": xy[:, 1]})


def _roads(nodes: pd.DataFrame, p: CityParams, rng: np.random.Generator) -> tuple[pd.DataFrame, dict[int, np.ndarray]]:
    """Every pair of grid neighbours is joined by a road that bulges sideways by up to curve_m."""
    xy = nodes[["x", "y"]].to_numpy()
    rows, polylines = [], {}
    for a in range(len(nodes)):
        ia, ja = nodes.at[a, "i"], nodes.at[a, "j"]
        for di, dj in ((1, 0), (0, 1)):
            if ia + di >= p.nx or ja + dj >= p.ny:
                continue
            b = int((ia + di) * p.ny + ja + dj)
            chord = xy[b] - xy[a]
            length = np.linalg.norm(chord)
            u = np.linspace(0.0, 1.0, max(int(length / 2.0), 8) + 1)[:, None]
            normal = np.array([-chord[1], chord[0]]) / length
            bulge = rng.uniform(-p.curve_m, p.curve_m)
            points = xy[a] + u * chord + bulge * np.sin(np.pi * u) * normal
            edge = len(rows)
            polylines[edge] = points
            rows.append({"edge": edge, "a": a, "b": b, "length": polyline.arc_length(points)[-1]})
    return pd.DataFrame(rows), polylines


class _Placer:
    """Places objects, refusing any that would stand within min_gap of another."""

    MIN_GAP_M = 1.2

    def __init__(self, p: CityParams, polylines: dict[int, np.ndarray], rng: np.random.Generator):
        self.p, self.polylines, self.rng = p, polylines, rng
        self.rows: list[dict] = []
        self.footprints: list[np.ndarray] = []  # [2] positions of placed standing objects
        self.next_id = FIRST_OBJECT_ID
        self.road_points = np.concatenate([polyline.resample(q, 1.0) for q in polylines.values()])
        self.road_tree = cKDTree(self.road_points)
        self.rejected = 0

    # --- bookkeeping -------------------------------------------------------------------
    def _free(self, xy: np.ndarray, gap: float | None = None) -> bool:
        gap = self.MIN_GAP_M if gap is None else gap
        if self.footprints and np.min(np.linalg.norm(np.asarray(self.footprints) - xy, axis=1)) < gap:
            self.rejected += 1
            return False
        return True

    def _add(self, kind: str, shape: str, instance: int | None = None, **params: float) -> int:
        oid = self.next_id
        self.next_id += 1
        row = {"id": oid, "kind": kind, "label": labels.KINDS[kind][0], "instance": oid if instance is None else instance,
               "shape": shape}
        row.update(params)
        self.rows.append(row)
        return oid

    def table(self) -> pd.DataFrame:
        table = pd.DataFrame(self.rows, columns=OBJECT_COLUMNS)
        return table.astype({c: "float64" for c in OBJECT_COLUMNS[5:]})

    def _roadside(self, edge: int, s: float, side: int, lateral: float) -> tuple[np.ndarray, np.ndarray]:
        """Position at arc length s, ``lateral`` m from the centre line on ``side`` (+1 right of a->b, -1 left);
        and the unit direction of the traffic that drives on that side."""
        xy, t = polyline.at(self.polylines[edge], s)
        left = np.array([-t[1], t[0]])
        return xy - side * lateral * left, side * t

    # --- objects -------------------------------------------------------------------------
    def pole(self, xy: np.ndarray, radius: float, height: float, kind: str = "pole") -> int:
        self.footprints.append(xy)
        return self._add(kind, "cylinder", x=xy[0], y=xy[1], z=self.p.curb_height_m, radius=radius, height=height)

    def traffic_lights(self, nodes: pd.DataFrame, edges: pd.DataFrame) -> None:
        """One light per approach of the junctions chosen to be signalised; then the signalised
        pedestrian crossings along the roads (``tl_crossings_per_km``, a Poisson number per edge at
        uniform positions), each with one light for either direction of traffic."""
        p, rng = self.p, self.rng
        lateral = p.road_half_m + 0.8
        degree = np.bincount(np.concatenate([edges["a"], edges["b"]]), minlength=len(nodes))
        for node in np.flatnonzero(degree >= 3):
            if rng.random() >= p.tl_junction_fraction:
                continue
            for edge in edges.itertuples():
                if node not in (edge.a, edge.b):
                    continue
                # traffic approaching `node` drives on the right of the direction towards it
                s = edge.length - p.junction_clear_m if node == edge.b else p.junction_clear_m
                self._light(edge.edge, s, 1 if node == edge.b else -1, lateral)
        if p.tl_crossings_per_km <= 0:
            return  # no draws: a city without crossings keeps its objects
        for edge in edges.itertuples():
            usable = edge.length - 2.0 * p.junction_clear_m
            if usable <= 0:
                continue
            for _ in range(rng.poisson(p.tl_crossings_per_km * edge.length / 1000.0)):
                s = p.junction_clear_m + rng.uniform(0.0, usable)
                for side in (1, -1):
                    self._light(edge.edge, s, side, lateral)

    def _light(self, edge: int, s: float, side: int, lateral: float) -> None:
        """A light at arc length s of an edge, on ``side``, facing the traffic on that side: on a
        pole at the curb, or (``tl_mast_fraction``) hung from a mast arm above the lane's centre."""
        p, rng = self.p, self.rng
        xy, heading = self._roadside(edge, s, side, lateral)
        if not self._free(xy):
            return
        towards_road = np.array([-heading[1], heading[0]])  # left of the traffic = towards the road
        r_light, h_light = rng.uniform(0.15, 0.2), rng.uniform(0.8, 1.0)
        if rng.random() < p.tl_mast_fraction:
            h_pole = rng.uniform(6.0, 7.5)
            mast = self.pole(xy, rng.uniform(0.12, 0.18), h_pole)
            reach = lateral - p.lane_width_m / 2.0  # the arm ends above the lane's centre
            arm_mid = xy + towards_road * reach / 2.0
            top = p.curb_height_m + h_pole
            self._add("mast_arm", "box", instance=mast, x=arm_mid[0], y=arm_mid[1], z=top - 0.45,
                      length=reach, width=0.15, height=0.15, yaw=np.arctan2(towards_road[1], towards_road[0]))
            centre = xy + towards_road * reach
            z_bottom = top - 0.45 - h_light
        else:
            h_pole = rng.uniform(3.0, 4.2)
            self.pole(xy, rng.uniform(0.08, 0.12), h_pole)
            centre = xy + towards_road * (0.12 + r_light + 0.05)
            z_bottom = p.curb_height_m + h_pole - h_light - 0.1
        self._add("traffic_light", "cylinder", x=centre[0], y=centre[1], z=z_bottom, radius=r_light, height=h_light)

    def along_roads(self) -> None:
        """Poles, signs, trees, bollards on the sidewalks and parked cars in the parking strips,
        each kind a Poisson number per edge with uniform positions."""
        p, rng = self.p, self.rng
        for edge, points in sorted(self.polylines.items()):
            length = polyline.arc_length(points)[-1]
            usable = length - 2.0 * p.junction_clear_m
            if usable <= 0:
                continue
            for kind in ("sign", "pole", "tree", "bollard", "parked_car"):
                for _ in range(rng.poisson(p.density_per_km[kind] * length / 1000.0)):
                    s = p.junction_clear_m + rng.uniform(0.0, usable)
                    side = 1 if rng.random() < 0.5 else -1
                    getattr(self, f"_{kind}")(edge, s, side)

    def _sidewalk_spot(self, edge: int, s: float, side: int) -> tuple[np.ndarray, np.ndarray] | None:
        lateral = self.p.road_half_m + self.rng.uniform(0.6, self.p.sidewalk_m - 0.6)
        xy, heading = self._roadside(edge, s, side, lateral)
        return (xy, heading) if self._free(xy) else None

    def _pole(self, edge: int, s: float, side: int) -> None:
        if spot := self._sidewalk_spot(edge, s, side):
            self.pole(spot[0], self.rng.uniform(0.04, 0.15), self.rng.uniform(3.0, 9.0))

    def _bollard(self, edge: int, s: float, side: int) -> None:
        if spot := self._sidewalk_spot(edge, s, side):
            self.pole(spot[0], self.rng.uniform(0.08, 0.12), self.rng.uniform(0.8, 1.1), kind="bollard")

    def _tree(self, edge: int, s: float, side: int) -> None:
        if spot := self._sidewalk_spot(edge, s, side):
            xy, rng = spot[0], self.rng
            trunk_h, crown_r = rng.uniform(2.0, 3.5), rng.uniform(1.5, 3.0)
            trunk = self.pole(xy, rng.uniform(0.12, 0.35), trunk_h, kind="tree_trunk")
            self._add("tree_crown", "sphere", instance=trunk, x=xy[0], y=xy[1],
                      z=self.p.curb_height_m + trunk_h + 0.6 * crown_r, radius=crown_r)

    def _sign(self, edge: int, s: float, side: int) -> None:
        spot = self._sidewalk_spot(edge, s, side)
        if spot is None:
            return
        xy, heading = spot
        rng = self.rng
        shape = ("rectangle", "circle", "triangle")[rng.integers(3)]
        width = rng.uniform(0.4, 1.2)
        height = {"rectangle": width * rng.uniform(0.6, 1.4), "circle": width, "triangle": width * np.sqrt(3) / 2}[shape]
        facing = np.arctan2(-heading[1], -heading[0]) + np.radians(rng.uniform(-12.0, 12.0))  # towards the traffic
        if rng.random() < self.p.sign_away_fraction:
            facing += np.pi
        normal = np.array([np.cos(facing), np.sin(facing)])
        post_r = rng.uniform(0.04, 0.06)
        z_centre = self.p.curb_height_m + rng.uniform(1.8, 2.6) + height / 2.0
        post_xy = xy - normal * (PLATE_THICKNESS_M / 2.0 + post_r + 0.01)
        self.pole(post_xy, post_r, z_centre - self.p.curb_height_m)
        self._add("sign", shape, x=xy[0], y=xy[1], z=z_centre, width=width, height=height, yaw=np.arctan2(normal[1], normal[0]))

    def _parked_car(self, edge: int, s: float, side: int) -> None:
        lateral = self.p.lane_width_m + self.p.parking_lane_m / 2.0
        xy, heading = self._roadside(edge, s, side, lateral)
        if self._free(xy, gap=5.5):
            self.footprints.append(xy)
            self._add("parked_car", "box", x=xy[0], y=xy[1], z=0.0, length=self.rng.uniform(3.8, 4.9),
                      width=self.rng.uniform(1.7, 1.9), height=self.rng.uniform(1.4, 1.7),
                      yaw=np.arctan2(heading[1], heading[0]))

    def buildings(self) -> None:
        """Facades follow each road behind the sidewalk; a box that would reach another road is refused."""
        p, rng = self.p, self.rng
        front = p.road_half_m + p.sidewalk_m + p.setback_m
        for edge, points in sorted(self.polylines.items()):
            length = polyline.arc_length(points)[-1]
            for side in (1, -1):
                s = front
                while s < length - front:
                    size = rng.uniform(10.0, 28.0)
                    depth = rng.uniform(8.0, 15.0)
                    mid = min(s + size / 2.0, length - front)
                    xy, heading = self._roadside(edge, mid, side, front + depth / 2.0)
                    self._building(xy, heading, size, depth)
                    s += size + rng.uniform(0.0, 5.0)

    def _building(self, xy: np.ndarray, heading: np.ndarray, length: float, depth: float) -> None:
        across = np.array([-heading[1], heading[0]])
        u, v = np.meshgrid(np.linspace(-0.5, 0.5, 7), np.linspace(-0.5, 0.5, 5))
        samples = xy + u.reshape(-1, 1) * length * heading + v.reshape(-1, 1) * depth * across
        clearance = self.p.road_half_m + self.p.sidewalk_m + 0.5 * self.p.setback_m
        if np.min(self.road_tree.query(samples)[0]) < clearance:
            self.rejected += 1
            return
        for other in (r for r in self.rows if r["kind"] == "building"):
            if np.hypot(other["x"] - xy[0], other["y"] - xy[1]) < 0.5 * (np.hypot(length, depth) + np.hypot(other["length"], other["width"])):
                if _boxes_overlap(xy, heading, length, depth, other):
                    self.rejected += 1
                    return
        self._add("building", "box", x=xy[0], y=xy[1], z=0.0, length=length, width=depth,
                  height=self.rng.uniform(*self.p.building_height_m), yaw=np.arctan2(heading[1], heading[0]))


def _boxes_overlap(xy: np.ndarray, heading: np.ndarray, length: float, width: float, other: dict) -> bool:
    """Separating-axis test of two oriented rectangles in the plane."""
    def corners(c, yaw, l, w):
        d = np.array([np.cos(yaw), np.sin(yaw)])
        n = np.array([-d[1], d[0]])
        return np.array([c + sx * l / 2 * d + sy * w / 2 * n for sx in (-1, 1) for sy in (-1, 1)]), (d, n)

    a, axes_a = corners(xy, np.arctan2(heading[1], heading[0]), length, width)
    b, axes_b = corners(np.array([other["x"], other["y"]]), other["yaw"], other["length"], other["width"])
    for axis in axes_a + axes_b:
        pa, pb = a @ axis, b @ axis
        if pa.max() < pb.min() or pb.max() < pa.min():
            return False
    return True


def _moving_cars(edges: pd.DataFrame, p: CityParams, rng: np.random.Generator, first_id: int) -> pd.DataFrame:
    n = p.moving_cars
    edge = rng.integers(len(edges), size=n)
    return pd.DataFrame({
        "id": np.arange(first_id, first_id + n, dtype=np.int64),
        "edge": edge.astype(np.int64),
        "s0": rng.uniform(0.0, 1.0, n) * edges["length"].to_numpy()[edge],
        "speed": rng.uniform(5.0, 12.0, n),
        "direction": np.where(rng.random(n) < 0.5, 1, -1).astype(np.int64),
        "length": rng.uniform(3.8, 4.9, n), "width": rng.uniform(1.7, 1.9, n), "height": rng.uniform(1.4, 1.7, n),
    })
