"""XD-MAP pseudo labels: the parametric map rendered into one LiDAR scan (architecture section 5,
the paper's section 4.1), all around the car.

    elements  = map elements within tau (m) of the sensor: their centre's horizontal distance
                from the LiDAR origin at the reference pose (:func:`within_range`, the one
                definition of distance that rendering and scoring share), whose silhouette
                covers at least min_area_deg2 square degrees of the sensor's view (an angle,
                so the filter means the same at any resolution)
    pixels    = ray cast: each pixel's beam is intersected with each primitive exactly
                (:func:`cast_cylinder`, :func:`cast_plate`), and the nearest surface *at that
                pixel* wins (a per-pixel z-buffer, not an order of whole elements: a sign seen
                from behind keeps the pixels its post does not cover). A pixel's beam is the
                direction of the return it holds (:func:`pixel_beams`: the label describes that
                return, wherever deskewing moved it inside the pixel), and the pixel's centre
                where it holds none
    dilation  = each primitive grown by the angle dilate_deg at its range (its radius and
                ends for a cylinder, its outline in its plane for a plate); the grown rims fill
                only pixels that no primitive covers undilated, nearest rim first. An angle,
                not pixels: the paper's one pixel at 1812 columns is 0.2 deg, and 0.2 deg is
                what it stays at 1024 or 4096 columns
    images    = semantic [H,W] uint8 and instance [H,W] uint32 (element id), with and without
                the dilation
    points    = a point takes the label of the element whose labelling volume holds it: within
                radius + margin of a cylinder's axis and margin beyond its ends (5 cm traffic
                lights, 7 cm poles), within half the box depth (5 cm) of a plate's plane and
                inside its grown outline; where volumes overlap (a post touching its plate),
                the element whose surface lies nearest the point

Points are given in the LiDAR frame of the scan's reference time (deskewed, motion
compensation on) or as measured (off); the map is moved into that frame with the reference
pose. Both images and point labels are 0 (background) where no element applies.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import pandas as pd

from xdmap import labels
from xdmap.geometry import se3
from xdmap.geometry.primitives import (CYLINDER, centres, cylinder_axis, cylinder_surface, plate_across, plate_corners,
                                       plate_normal, plate_sdf)
from xdmap.geometry.spherical import SphericalLidar
from xdmap.render.range_image import RangeProjection, angle_coords, image_coords, project_points


def within_range(points_lidar: np.ndarray, range_m: float) -> np.ndarray:
    """[N] bool: points [N,3] (LiDAR frame) whose horizontal distance from the sensor is at most
    range_m. The element range tau means this for map elements (their centres) when labels are
    rendered, and for points and pixels when labels are scored within tau."""
    p = np.asarray(points_lidar, np.float64).reshape(-1, 3)
    return np.hypot(p[:, 0], p[:, 1]) <= range_m


@dataclass(frozen=True)
class LabelParams:
    """min_area_deg2: the smallest silhouette kept (square degrees; the paper's 2 pixels of its
    128 x 1812 sensor are 0.12); dilate_deg: the growth of every primitive (degrees)."""

    min_area_deg2: float = 0.12
    dilate_deg: float = 0.1987  # the paper's one pixel of 1812 columns
    margin_traffic_light_m: float = 0.05
    margin_pole_m: float = 0.07
    sign_depth_m: float = 0.10


@dataclass(frozen=True, eq=False)
class Labels:
    semantic: np.ndarray  # [H,W] uint8 range-image labels
    instance: np.ndarray  # [H,W] uint32 element id, 0 = none
    point_semantic: np.ndarray  # [N] uint8
    point_instance: np.ndarray  # [N] uint32
    semantic_undilated: np.ndarray | None = None  # [H,W] uint8, without the dilation
    instance_undilated: np.ndarray | None = None  # [H,W] uint32


@dataclass(frozen=True, eq=False)
class Hits:
    """Every pixel an element's primitive covers (one row per element and pixel, before the
    z-buffer): what :func:`render_xdmap` composes, and what the loss breakdown reads."""

    element: np.ndarray  # [K] int64 element id
    pixel: np.ndarray  # [K] int64 flat pixel index (row * W + col)
    depth: np.ndarray  # [K] float64 range (m) at which the beam meets the (grown) primitive
    core: np.ndarray  # [K] bool: covered without the dilation
    dropped: dict[int, str]  # element id -> why it is not rendered (beyond tau, too small, off the image)


# --------------------------------------------------------------------------- ray casting


def cast_cylinder(dirs: np.ndarray, foot: np.ndarray, top: np.ndarray, radius: float,
                  grow_rad: float = 0.0) -> np.ndarray:
    """[P] range (m) at which unit beams dirs [P,3] from the origin enter a solid cylinder (axis
    foot -> top, LiDAR frame), inf where they miss. grow_rad grows the radius and both ends by
    that angle at the beam's closest approach to the axis (the dilation)."""
    return cast_cylinder_grown(dirs, foot, top, radius, (grow_rad,))[0]


