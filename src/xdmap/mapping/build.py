"""Build the semantic parametric map of one sequence (architecture section 1, steps 3-4).

    observations = per detection: gated LiDAR points and outline rays, world frame
    elements      = association of detections across frames (class-consistent, min count)
    fits          = one cylinder or shaped plate per element, least squares over points + rays
                    (rays alone for an element with fewer than min_points points, when views with
                    parallax determine it)
    detection rate = frames with a detection over frames that could see the element (in view,
                    in range, not occluded in the frame's LiDAR scan); look-alikes are rejected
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

from xdmap import artifacts, labels, parallel
from xdmap.drive import RawDrive
from xdmap.geometry import se3
from xdmap.mapping.associate import CYLINDER_CLASSES, AssociationParams, associate
from xdmap.mapping import lookalike
from xdmap.mapping.facing import FacingParams, orient_signs
from xdmap.mapping.fit import MIN_CYLINDER_HEIGHT_M, Evidence, Fit, FitParams, baseline_deg, fit_cylinder
from xdmap.mapping.observations import GateParams, Observation, observations
from xdmap.mapping.plate_fit import fit_sign
from xdmap.motion import PoseTrack, scan_at_reference

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class VisibilityParams:
    window_deg: float = 1.0
    margin_m: float = 1.0
    min_share: float = 0.7


@dataclass(frozen=True)
class MapParams:
    gate: GateParams = GateParams()
    association: AssociationParams = AssociationParams()
    fit: FitParams = FitParams()
    min_points: int = 5
    min_ray_baseline_deg: float = 3.0
    max_ray_sigma_m: float = 0.03
    min_views: int = 2
    min_detection_rate: float = 0.2
    look_alike_test: str = "estimated"
    look_alike_rate: float = 0.05
    look_alike_alpha: float = 0.001
    look_alike_min_visible: int = 10
    visibility: VisibilityParams = VisibilityParams()
    facing: FacingParams = FacingParams()
    allow_empty: bool = False

    @staticmethod
    def from_config(section: dict) -> "MapParams":
        def part(cls, key):
            return cls(**{f.name: section[key][f.name] for f in fields(cls)})

        return MapParams(part(GateParams, "gate"), part(AssociationParams, "association"), part(FitParams, "fit"),
                         section["min_points"], section["min_ray_baseline_deg"], section["max_ray_sigma_m"],
                         section["min_views"], section["min_detection_rate"], section["look_alike_test"],
                         section["look_alike_rate"], section["look_alike_alpha"], section["look_alike_min_visible"],
                         part(VisibilityParams, "visibility"),
                         part(FacingParams, "facing"), section["allow_empty"])


def evidence(obs: list[Observation]) -> Evidence:
    points = np.concatenate([o.points for o in obs]) if obs else np.zeros((0, 3))
    origins = np.concatenate([np.repeat(o.origin[None], len(o.edge_rays), axis=0) for o in obs])
    rays = np.concatenate([o.edge_rays for o in obs])
    pixel = np.concatenate([np.full(len(o.edge_rays), o.pixel_rad) for o in obs])
    return Evidence(points, origins, rays, pixel)


LIGHT_BAND_QUANTILE = 25.0  # percent: the band between the members' lower and upper quartile extents
LIGHT_BAND_MARGIN_M = 0.1
LIGHT_MIN_VOTES = 4  # members with points needed before any is judged


def off_height_members(obs: list[Observation]) -> np.ndarray:
    """[len(obs)] bool: members of a traffic light whose points' median height lies outside the
    band that the members agree on (from the lower quartile of their lowest points to the upper
    quartile of their highest, widened by LIGHT_BAND_MARGIN_M). A light hangs on a pole, and the
    detector sometimes gives a detection of that pole the light's class; associated by x, y, its
    points down to the ground would stretch the light's cylinder to the ground."""
    with_points = [o for o in obs if len(o.points)]
    if len(with_points) < LIGHT_MIN_VOTES:
        return np.zeros(len(obs), bool)
    lo = np.percentile([o.points[:, 2].min() for o in with_points], LIGHT_BAND_QUANTILE) - LIGHT_BAND_MARGIN_M
    hi = np.percentile([o.points[:, 2].max() for o in with_points], 100 - LIGHT_BAND_QUANTILE) + LIGHT_BAND_MARGIN_M
    return np.array([len(o.points) > 0 and not lo <= float(np.median(o.points[:, 2])) <= hi for o in obs])


