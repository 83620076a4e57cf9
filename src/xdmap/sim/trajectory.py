"""The ego trajectory: the shortest road path through the route's junctions, on the right
lane, smoothed through the turns and driven as a car drives it (:func:`follow`: it steers
toward a point ahead on the lane, its curvature and steering rate bounded), with a speed
profile that respects lateral and longitudinal acceleration limits. Poses are continuous in
time, so every LiDAR column can be given its own pose.

Without the steering bounds, the lane offset of a sharp junction corner (seq6's 118 deg right
turn) left a cusp that smoothing turned into a 0.42 m turning radius, driven at 135 deg/s of
yaw: no car turns so, and the LiDAR odometry's constant-velocity deskew could not follow it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from xdmap.geometry import se3
from xdmap.sim import polyline
from xdmap.sim.city import City

STEP_M = 0.25
SMOOTH_SIGMA_M = 4.0
LATERAL_ACCEL = 2.0  # m/s^2 in turns
LONGITUDINAL_ACCEL = 1.5  # m/s^2
MIN_TURN_RADIUS_M = 6.0  # a passenger car's, at the rear axle (a turning circle of about 11 m kerb to kerb)
STEER_RAMP_M = 3.0  # the distance over which the steering goes from straight to full lock
LOOKAHEAD_M = 6.0  # pure pursuit's look-ahead along the lane


class RouteError(ValueError):
    """The route cannot be driven."""


def route_edges(city: City, route: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """(edge, direction) pairs of the shortest road path through the route's junctions; direction
    +1 drives the edge from a to b."""
    n = len(city.nodes)
    e = city.edges
    graph = csr_matrix((np.r_[e["length"], e["length"]], (np.r_[e["a"], e["b"]], np.r_[e["b"], e["a"]])), shape=(n, n))
    lookup = {(int(r.a), int(r.b)): (int(r.edge), 1) for r in e.itertuples()}
    lookup.update({(int(r.b), int(r.a)): (int(r.edge), -1) for r in e.itertuples()})
    path: list[int] = [city.node_index(*route[0])]
    for (i0, j0), (i1, j1) in zip(route[:-1], route[1:]):
        src, dst = city.node_index(i0, j0), city.node_index(i1, j1)
        if src == dst:
            raise RouteError(f"route passes junction [{i1}, {j1}] twice in a row")
        _, pred = dijkstra(graph, indices=src, return_predecessors=True)
        leg = [dst]
        while leg[-1] != src:
            leg.append(int(pred[leg[-1]]))
        path.extend(reversed(leg[:-1]))
    return [lookup[(a, b)] for a, b in zip(path[:-1], path[1:])]


@dataclass(frozen=True)
class Trajectory:
    """Dense samples by arc length: s [N] (m), x, y [N] (m), yaw [N] unwrapped (rad), t [N] (s)."""

    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    t: np.ndarray
    edges: tuple[tuple[int, int], ...]

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def poses(self, times: np.ndarray) -> np.ndarray:
        """[..., 4, 4] T_world_vehicle at the given times (s); the vehicle origin is on the road."""
        times = np.asarray(times, dtype=np.float64)
        if times.size and (times.min() < 0.0 or times.max() > self.t[-1]):
            raise ValueError(f"trajectory: times outside [0, {self.t[-1]:.3f}] s")
        s = np.interp(times, self.t, self.s)
        xyz = np.stack([np.interp(s, self.s, self.x), np.interp(s, self.s, self.y), np.zeros_like(s)], axis=-1)
        return se3.from_xyz_yaw(xyz, np.interp(s, self.s, self.yaw))

    def speed(self, times: np.ndarray) -> np.ndarray:
        ds_dt = np.gradient(self.s, self.t)
        return np.interp(times, self.t, ds_dt)


def follow(lane: np.ndarray, step_m: float = STEP_M, lookahead_m: float = LOOKAHEAD_M,
           min_radius_m: float = MIN_TURN_RADIUS_M, ramp_m: float = STEER_RAMP_M) -> np.ndarray:
    """The path [M,2] (m, one point every step_m) of a car that starts at lane[0] ([N,2], m)
    heading along it and steers by pure pursuit toward the lane point lookahead_m ahead of its
    nearest one, its curvature at most 1 / min_radius_m and changing by at most that much per
    ramp_m of travel, until it is abreast of the lane's end. Each step is an exact arc."""
    s = polyline.arc_length(lane)
    k_max, dk_max = 1.0 / min_radius_m, step_m / (min_radius_m * ramp_m)
    pos = np.array(lane[0], dtype=np.float64)
    heading = float(np.arctan2(*(lane[1] - lane[0])[::-1]))
    kappa, nearest, out = 0.0, 0, [pos.copy()]
    for _ in range(int(4 * s[-1] / step_m) + 100):  # the path of a car that keeps up with the lane ends well before
        ahead = lane[nearest:nearest + int(np.ceil(4 * lookahead_m / step_m)) + 2]
        nearest += int(np.argmin(np.sum((ahead - pos) ** 2, axis=1)))
        if nearest == len(lane) - 1:
            return np.array(out)
        s_target = min(s[nearest] + lookahead_m, s[-1])
        target = np.array([np.interp(s_target, s, lane[:, 0]), np.interp(s_target, s, lane[:, 1])])
        to = target - pos
        alpha = np.arctan2(to[1], to[0]) - heading
        alpha = (alpha + np.pi) % (2 * np.pi) - np.pi
        wanted = 2.0 * np.sin(alpha) / max(float(np.hypot(*to)), 1e-9)
        kappa = float(np.clip(np.clip(wanted, kappa - dk_max, kappa + dk_max), -k_max, k_max))
        mid = heading + 0.5 * kappa * step_m
        chord = step_m if kappa == 0.0 else 2.0 * np.sin(0.5 * kappa * step_m) / kappa
        pos = pos + chord * np.array([np.cos(mid), np.sin(mid)])
        heading += kappa * step_m
        out.append(pos.copy())
    raise RouteError(f"trajectory: the car did not reach the end of its {s[-1]:.0f} m lane")