def cast_cylinder_grown(dirs: np.ndarray, foot: np.ndarray, top: np.ndarray, radius: float,
                        grows_rad: tuple[float, ...]) -> list[np.ndarray]:
    """:func:`cast_cylinder` at each growth of ``grows_rad``, sharing what does not depend on it
    (each result is the one cast_cylinder gives, bit for bit)."""
    axis = top - foot
    length = float(np.linalg.norm(axis))
    a = axis / length
    w = -foot
    wa, da = float(w @ a), dirs @ a
    w_perp = w - wa * a
    d_perp = dirs - da[:, None] * a
    A = np.einsum("ij,ij->i", d_perp, d_perp)
    half_b = d_perp @ w_perp
    t_close = np.where(A > 1e-12, -half_b / np.maximum(A, 1e-12), 0.0)
    parallel = np.abs(da) < 1e-12
    out = []
    for grow_rad in grows_rad:
        grow = grow_rad * np.maximum(t_close, 0.0)
        R = radius + grow
        disc = half_b ** 2 - A * (w_perp @ w_perp - R ** 2)
        root = np.sqrt(np.maximum(disc, 0.0))
        t1 = np.where(A > 1e-12, (-half_b - root) / np.maximum(A, 1e-12), -np.inf)
        t2 = np.where(A > 1e-12, (-half_b + root) / np.maximum(A, 1e-12), np.inf)
        # along the axis: s(t) = t da + wa must lie within [-grow, length + grow]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # a beam along the ends: inf, below
            s_lo, s_hi = (-grow - wa) / da, (length + grow - wa) / da
        inside_ends = (wa >= -grow) & (wa <= length + grow)
        lo = np.where(parallel, np.where(inside_ends, -np.inf, np.inf), np.minimum(s_lo, s_hi))
        hi = np.where(parallel, np.where(inside_ends, np.inf, -np.inf), np.maximum(s_lo, s_hi))
        enter = np.maximum.reduce([t1, lo, np.zeros_like(t1)])
        leave = np.minimum(t2, hi)
        hit = (disc >= 0) & (enter <= leave)
        out.append(np.where(hit, enter, np.inf))
    return out


def cast_plate(dirs: np.ndarray, shape: str, centre: np.ndarray, normal: np.ndarray, across: np.ndarray,
               up: np.ndarray, width: float, height: float, grow_rad: float = 0.0) -> np.ndarray:
    """[P] range (m) at which unit beams dirs [P,3] from the origin meet a plate (LiDAR frame), inf
    where they miss its outline grown by the angle grow_rad at that range (the dilation)."""
    return cast_plate_grown(dirs, shape, centre, normal, across, up, width, height, (grow_rad,))[0]


