"""Mapping speed: fitting time per element on one core, and association + fitting of a whole
map at the paper's size (about 900 signs, 370 traffic lights, 640 poles), from synthetic
evidence of known primitives (tests/mapping_scenes.py) copied to spread-out positions; the
fitting in one process and in one per core (xdmap.mapping.build.fit_elements). Goal: <= 60 s."""

from __future__ import annotations

import os
import time

import numpy as np

from tests.mapping_scenes import cylinder_evidence, observations_of, plate_evidence
from xdmap import labels
from xdmap.mapping.associate import AssociationParams, associate
from xdmap.mapping.build import MapParams, evidence, fit_elements
from xdmap.mapping.fit import FitParams, fit_cylinder
from xdmap.mapping.plate_fit import fit_sign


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
    obs = []
    for label, n in counts.items():
        template = templates[label]
        centre = np.median(template.points, axis=0)
        for i in range(n):
            shift = np.array([rng.uniform(0, 4000), rng.uniform(0, 1000), 0.0]) - centre * [1, 1, 0]
            obs += observations_of(template, label, 12, shift, len(obs))
    start = time.perf_counter()
    groups, _ = associate(obs, AssociationParams())
    t_assoc = time.perf_counter() - start
    work = []
    for g in groups:
        members = [obs[i] for i in g]
        work.append((members, evidence(members)))
    cores = len(os.sched_getaffinity(0))
    times = {}
    for workers in sorted({1, cores}):
        start = time.perf_counter()
        fit_elements(work, MapParams(), workers)
        times[workers] = time.perf_counter() - start
    print(f"map at paper size: {len(obs)} detections -> {len(groups)} elements; association {t_assoc:.1f} s; fitting "
          + ", ".join(f"{t:.0f} s in {w} process{'es' if w > 1 else ''} ({1e3 * t / max(len(groups), 1):.0f} ms per element)"
                      for w, t in times.items()) + "; goal <= 60 s")