def _row(element: int, label: int, fit: Fit, obs: list[Observation], ev: Evidence, costs: dict, visible: int) -> dict:
    p, s = fit.params, fit.sigma
    row = {c: np.nan for c in artifacts.MAP.names}
    row.update(element=element, **{"class": label}, shape=fit.shape, x=p["x"], y=p["y"], z=p["z"],
               n_detections=len(obs), n_views=len({o.frame for o in obs}), n_visible=visible, n_points=len(ev.points),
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
    """Which frames' cameras could see a point: in front, inside the image, within a distance,
    and not occluded by what the frame's LiDAR scan measured between the camera and it."""

    def __init__(self, drive: RawDrive, track: PoseTrack, params: VisibilityParams = VisibilityParams()):
        T = track.at(drive.frames["t"].to_numpy(np.float64)) @ drive.meta.T_vehicle_camera
        self.frames = drive.frames["frame"].to_numpy()
        self.centres, self.R = T[:, :3, 3], T[:, :3, :3]
        self.camera = drive.meta.camera
        self.drive, self.track, self.params = drive, track, params

    def seen_from(self, point: np.ndarray, max_distance: float) -> np.ndarray:
        """[F] bool over the drive's frames: in view and within max_distance (m)."""
        rel = point - self.centres
        p_cam = np.einsum("fji,fj->fi", self.R, rel)  # R^T (p - C)
        uv, front = self.camera.project(p_cam)
        return front & self.camera.in_image(uv) & (np.linalg.norm(rel, axis=1) <= max_distance)

    def occluded(self, frame: int, centres: np.ndarray, sizes: np.ndarray) -> np.ndarray:
        """[K] bool: the line of sight from the frame's camera to each point (centres [K,3], world,
        m) is blocked. The frame's deskewed scan is projected into its camera; among its points
        within window_deg of a centre's pixel, at least min_share lie nearer than the centre by
        more than margin_m plus the element's size (sizes [K]: radius or half-width, m). A window
        without points (above the LiDAR's view, the sky) is not occluded."""
        meta, p = self.drive.meta, self.params
        T_world_camera = self.track.at(np.array([self.drive.trigger_time(frame)]))[0] @ meta.T_vehicle_camera
        scan = se3.apply(meta.T_camera_lidar, scan_at_reference(self.drive, frame, self.track))
        uv, front = self.camera.project(scan)
        scan, uv, depth = scan[front], uv[front], np.linalg.norm(scan[front], axis=1)
        c_cam = se3.apply(se3.inverse(T_world_camera), centres)
        c_uv, _ = self.camera.project(c_cam)
        half_px = np.tan(np.radians(p.window_deg)) * float(self.camera.K[0, 0])
        out = np.zeros(len(centres), bool)
        for k in range(len(centres)):
            window = np.all(np.abs(uv - c_uv[k]) <= half_px, axis=1)
            if window.any():
                nearer = depth[window] < np.linalg.norm(c_cam[k]) - sizes[k] - p.margin_m
                out[k] = nearer.mean() >= p.min_share
        return out


def element_centre(fit: Fit) -> np.ndarray:
    p = fit.params
    if fit.shape == "cylinder":
        return np.array([p["x"] + p["tilt_x"] * (p["z_top"] - p["z"]) / 2, p["y"] + p["tilt_y"] * (p["z_top"] - p["z"]) / 2,
                         (p["z"] + p["z_top"]) / 2])
    return np.array([p["x"], p["y"], p["z"]])


def element_size(fit: Fit) -> float:
    """Radius of a cylinder, half the width of a plate (m)."""
    return fit.params["radius"] if fit.shape == "cylinder" else fit.params["width"] / 2


def looks_alike(detected: int, visible: int, params: MapParams, rate: float) -> str:
    """Why an element detected in ``detected`` of the ``visible`` frames that could see it is taken
    for a look-alike, or "": mapping.look_alike_test ``rate``, a detection rate below
    min_detection_rate; ``binomial`` and ``estimated``, a look-alike, detected with ``rate`` per
    frame (look_alike_rate, or the rate estimated from the sequence's candidates), would reach as
    many detections with a chance above look_alike_alpha (:func:`xdmap.mapping.lookalike.chance`)."""
    if params.look_alike_test in ("binomial", "estimated"):
        chance = float(lookalike.chance([detected], [visible], rate)[0])
        if chance > params.look_alike_alpha:
            return f"a look-alike would be, at rate {rate:.3g}, with chance {chance:.3g} > {params.look_alike_alpha:g}"
        return ""
    return f"rate < {params.min_detection_rate}" if detected < params.min_detection_rate * visible else ""


def look_alike_rate(rates: list[tuple[int, int]], params: MapParams, sequence: str) -> float:
    """The per-frame rate of the look-alike test: look_alike_rate, or for ``estimated`` the rate
    estimated from the candidates' (detected, visible) counts (:func:`xdmap.mapping.lookalike.test_rate`):
    look_alike_rate, with a warning, where too few candidates are seen in look_alike_min_visible
    frames or the estimate reaches min_detection_rate."""
    if params.look_alike_test != "estimated":
        return params.look_alike_rate
    k, n = [a for a, _ in rates], [b for _, b in rates]
    rate, why, est = lookalike.test_rate(k, n, params.look_alike_rate, params.look_alike_min_visible,
                                         params.min_detection_rate)
    if why or est is None:
        log.warning("%s: no look-alike rate estimated (%s): the test uses mapping.look_alike_rate %g", sequence, why,
                    params.look_alike_rate)
    else:
        log.info("%s: %s", sequence, est.describe())
    return rate


def detection_rates(fits: list[Fit], members: list[list[Observation]], visibility: Visibility) -> list[tuple[int, int]]:
    """Per element, (frames with a detection, frames whose camera could see it no farther than
    the 75th percentile of its detection distances): a real object is detected in most of the
    frames that could see it, a look-alike only now and then. A frame with a detection could;
    the others are tested for occlusion, each frame's scan loaded once for all its elements."""
    centres = np.array([element_centre(f) for f in fits]).reshape(-1, 3)
    sizes = np.array([element_size(f) for f in fits])
    seen, tests = [], {}
    for k, obs in enumerate(members):
        reach = float(np.percentile([np.linalg.norm(centres[k] - o.origin) for o in obs], 75))
        seen.append(visibility.seen_from(centres[k], reach))
        detected = {o.frame for o in obs}
        for frame in visibility.frames[seen[k]].tolist():
            if frame not in detected:
                tests.setdefault(int(frame), []).append(k)
    blocked = np.zeros(len(fits), np.int64)
    for frame in sorted(tests):
        ks = np.array(tests[frame])
        np.add.at(blocked, ks[visibility.occluded(frame, centres[ks], sizes[ks])], 1)
    log.info("detection rate: %d of %d frames that see an element without detecting it are occluded (%d scans)",
             blocked.sum(), sum(len(ks) for ks in tests.values()), len(tests))
    return [(len({o.frame for o in obs}), int(s.sum()) - int(b)) for obs, s, b in zip(members, seen, blocked)]


def build_map(drive: RawDrive, detections: pd.DataFrame, track: PoseTrack,
              params: MapParams = MapParams(), workers: int = 1) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(map rows as artifacts.MAP, rejected candidates as artifacts.REJECTED); workers: processes
    that fit the elements (:func:`fit_elements`)."""
    seq = drive.meta.sequence
    if len(detections) == 0:
        log.warning("%s: no detections; the map is empty", seq)
        return _table([]), _rejected([])
    start = time.perf_counter()
    obs = observations(drive, detections, track, params.gate)
    groups, too_few = associate(obs, params.association)
    rejected = [_reject(k, [obs[i] for i in g], f"fewer than {params.association.min_observations} detections")
                for k, g in enumerate(too_few)]
    work, off_height = [], 0
    for group in groups:
        members = [obs[i] for i in group]
        if members[0].label == labels.TRAFFIC_LIGHT:
            off = off_height_members(members)
            off_height += int(off.sum())
            members = [o for o, bad in zip(members, off) if not bad]
        work.append((members, evidence(members)))
    t0 = time.perf_counter()
    results = fit_elements(work, params, workers)
    fit_time = time.perf_counter() - t0
    fitted = []
    for k, ((members, ev), (fit, costs, reason)) in enumerate(zip(work, results)):
        if reason:
            rejected.append(_reject(len(too_few) + k, members, reason))
        else:
            fitted.append((len(too_few) + k, members, ev, fit, costs))
    log.info("%s: %d traffic-light detections left out of their light: their points lie outside the height band "
             "its other detections agree on (a detection of its pole given the light's class)", seq, off_height)
    rates = detection_rates([f[3] for f in fitted], [f[1] for f in fitted], Visibility(drive, track, params.visibility))
    rate = look_alike_rate(rates, params, seq)
    rows, cameras = [], {}
    for (candidate, members, ev, fit, costs), (detected, visible) in zip(fitted, rates):
        why = looks_alike(detected, visible, params, rate)
        if why:
            rejected.append(_reject(candidate, members, f"detected in {detected} of {visible} frames that could see it "
                                                        f"({why})", visible))
            continue
        element = len(rows) + 1
        rows.append(_row(element, members[0].label, fit, members, ev, costs, visible))
        cameras[element] = np.mean([o.origin[:2] for o in members], axis=0)
    table = orient_signs(_table(rows), cameras, drive, track, params.facing)
    counts = {labels.class_name(c): int((table["class"] == c).sum()) for c in labels.OBJECT_CLASSES}
    reasons = pd.Series([r["reason"].split(" (")[0] for r in rejected]).value_counts().to_dict()
    log.info("%s: %d elements %s from %d detections in %.1f s (fitting %.1f s, %.1f ms per element); "
             "%d candidates rejected: %s", seq, len(table), counts, len(detections), time.perf_counter() - start,
             fit_time, 1e3 * fit_time / max(len(rows), 1), len(rejected), reasons)
    log.info("%s: %d elements fitted in %.1f s, by up to %d processes (at least %d elements each)", seq, len(work),
             fit_time, workers, ELEMENTS_PER_PROCESS)
    return table, _rejected(sorted(rejected, key=lambda r: r["candidate"]))


ELEMENTS_PER_PROCESS = 32  # a process takes about a second to start; 32 elements take 2-4 s to fit


def fit_elements(work: list[tuple[list[Observation], Evidence]], params: MapParams,
                 workers: int = 1) -> list[tuple[Fit | None, dict, str]]:
    """:func:`_fit_element` of each (members, evidence), in order. The elements are independent:
    with workers > 1 they are fitted in up to that many processes, at least
    :data:`ELEMENTS_PER_PROCESS` each (:func:`xdmap.parallel.starmap`), and the results are the
    same as in one process."""
    workers = max(1, min(workers, len(work) // ELEMENTS_PER_PROCESS))
    return parallel.starmap(_fit_element, [(members, ev, params) for members, ev in work], workers)


def _fit_element(members: list[Observation], ev: Evidence, params: MapParams) -> tuple[Fit | None, dict, str]:
    """(fit, shape costs, "") of one element, or (None, {}, the reason it is rejected). Fewer than
    min_points points: from the outline rays, when views with parallax see it and the fit's
    sigma of x and y says they determine it."""
    views = len({o.frame for o in members})
    if views < params.min_views:
        return None, {}, f"fewer than {params.min_views} views ({views})"
    ray_only = len(ev.points) < params.min_points
    if ray_only and (parallax := baseline_deg(ev)) < params.min_ray_baseline_deg:
        return None, {}, (f"ray-only ({len(ev.points)} points): views {parallax:.1f} deg apart "
                          f"(< {params.min_ray_baseline_deg})")
    if members[0].label in CYLINDER_CLASSES:
        fit, costs = fit_cylinder(ev, params.fit), {}
    else:
        fit, costs = fit_sign(ev, params.fit)
    if not fit.success:
        return None, {}, "the fit did not converge"
    if fit.shape == "cylinder" and not (height := fit.params["z_top"] - fit.params["z"]) >= MIN_CYLINDER_HEIGHT_M:
        return None, {}, f"degenerate cylinder: height {height:.2f} m (< {MIN_CYLINDER_HEIGHT_M})"
    sigma = max(fit.sigma["x"], fit.sigma["y"])
    if ray_only and not sigma <= params.max_ray_sigma_m:
        return None, {}, f"ray-only fit not determined (sigma of x or y {sigma:.2f} m > {params.max_ray_sigma_m})"
    return fit, costs, ""


def _reject(candidate: int, members: list[Observation], reason: str, visible: int = -1) -> dict:
    pts = np.concatenate([o.points for o in members])
    centre = np.median(pts, axis=0) if len(pts) else np.full(3, np.nan)
    return {"candidate": candidate, "class": members[0].label, "n_detections": len(members),
            "n_views": len({o.frame for o in members}), "n_visible": visible, "n_points": len(pts),
            "x": centre[0], "y": centre[1], "z": centre[2], "reason": reason, "detections": [o.detection for o in members]}


def _table(rows: list[dict]) -> pd.DataFrame:
    return artifacts.MAP.conform(pd.DataFrame(rows, columns=artifacts.MAP.names))


def _rejected(rows: list[dict]) -> pd.DataFrame:
    return artifacts.REJECTED.conform(pd.DataFrame(rows, columns=artifacts.REJECTED.names))