def cast_plate_grown(dirs: np.ndarray, shape: str, centre: np.ndarray, normal: np.ndarray, across: np.ndarray,
                     up: np.ndarray, width: float, height: float, grows_rad: tuple[float, ...]) -> list[np.ndarray]:
    """:func:`cast_plate` at each growth of ``grows_rad``: the beams meet the plane once (each
    result is the one cast_plate gives, bit for bit)."""
    dn = dirs @ normal
    ok = np.abs(dn) > 1e-6
    t = np.where(ok, float(centre @ normal) / np.where(ok, dn, 1.0), -1.0)
    q = t[:, None] * dirs - centre
    sdf = plate_sdf(shape, q @ across, q @ up, width, height)
    front, reach = ok & (t > 0), np.maximum(t, 0.0)
    return [np.where(front & (sdf <= grow_rad * reach), t, np.inf) for grow_rad in grows_rad]


@dataclass(frozen=True, eq=False)
class _Element:
    """One element within tau, ready to cast: its map row and its outline (LiDAR frame) with its
    continuous image coordinates."""

    row: dict
    outline: np.ndarray  # [K,3]
    x: np.ndarray  # [K]
    y: np.ndarray  # [K]


def _near_elements(table: pd.DataFrame, T_lw: np.ndarray, lidar: SphericalLidar,
                   range_m: float) -> tuple[list[_Element], dict[int, str]]:
    """The elements within tau (see the module doc), and the others with the reason."""
    if len(table) == 0:
        return [], {}
    near = within_range(se3.apply(T_lw, centres(table)), range_m)
    ids = table["element"].astype(int).to_numpy()
    dropped = {int(e): "beyond tau" for e in ids[~near]}
    out = []
    for row in table[near].to_dict("records"):
        world = cylinder_surface(row) if row["shape"] == CYLINDER else plate_corners(row)
        outline = se3.apply(T_lw, world)
        x, y, _ = image_coords(outline, lidar)
        out.append(_Element(row, outline, x, y))
    return out, dropped


def _seam_continuous(x: np.ndarray, period: float) -> np.ndarray:
    """Column (or azimuth) coordinates moved by whole turns to within half a turn of the first."""
    return x + np.round((x[0] - x) / period) * period


def silhouette_area_deg2(outline_lidar: np.ndarray) -> float:
    """Solid angle (square degrees, azimuth x elevation) of the convex hull of an element's
    outline points [K,3] (LiDAR frame): what the filter min_area_deg2 compares. The hull is
    OpenCV's, in float32 about the outline's mean (errors near 1e-7 square degrees)."""
    p = np.asarray(outline_lidar, np.float64)
    az = _seam_continuous(np.degrees(np.arctan2(p[:, 1], p[:, 0])), 360.0)
    el = np.degrees(np.arctan2(p[:, 2], np.hypot(p[:, 0], p[:, 1])))
    pts = np.stack([az, el], axis=1)
    if len(pts) < 3 or np.ptp(pts[:, 0]) == 0 or np.ptp(pts[:, 1]) == 0:
        return 0.0
    return float(cv2.contourArea(cv2.convexHull((pts - pts.mean(axis=0)).astype(np.float32))))


def _candidate_pixels(x: np.ndarray, y: np.ndarray, lidar: SphericalLidar, grow_deg: float) -> np.ndarray | None:
    """[P] flat pixel indices of the image box around an outline (continuous image coordinates
    x, y) grown by grow_deg, None when it lies wholly above or below the image."""
    H, W = lidar.shape
    pad_x = grow_deg / (360.0 / W) + 1.0
    el = lidar.elevations_deg
    pad_y = grow_deg / float(np.min(-np.diff(el))) + 1.0
    r0, r1 = int(np.floor(y.min() - pad_y)), int(np.ceil(y.max() + pad_y))
    if r1 < 0 or r0 > H - 1:
        return None
    rows = np.arange(max(r0, 0), min(r1, H - 1) + 1)
    xu = _seam_continuous(x, W)
    c0, c1 = int(np.floor(xu.min() - pad_x)), int(np.ceil(xu.max() + pad_x))
    cols = np.unique(np.arange(c0, c1 + 1) % W) if c1 - c0 < W else np.arange(W)
    return (rows[:, None] * W + cols[None, :]).ravel()


