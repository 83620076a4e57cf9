"""Association of the detections of one physical object across frames, in the world frame.

  1. every detection with points is placed at the median of its points (cylinder classes by
     x, y only: the visible part of a pole varies from view to view);
  2. greedy, in frame order: a detection joins the nearest element of its own class whose
     running centre lies within gate_m, else it starts a new element (so gaps and occlusion
     do not matter: there is no time window);
  3. fragments merge: elements of one class closer than merge_m are joined, repeatedly;
  4. detections without points (far, occluded) join the element of their class nearest to
     their viewing ray, within gate_m, when its centre lies in front of the camera;
  5. elements with fewer than min_observations detections are rejected (one-off false
     positives), with the reason recorded.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from xdmap import labels
from xdmap.mapping.observations import Observation

CYLINDER_CLASSES = (labels.POLE, labels.TRAFFIC_LIGHT)


@dataclass(frozen=True)
class AssociationParams:
    gate_m: float = 0.8
    merge_m: float = 0.6
    min_observations: int = 3


def _centre(obs: Observation) -> np.ndarray:
    return np.median(obs.points, axis=0)


def _ray_distance(obs: Observation, centre: np.ndarray) -> float:
    """Distance of a centre to the detection's viewing ray (horizontal only for cylinders); inf behind."""
    v = centre - obs.origin
    ray = obs.centre_ray
    if obs.label in CYLINDER_CLASSES:
        v, ray = v[:2], ray[:2] / max(np.linalg.norm(ray[:2]), 1e-9)
    along = float(v @ ray)
    return np.inf if along <= 0 else float(np.linalg.norm(v - along * ray))


def associate(obs: list[Observation], params: AssociationParams) -> tuple[list[list[int]], list[list[int]]]:
    """Groups of observation indices: (elements with >= min_observations, rejected groups)."""
    n = len(obs)
    sums, counts, label_of = np.zeros((n, 3)), np.zeros(n), np.zeros(n, np.int64)
    member = np.full(n, -1)
    k = 0  # elements so far
    for i, o in enumerate(obs):
        if len(o.points) == 0:
            continue
        c = _centre(o)
        centres = sums[:k] / np.maximum(counts[:k, None], 1)
        d = centres - c
        dist = np.hypot(d[:, 0], d[:, 1]) if o.label in CYLINDER_CLASSES else np.linalg.norm(d, axis=1)
        dist[label_of[:k] != o.label] = np.inf
        best = int(np.argmin(dist)) if k else -1
        if best < 0 or dist[best] >= params.gate_m:
            best, k = k, k + 1
            label_of[best] = o.label
        member[i] = best
        sums[best] += c
        counts[best] += 1
    # merge fragments: union of same-class elements closer than merge_m (transitively)
    centres = sums[:k] / np.maximum(counts[:k, None], 1)
    parent = np.arange(k)

    def root(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for lab in np.unique(label_of[:k]):
        idx = np.flatnonzero(label_of[:k] == lab)
        pts = centres[idx, :2] if lab in CYLINDER_CLASSES else centres[idx]
        for a, b in sorted(cKDTree(pts).query_pairs(params.merge_m)):
            parent[root(int(idx[b]))] = root(int(idx[a]))
    roots = np.array([root(a) for a in range(k)], dtype=np.int64)
    member = np.where(member >= 0, roots[np.maximum(member, 0)], -1)
    final = np.unique(roots)
    sums_f = np.stack([sums[:k][roots == r].sum(0) for r in final]) if k else np.zeros((0, 3))
    counts_f = np.array([counts[:k][roots == r].sum() for r in final])
    centres = sums_f / np.maximum(counts_f[:, None], 1)
    labels_f = label_of[final]
    index = {int(r): j for j, r in enumerate(final)}
    groups: list[list[int]] = [[] for _ in final]
    for i in np.flatnonzero(member >= 0):
        groups[index[int(member[i])]].append(int(i))
    # detections without points join along their viewing ray
    for i, o in enumerate(obs):
        if len(o.points) > 0:
            continue
        same = np.flatnonzero(labels_f == o.label)
        if len(same) == 0:
            continue
        d = np.array([_ray_distance(o, centres[j]) for j in same])
        if d.min() < params.gate_m:
            groups[int(same[np.argmin(d)])].append(i)
    keep = [sorted(g) for g in groups if len(g) >= params.min_observations]
    rejected = [sorted(g) for g in groups if len(g) < params.min_observations]
    return keep, rejected
