"""The geographic split (DESIGN section 6): train, test and buffer frames from test-area polygons.

A frame whose reference position (its estimated pose) lies in a test area is test; one
outside but within buffer_m of a test area of its city is buffer (unused); the rest is
train. The split is checked, not trusted: no train frame may lie within the minimum
distance of a test frame of the same city, and neither train nor test may be empty.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import pandas as pd
from matplotlib.path import Path as Polygon
from scipy.spatial import cKDTree

log = logging.getLogger(__name__)

TRAIN, TEST, BUFFER = "train", "test", "buffer"
SPLIT_COLUMNS = {"sequence": "string", "city": "string", "frame": "int64", "t": "float64", "x": "float64", "y": "float64",
                 "split": "string", "area": "string", "evaluate": "bool"}
"""split.parquet: one row per frame of every sequence; x, y: estimated reference position (m); area: the test area a test or buffer
frame belongs to ("" for train); evaluate: the test frames that are scored (every n-th)."""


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


def areas_from_config(split_cfg: dict) -> list[TestArea]:
    return [TestArea(a["name"], a["city"], np.asarray(a["polygon"], dtype=np.float64)) for a in split_cfg["test_areas"]]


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


def split_frames(poses: dict[str, tuple[str, pd.DataFrame]], areas: list[TestArea], buffer_m: float,
                 eval_every: int) -> pd.DataFrame:
    """The split table of all sequences: poses maps sequence -> (city, poses table with frame, t, x, y)."""
    parts = []
    for seq, (city, table) in poses.items():
        xy = table[["x", "y"]].to_numpy(np.float64)
        split, area = assign(xy, city, areas, buffer_m)
        is_test = split == TEST
        evaluate = np.zeros(len(xy), bool)
        evaluate[np.flatnonzero(is_test)[::eval_every]] = True
        parts.append(pd.DataFrame({"sequence": seq, "frame": table["frame"].to_numpy(np.int64),
                                   "t": table["t"].to_numpy(np.float64), "x": xy[:, 0], "y": xy[:, 1],
                                   "split": split, "area": area, "evaluate": evaluate, "city": city}))
    return pd.concat(parts, ignore_index=True)[list(SPLIT_COLUMNS)].astype(SPLIT_COLUMNS)


def check_split(table: pd.DataFrame, min_distance_m: float) -> dict[str, int]:
    """Raise SplitError on leakage or an empty split; return the frame count per split."""
    counts = {s: int((table["split"] == s).sum()) for s in (TRAIN, TEST, BUFFER)}
    for s in (TRAIN, TEST):
        if counts[s] == 0:
            raise SplitError(f"split: no {s} frames (counts {counts}); move or resize split.test_areas "
                             f"or split.buffer_m so that both train and test hold frames")
    for city, part in table.groupby("city"):
        test = part[part["split"] == TEST]
        train = part[part["split"] == TRAIN]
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
    return counts


def log_counts(table: pd.DataFrame, counts: dict[str, int]) -> None:
    log.info("split: %s frames; evaluated test frames: %d", counts, int(table["evaluate"].sum()))
    for seq, part in table.groupby("sequence", sort=False):
        log.info("  %s: %s", seq, part["split"].value_counts().to_dict())