def element_hits(T_world_lidar: np.ndarray, table: pd.DataFrame, lidar: SphericalLidar, range_m: float,
                 params: LabelParams = LabelParams(), xyz: np.ndarray = np.zeros((0, 3))) -> Hits:
    """The pixels each element within tau covers, undilated and grown (see the module doc), for a
    scan xyz [N,3] (LiDAR frame; none: every pixel's beam through its centre)."""
    return _hits(*_near_elements(table, se3.inverse(T_world_lidar), lidar, range_m), T_world_lidar, lidar, params,
                 PixelBeams(xyz, lidar))[0]


class PixelBeams:
    """The unit beam of each pixel (LiDAR frame): towards the return the pixel holds (the range
    image's z-buffer winner), through the pixel's centre where it holds none. Indexed by flat
    pixel indices, it computes the beams of those pixels only."""

    def __init__(self, xyz: np.ndarray, lidar: SphericalLidar, proj: RangeProjection | None = None):
        self.xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
        self.centres = lidar.directions().reshape(-1, 3)
        if proj is None and len(self.xyz):
            proj = project_points(self.xyz, lidar)
        self.index = proj.index.ravel() if proj is not None else np.full(len(self.centres), -1, np.int64)
        self.depth = proj.depth if proj is not None else np.zeros(0)

    def __getitem__(self, pix: np.ndarray) -> np.ndarray:
        beams = self.centres[pix]
        i = self.index[pix]
        held = i >= 0
        beams[held] = self.xyz[i[held]] / self.depth[i[held], None]
        return beams


def pixel_beams(xyz: np.ndarray, lidar: SphericalLidar) -> np.ndarray:
    """[H*W,3] the beam of every pixel (:class:`PixelBeams`)."""
    return PixelBeams(xyz, lidar)[np.arange(lidar.rows * lidar.columns)]


def _hits(elements: list[_Element], dropped: dict[int, str], T_world_lidar: np.ndarray, lidar: SphericalLidar,
          params: LabelParams, dirs: PixelBeams) -> tuple[Hits, list[_Element]]:
    """(the hits, the elements rendered); dirs: the pixels' beams."""
    T_lw = se3.inverse(T_world_lidar)
    R = T_lw[:3, :3]
    grow = np.radians(params.dilate_deg)
    dropped = dict(dropped)
    parts, rendered = [], []
    for el in elements:
        row, element = el.row, int(el.row["element"])
        if silhouette_area_deg2(el.outline) < params.min_area_deg2:
            dropped[element] = "below min_area_deg2"
            continue
        pix = _candidate_pixels(el.x, el.y, lidar, params.dilate_deg)
        if pix is None:
            dropped[element] = "outside the vertical field of view"
            continue
        d = dirs[pix]
        if row["shape"] == CYLINDER:
            foot, top = se3.apply(T_lw, np.stack(cylinder_axis(row)))
            core, grown = cast_cylinder_grown(d, foot, top, float(row["radius"]), (0.0, grow))
        else:
            c = se3.apply(T_lw, np.array([[row["x"], row["y"], row["z"]]]))[0]
            frame = (R @ plate_normal(row["yaw"]), R @ plate_across(row["yaw"]), R @ np.array([0.0, 0.0, 1.0]))
            core, grown = cast_plate_grown(d, row["shape"], c, *frame, float(row["width"]), float(row["height"]),
                                           (0.0, grow))
        covered = np.isfinite(grown) | np.isfinite(core)
        if not covered.any():
            dropped[element] = "no beam meets it"
            continue
        depth = np.where(np.isfinite(core), core, grown)[covered]
        parts.append((np.full(covered.sum(), element), pix[covered], depth, np.isfinite(core)[covered]))
        rendered.append(el)
    if not parts:
        return Hits(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros(0, bool), dropped), rendered
    e, p, d, c = (np.concatenate(x) for x in zip(*parts))
    return Hits(e.astype(np.int64), p.astype(np.int64), d, c, dropped), rendered


