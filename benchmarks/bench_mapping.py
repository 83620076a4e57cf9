"""Mapping speed on one core: fitting time per element, and association + fitting of a whole
map at the paper's size (about 900 signs, 370 traffic lights, 640 poles), from synthetic
evidence of known primitives (tests/mapping_scenes.py) copied to spread-out positions."""

from __future__ import annotations

import time

import numpy as np

from tests.mapping_scenes import cylinder_evidence, plate_evidence
from xdmap import labels
from xdmap.mapping.associate import AssociationParams, associate
from xdmap.mapping.build import evidence
from xdmap.mapping.fit import Evidence, FitParams, fit_cylinder, fit_sign
from xdmap.mapping.observations import Observation


def _per_view(ev: Evidence, n_views: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Split evidence into n_views observations (points and rays in equal parts)."""
    p = np.array_split(np.arange(len(ev.points)), n_views)
    r = np.array_split(np.arange(len(ev.rays)), n_views)
    return [(ev.points[a], ev.origins[b][0] if len(b) else ev.origins[0], ev.rays[b]) for a, b in zip(p, r)]


def main() -> None:
    params = FitParams()
    templates = {labels.POLE: cylinder_evidence(r=0.1)[0], labels.TRAFFIC_LIGHT: cylinder_evidence(r=0.18, z0=3.0,
                                                                                              z1=3.9)[0],
                 labels.TRAFFIC_SIGN: plate_evidence("triangle")[0]}
    for label, ev in templates.items():
        fit = fit_cylinder if label != labels.TRAFFIC_SIGN else (lambda e, p: fit_sign(e, p)[0])
        fit(ev, params)
        start = time.perf_counter()
        for _ in range(5):
            fit(ev, params)
        ms = 1e3 * (time.perf_counter() - start) / 5
        print(f"fit {labels.class_name(label)}: {ms:.0f} ms per element ({len(ev.points)} points, {len(ev.rays)} rays)")
    counts = {labels.TRAFFIC_SIGN: 900, labels.TRAFFIC_LIGHT: 370, labels.POLE: 640}
    rng = np.random.default_rng(0)
    obs, k = [], 0
    for label, n in counts.items():
        template = templates[label]
        centre = np.median(template.points, axis=0)
        for i in range(n):
            shift = np.array([rng.uniform(0, 4000), rng.uniform(0, 1000), 0.0]) - centre * [1, 1, 0]
            for j, (pts, origin, rays) in enumerate(_per_view(template, 12)):
                obs.append(Observation(k, j, label, pts + shift, origin + shift, rays, rays[0] if len(rays) else
                                       np.array([1.0, 0, 0]), 1 / 403, len(pts)))
                k += 1
    start = time.perf_counter()
    groups, _ = associate(obs, AssociationParams())
    t_assoc = time.perf_counter() - start
    start = time.perf_counter()
    for g in groups:
        members = [obs[i] for i in g]
        ev = evidence(members)
        if members[0].label == labels.TRAFFIC_SIGN:
            fit_sign(ev, params)
        else:
            fit_cylinder(ev, params)
    t_fit = time.perf_counter() - start
    print(f"map at paper size: {len(obs)} detections -> {len(groups)} elements; association {t_assoc:.1f} s, "
          f"fitting {t_fit:.0f} s ({1e3 * t_fit / max(len(groups), 1):.0f} ms per element)")