def drive(city: City, route: list[tuple[int, int]], cruise_mps: float) -> Trajectory:
    edges = route_edges(city, route)
    pieces = [city.polylines[e] if d > 0 else city.polylines[e][::-1] for e, d in edges]
    centre = np.concatenate([pieces[0]] + [p[1:] for p in pieces[1:]])
    centre = polyline.resample(centre, STEP_M)
    lane = centre - polyline.left_normals(centre) * city.params.lane_width_m / 2.0
    smooth = gaussian_filter1d(lane, SMOOTH_SIGMA_M / STEP_M, axis=0, mode="nearest")
    smooth = polyline.resample(follow(polyline.resample(smooth, STEP_M)), STEP_M)
    s = polyline.arc_length(smooth)
    tangent = polyline.tangents(smooth)
    yaw = np.unwrap(np.arctan2(tangent[:, 1], tangent[:, 0]))
    curvature = np.abs(np.gradient(yaw, s))
    v = np.minimum(cruise_mps, np.sqrt(LATERAL_ACCEL / np.maximum(curvature, 1e-9)))
    ds = np.diff(s)
    for k in range(1, len(v)):  # accelerate no faster than the limit
        v[k] = min(v[k], np.sqrt(v[k - 1] ** 2 + 2 * LONGITUDINAL_ACCEL * ds[k - 1]))
    for k in range(len(v) - 2, -1, -1):  # brake no harder than the limit
        v[k] = min(v[k], np.sqrt(v[k + 1] ** 2 + 2 * LONGITUDINAL_ACCEL * ds[k]))
    t = np.concatenate([[0.0], np.cumsum(2.0 * ds / (v[:-1] + v[1:]))])
    return Trajectory(s=s, x=smooth[:, 0], y=smooth[:, 1], yaw=yaw, t=t, edges=tuple(edges))