def compose(hits: Hits, shape: tuple[int, int], dilated: bool) -> np.ndarray:
    """[H,W] uint32 element id per pixel: the nearest undilated surface, and (dilated) where none
    covers a pixel, the nearest grown rim. Ties go to the lower element id."""
    H, W = shape
    out = np.zeros(H * W, np.uint32)
    for core in ((True, False) if dilated else (True,)):
        sel = np.flatnonzero(hits.core == core)
        if not core:
            sel = sel[out[hits.pixel[sel]] == 0]
        order = sel[np.lexsort((hits.element[sel], hits.depth[sel], hits.pixel[sel]))]
        first = order[np.r_[True, np.diff(hits.pixel[order]) != 0]] if len(order) else order
        out[hits.pixel[first]] = hits.element[first]
    return out.reshape(H, W)


# --------------------------------------------------------------------------- points


def volume_distance(row: dict | pd.Series, points_world: np.ndarray, sensor_world: np.ndarray,
                    params: LabelParams) -> np.ndarray:
    """[N] how far (m) points [N,3] (world) lie from the element's surface, inf outside its
    labelling volume: a cylinder grown by its margin (radially and beyond both ends); a plate's
    box, sign_depth_m deep, inside its outline grown by dilate_deg at the point's range from the
    sensor (sensor_world [3])."""
    if row["shape"] == CYLINDER:
        margin = params.margin_traffic_light_m if row["class"] == labels.TRAFFIC_LIGHT else params.margin_pole_m
        foot, top = cylinder_axis(row)
        length = float(np.linalg.norm(top - foot))
        axis = (top - foot) / length
        rel = points_world - foot
        along = rel @ axis
        radial = np.linalg.norm(rel - along[:, None] * axis, axis=1) - row["radius"]
        beyond = np.maximum(-along, along - length)
        inside = (radial <= margin) & (beyond <= margin)
        return np.where(inside, np.maximum(np.abs(radial), np.maximum(beyond, 0.0)), np.inf)
    rel = points_world - np.array([row["x"], row["y"], row["z"]])
    plane = rel @ plate_normal(row["yaw"])
    sdf = plate_sdf(row["shape"], rel @ plate_across(row["yaw"]), rel[:, 2], row["width"], row["height"])
    reach = np.radians(params.dilate_deg) * np.linalg.norm(points_world - sensor_world, axis=1)
    inside = (np.abs(plane) <= params.sign_depth_m / 2) & (sdf <= reach)
    return np.where(inside, np.abs(plane), np.inf)


def _column_runs(lo: float, hi: float, W: int) -> list[tuple[int, int]]:
    """Inclusive runs of columns (0..W-1) that hold every point whose column coordinate lies in
    [lo, hi] or one turn to either side: a point's column is floor(x + 0.5) mod W, give or take
    the rounding, so one column of slack on each side."""
    c0, c1 = int(np.floor(lo + 0.5)) - 1, int(np.floor(hi + 0.5)) + 1
    if c1 - c0 + 1 >= W:
        return [(0, W - 1)]
    a, b = c0 % W, c1 % W
    return [(a, b)] if a <= b else [(a, W - 1), (0, b)]


