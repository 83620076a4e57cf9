"""Build the semantic parametric map of one sequence (DESIGN section 1, steps 3-4).

    observations = per detection: gated LiDAR points and outline rays, world frame
    elements      = association of detections across frames (class-consistent, min count)
    fits          = one cylinder or shaped plate per element, least squares over points + rays
    signs         = facing from their post, mapped or seen in the scans (xdmap.mapping.facing)
    table         = map.parquet rows (artifacts.MAP); rejected candidates with their reason
                    (artifacts.REJECTED)
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, fields

import numpy as np
import pandas as pd

from xdmap import artifacts, labels
from xdmap.drive import RawDrive
from xdmap.mapping.associate import CYLINDER_CLASSES, AssociationParams, associate
from xdmap.mapping.facing import FacingParams, orient_signs
from xdmap.mapping.fit import Evidence, Fit, FitParams, fit_cylinder, fit_sign
from xdmap.mapping.observations import GateParams, Observation, observations
from xdmap.motion import PoseTrack

log = logging.getLogger(__name__)

@dataclass(frozen=True)
class MapParams:
    gate: GateParams = GateParams()
    association: AssociationParams = AssociationParams()
    fit: FitParams = FitParams()
    min_points: int = 5
    min_views: int = 2
    min_detection_rate: float = 0.2
    facing: FacingParams = FacingParams()

    @staticmethod
    def from_config(section: dict) -> "MapParams":
        def part(cls, key):
            return cls(**{f.name: section[key][f.name] for f in fields(cls)})

        return MapParams(part(GateParams, "gate"), part(AssociationParams, "association"), part(FitParams, "fit"),
                         section["min_points"], section["min_views"], section["min_detection_rate"],
                         part(FacingParams, "facing"))


def evidence(obs: list[Observation]) -> Evidence:
    points = np.concatenate([o.points for o in obs]) if obs else np.zeros((0, 3))
    origins = np.concatenate([np.repeat(o.origin[None], len(o.edge_rays), axis=0) for o in obs])
    rays = np.concatenate([o.edge_rays for o in obs])
    pixel = np.concatenate([np.full(len(o.edge_rays), o.pixel_rad) for o in obs])
    return Evidence(points, origins, rays, pixel)


def _row(element: int, label: int, fit: Fit, obs: list[Observation], ev: Evidence, costs: dict) -> dict:
    p, s = fit.params, fit.sigma
    row = {c: np.nan for c in artifacts.MAP.names}
    row.update(element=element, **{"class": label}, shape=fit.shape, x=p["x"], y=p["y"], z=p["z"],
               n_detections=len(obs), n_views=len({o.frame for o in obs}), n_points=len(ev.points),
               n_rays=len(ev.rays), rms_points_m=fit.rms_points_m, rms_rays_px=fit.rms_rays_px,
               sigma_x=s["x"], sigma_y=s["y"], sigma_z=s["z"], facing="")
    if fit.shape == "cylinder":
        row.update(radius=p["radius"], height=p["z_top"] - p["z"], tilt_x=p["tilt_x"], tilt_y=p["tilt_y"],
                   sigma_radius=s["radius"], sigma_height=float(np.hypot(s["z_top"], s["z"])))
    else:
        row.update(width=p["width"], height=p["height"], yaw=p["yaw"], sigma_width=s["width"],
                   sigma_height=s["height"], sigma_yaw=s["yaw"], **{f"cost_{k}": v for k, v in costs.items()})
    row["detections"] = [o.detection for o in obs]
    return row


class Visibility:
    """Which frames' cameras see a point: in front, inside the image, within a distance."""

    def __init__(self, drive: RawDrive, track: PoseTrack):
        T = track.at(drive.frames["t"].to_numpy(np.float64)) @ drive.meta.T_vehicle_camera
        self.frames = drive.frames["frame"].to_numpy()
        self.centres, self.R = T[:, :3, 3], T[:, :3, :3]
        self.camera = drive.meta.camera

    def seen_from(self, point: np.ndarray, max_distance: float) -> np.ndarray:
        """[F] bool over the drive's frames."""
        rel = point - self.centres
        p_cam = np.einsum("fji,fj->fi", self.R, rel)  # R^T (p - C)
        uv, front = self.camera.project(p_cam)
        return front & self.camera.in_image(uv) & (np.linalg.norm(rel, axis=1) <= max_distance)


