"""The geographic split (DESIGN section 6): train, test and buffer frames from test-area polygons.

A frame whose reference position (its estimated pose) lies in a test area is test; one
outside but within buffer_m of a test area of its city is buffer (unused); the rest is
train. A frame's split depends only on its own position and the test areas, so each
sequence is split alone (:func:`split_sequence`, one job per sequence). The split is then
checked over every sequence together, not trusted (:func:`check_split`, one global job): no
train frame may lie within the minimum distance of a test frame of the same city, and
neither train nor test may be empty.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import pandas as pd
from matplotlib.path import Path as Polygon
from scipy.spatial import cKDTree

from xdmap import artifacts
from xdmap.variants import sampled_frames

log = logging.getLogger(__name__)

TRAIN, TEST, BUFFER = "train", "test", "buffer"


class SplitError(ValueError):
    """The split would leak test areas into training, or leaves a split empty."""


@dataclass(frozen=True, eq=False)
class TestArea:
    """A test polygon; points on its boundary count as inside (conservative)."""

    __test__ = False  # not a pytest test class
    name: str
    city: str
    polygon: np.ndarray  # [P,2] world x, y (m)

    def contains(self, xy: np.ndarray) -> np.ndarray:
        return self.distance(xy) == 0.0

    def distance(self, xy: np.ndarray) -> np.ndarray:
        """Distance (m) of points [N,2] to the polygon: 0 inside, else to the nearest edge."""
        a, b = self.polygon, np.roll(self.polygon, -1, axis=0)
        ab = b - a
        w = np.clip(np.einsum("npk,pk->np", xy[:, None, :] - a[None], ab) / np.einsum("pk,pk->p", ab, ab), 0.0, 1.0)
        nearest = a[None] + w[..., None] * ab[None]
        d = np.linalg.norm(xy[:, None, :] - nearest, axis=2).min(axis=1)
        return np.where(Polygon(self.polygon).contains_points(xy), 0.0, d)


def areas_from_config(test_areas: list[dict]) -> list[TestArea]:
    """The validated ``split.test_areas`` config entries (all, or a city's)."""
    return [TestArea(a["name"], a["city"], np.asarray(a["polygon"], dtype=np.float64)) for a in test_areas]


def assign(xy: np.ndarray, city: str, areas: list[TestArea], buffer_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Split [N] and area name [N] of positions [N,2] in a city."""
    split = np.full(len(xy), TRAIN, dtype=object)
    area = np.full(len(xy), "", dtype=object)
    nearest = np.full(len(xy), np.inf)
    for a in (a for a in areas if a.city == city):
        d = a.distance(xy)
        inside = d == 0.0
        split[inside], area[inside] = TEST, a.name
        near = ~inside & (split != TEST) & (d <= buffer_m) & (d < nearest)
        split[near], area[near] = BUFFER, a.name
        nearest = np.minimum(nearest, d)
    return split, area


def split_sequence(sequence: str, city: str, poses: pd.DataFrame, areas: list[TestArea], buffer_m: float,
                   eval_every: int) -> pd.DataFrame:
    """The split of one sequence (artifacts.SPLIT rows) from its poses (frame, t, x, y)."""
    xy = poses[["x", "y"]].to_numpy(np.float64)
    split, area = assign(xy, city, areas, buffer_m)
    evaluate = np.zeros(len(xy), bool)
    evaluate[np.flatnonzero(split == TEST)[::eval_every]] = True
    table = pd.DataFrame({"sequence": sequence, "city": city, "frame": poses["frame"].to_numpy(np.int64),
                          "t": poses["t"].to_numpy(np.float64), "x": xy[:, 0], "y": xy[:, 1],
                          "split": split, "area": area, "evaluate": evaluate})
    counts = table["split"].value_counts().to_dict()
    log.info("split %s (city %s): %s; %d test frames evaluated", sequence, city, counts, int(evaluate.sum()))
    return artifacts.SPLIT.conform(table)


def frames_used(split: pd.DataFrame, frame_rate_hz: float, rate_hz: float) -> list[int]:
    """The frames of one sequence's split that a model sees: its training frames sampled at
    rate_hz (:func:`xdmap.variants.sampled_frames`) and every evaluated test frame, sorted."""
    train = sampled_frames(split.loc[split["split"] == TRAIN, "frame"], frame_rate_hz, rate_hz)
    return sorted(set(train) | set(split.loc[split["evaluate"], "frame"].astype(int)))


def check_split(splits: dict[str, pd.DataFrame], min_distance_m: float) -> dict:
    """Check the splits of every sequence together (SplitError on leakage or an empty split) and
    return the record of the check (artifacts.SPLIT_CHECK): frames per split and city."""
    table = pd.concat(list(splits.values()), ignore_index=True)
    counts = {s: int((table["split"] == s).sum()) for s in (TRAIN, TEST, BUFFER)}
    for s in (TRAIN, TEST):
        if counts[s] == 0:
            raise SplitError(f"split: no {s} frames (counts {counts}); move or resize split.test_areas "
                             f"or split.buffer_m so that both train and test hold frames")
    cities = {}
    for city, part in table.groupby("city", sort=True):
        test = part[part["split"] == TEST]
        train = part[part["split"] == TRAIN]
        cities[str(city)] = {**{s: int((part["split"] == s).sum()) for s in (TRAIN, TEST, BUFFER)},
                             "evaluated": int(part["evaluate"].sum())}
        if len(test) == 0 or len(train) == 0:
            continue
        d, i = cKDTree(test[["x", "y"]].to_numpy()).query(train[["x", "y"]].to_numpy(), distance_upper_bound=min_distance_m)
        bad = np.isfinite(d) & (d < min_distance_m)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            a, b = train.iloc[k], test.iloc[int(i[k])]
            raise SplitError(f"split: {int(bad.sum())} train frame(s) lie within {min_distance_m} m of a test frame in "
                             f"city {city}, e.g. {a['sequence']} frame {a['frame']} is {d[k]:.1f} m from "
                             f"{b['sequence']} frame {b['frame']} (expected >= split.buffer_m)")
    log.info("split check: %s frames over %d sequences; evaluated test frames: %d", counts, len(splits),
             int(table["evaluate"].sum()))
    return {"min_distance_m": float(min_distance_m), "cities": cities, "sequences": list(splits)}