def label_points(xyz: np.ndarray, T_world_lidar: np.ndarray, elements: list[_Element], lidar: SphericalLidar,
                 params: LabelParams, proj: RangeProjection | None = None) -> tuple[np.ndarray, np.ndarray]:
    """([N] uint8 class, [N] uint32 element) of points [N,3] (LiDAR frame): the rendered elements'
    labelling volumes, nearest surface first (see the module doc). proj: the scan's projection,
    if it is at hand (its columns bucket the points)."""
    n = len(xyz)
    best = np.full(n, np.inf)
    owner = np.zeros(n, np.uint32)
    cls = np.zeros(n, np.uint8)
    if n == 0 or not elements:
        return cls, owner
    W = lidar.columns
    if proj is None:
        _, col, _, _, azimuth, elevation_deg = lidar.project_angles(xyz)
    else:
        col, azimuth, elevation_deg = proj.col, proj.azimuth, proj.elevation_deg
    # points by column (a radix sort: columns fit 16 bits): each element takes a window of columns
    order = np.argsort(col.astype(np.uint16), kind="stable")
    starts = np.r_[0, np.cumsum(np.bincount(col, minlength=W))]
    col_deg, row_deg = 360.0 / W, float(np.min(-np.diff(lidar.elevations_deg)))
    reach_m = max(params.margin_pole_m, params.margin_traffic_light_m, params.sign_depth_m)
    sensor = T_world_lidar[:3, 3]
    for el in elements:
        row = el.row
        # a point of the volume lies within reach_m (+ the dilation) of the outline: that angle
        # at the outline's nearest range, in columns and rows, bounds the points to test
        near_m = max(float(np.hypot(el.outline[:, 0], el.outline[:, 1]).min()), 0.3)
        pad_deg = np.degrees(np.arctan2(reach_m, near_m)) + params.dilate_deg
        xu = _seam_continuous(el.x, W)
        lo, hi = xu.min() - pad_deg / col_deg - 1.0, xu.max() + pad_deg / col_deg + 1.0
        windows = [(lo, hi)] if hi - lo < W else [(-np.inf, np.inf)]
        windows += [(lo + s, hi + s) for s in (-W, W) if hi - lo < W]  # the same window across the seam
        cand = np.sort(np.concatenate([order[starts[a]:starts[b + 1]] for a, b in _column_runs(lo, hi, W)]))
        x, y = angle_coords(azimuth[cand], elevation_deg[cand], lidar)  # the projection's angles
        inside = np.logical_or.reduce([(x >= a) & (x <= b) for a, b in windows])
        inside &= (y >= el.y.min() - pad_deg / row_deg - 1.0) & (y <= el.y.max() + pad_deg / row_deg + 1.0)
        cand = cand[inside]
        if len(cand) == 0:
            continue
        world = se3.apply(T_world_lidar, xyz[cand])
        dist = volume_distance(row, world, sensor, params)
        better = dist < best[cand]
        idx = cand[better]
        best[idx] = dist[better]
        owner[idx] = int(row["element"])
        cls[idx] = int(row["class"])
    return cls, owner


def render_xdmap(xyz: np.ndarray, T_world_lidar: np.ndarray, table: pd.DataFrame, lidar: SphericalLidar,
                 range_m: float, params: LabelParams = LabelParams()) -> Labels:
    """Labels of one scan: xyz [N,3] in the LiDAR frame of the reference pose T_world_lidar, from
    the map elements within range_m (the variant's tau, see :func:`within_range`)."""
    return render_with_hits(xyz, T_world_lidar, table, lidar, range_m, params)[0]


def render_with_hits(xyz: np.ndarray, T_world_lidar: np.ndarray, table: pd.DataFrame, lidar: SphericalLidar,
                     range_m: float, params: LabelParams = LabelParams()) -> tuple[Labels, Hits]:
    """:func:`render_xdmap`, and the hits it composed (what the loss breakdown reads)."""
    xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
    proj = project_points(xyz, lidar) if len(xyz) else None
    hits, rendered = _hits(*_near_elements(table, se3.inverse(T_world_lidar), lidar, range_m), T_world_lidar, lidar,
                           params, PixelBeams(xyz, lidar, proj))
    instance = compose(hits, lidar.shape, dilated=True)
    instance0 = compose(hits, lidar.shape, dilated=False)
    class_of = np.zeros(int(table["element"].max()) + 1 if len(table) else 1, np.uint8)
    if len(table):
        class_of[table["element"].astype(int).to_numpy()] = table["class"].astype(int).to_numpy()
    point_sem, point_inst = label_points(xyz, T_world_lidar, rendered, lidar, params, proj)
    return Labels(class_of[instance], instance, point_sem, point_inst, class_of[instance0], instance0), hits