def element_centre(fit: Fit) -> np.ndarray:
    p = fit.params
    if fit.shape == "cylinder":
        return np.array([p["x"] + p["tilt_x"] * (p["z_top"] - p["z"]) / 2, p["y"] + p["tilt_y"] * (p["z_top"] - p["z"]) / 2,
                         (p["z"] + p["z_top"]) / 2])
    return np.array([p["x"], p["y"], p["z"]])


def detection_rate(fit: Fit, members: list[Observation], visibility: Visibility) -> tuple[int, int]:
    """(frames with a detection of the element, frames whose camera sees it no farther than the
    75th percentile of its detection distances): a real object is detected in most of the frames
    that see it, a look-alike only now and then."""
    centre = element_centre(fit)
    reach = float(np.percentile([np.linalg.norm(centre - o.origin) for o in members], 75))
    seen = visibility.seen_from(centre, reach)
    frames = {o.frame for o in members}
    return len(frames), max(int(seen.sum()), len(frames & set(visibility.frames[seen].tolist())))


def build_map(drive: RawDrive, detections: pd.DataFrame, track: PoseTrack,
              params: MapParams = MapParams()) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(map rows as artifacts.MAP, rejected candidates as artifacts.REJECTED)."""
    seq = drive.meta.sequence
    if len(detections) == 0:
        log.warning("%s: no detections; the map is empty", seq)
        return _table([]), _rejected([])
    start = time.perf_counter()
    obs = observations(drive, detections, track, params.gate)
    groups, too_few = associate(obs, params.association)
    rejected = [_reject(k, [obs[i] for i in g], f"fewer than {params.association.min_observations} detections")
                for k, g in enumerate(too_few)]
    rows, cameras = [], {}
    fit_time = 0.0
    visibility = Visibility(drive, track)
    for group in groups:
        members = [obs[i] for i in group]
        label = members[0].label
        ev = evidence(members)
        views = len({o.frame for o in members})
        candidate = len(rejected) + len(rows)
        if len(ev.points) < params.min_points:
            rejected.append(_reject(candidate, members, f"fewer than {params.min_points} points ({len(ev.points)})"))
            continue
        if views < params.min_views:
            rejected.append(_reject(candidate, members, f"fewer than {params.min_views} views ({views})"))
            continue
        t0 = time.perf_counter()
        if label in CYLINDER_CLASSES:
            fit, costs = fit_cylinder(ev, params.fit), {}
        else:
            fit, costs = fit_sign(ev, params.fit)
        fit_time += time.perf_counter() - t0
        if not fit.success:
            rejected.append(_reject(candidate, members, "the fit did not converge"))
            continue
        detected, visible = detection_rate(fit, members, visibility)
        if detected < params.min_detection_rate * visible:
            rejected.append(_reject(candidate, members, f"detected in {detected} of {visible} frames that see it "
                                                        f"(rate < {params.min_detection_rate})"))
            continue
        element = len(rows) + 1
        rows.append(_row(element, label, fit, members, ev, costs))
        cameras[element] = np.mean([o.origin[:2] for o in members], axis=0)
    table = orient_signs(_table(rows), cameras, drive, track, params.facing)
    counts = {labels.class_name(c): int((table["class"] == c).sum()) for c in labels.OBJECT_CLASSES}
    reasons = pd.Series([r["reason"].split(" (")[0] for r in rejected]).value_counts().to_dict()
    log.info("%s: %d elements %s from %d detections in %.1f s (fitting %.1f s, %.1f ms per element); "
             "%d candidates rejected: %s", seq, len(table), counts, len(detections), time.perf_counter() - start,
             fit_time, 1e3 * fit_time / max(len(rows), 1), len(rejected), reasons)
    return table, _rejected(rejected)


def _reject(candidate: int, members: list[Observation], reason: str) -> dict:
    pts = np.concatenate([o.points for o in members])
    centre = np.median(pts, axis=0) if len(pts) else np.full(3, np.nan)
    return {"candidate": candidate, "class": members[0].label, "n_detections": len(members),
            "n_views": len({o.frame for o in members}), "n_points": len(pts),
            "x": centre[0], "y": centre[1], "z": centre[2], "reason": reason}


def _table(rows: list[dict]) -> pd.DataFrame:
    return artifacts.MAP.conform(pd.DataFrame(rows, columns=artifacts.MAP.names))


def _rejected(rows: list[dict]) -> pd.DataFrame:
    return artifacts.REJECTED.conform(pd.DataFrame(rows, columns=artifacts.REJECTED.names))
