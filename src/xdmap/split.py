"""The geographic split (architecture section 6): train, test and buffer frames from test-area polygons.

A frame whose reference position (its estimated pose) lies in a test area is test; one
outside but within buffer_m of a test area of its city is buffer (unused); the rest is
train. A frame's split depends only on its own position and the test areas, so each
sequence is split alone (:func:`split_sequence`, one job per sequence). The split is then
checked over every sequence together, not trusted (:func:`check_split`, one global job): no
train frame may lie within the minimum distance of a test frame of the same city, and
neither train nor test may be empty. The distance is measured frame to frame, not from the
polygons the split was made with, and recorded per city.

Frame distance is not the whole leak: a frame labels the map elements within the variant's
range tau, so an object beside a test area can be labelled in a training frame and in an
evaluated test frame (:func:`object_leak`). Objects are the map elements of every sequence of
a city matched by class and position; the measure counts, per (tau, training rate), the
objects within tau of a training frame a model sees and of an evaluated test frame. It is an
upper bound of the labelled overlap: an element within tau is rendered unless it is hidden or
too small.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from xdmap import artifacts
from xdmap.config import PAPER_BUFFER_M
from xdmap.drive import RawDrive
from xdmap.geometry import polygons
from xdmap.geometry.primitives import centres
from xdmap.variants import Variant, sampled_frames

log = logging.getLogger(__name__)

TRAIN, TEST, BUFFER = "train", "test", "buffer"
REPORT, REFUSE = "report", "refuse"  # split.object_leak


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
        return polygons.distance(self.polygon, xy)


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


def check_split(splits: dict[str, pd.DataFrame], min_distance_m: float, test_areas: bool = True) -> dict:
    """Check the splits of every sequence together (SplitError on leakage or an empty split) and
    return the record of the check (artifacts.SPLIT_CHECK): frames per split and city, and the
    measured least distance of a train frame to a test frame of the city. Without test areas
    (``test_areas`` False: a config that trains no model) every frame trains, by design."""
    table = pd.concat(list(splits.values()), ignore_index=True)
    counts = {s: int((table["split"] == s).sum()) for s in (TRAIN, TEST, BUFFER)}
    if not test_areas:
        log.info("split: no test areas (split.test_areas is empty): all %d frames are training frames", counts[TRAIN])
    for s in (TRAIN, TEST) if test_areas else (TRAIN,):
        if counts[s] == 0:
            raise SplitError(f"split: no {s} frames (counts {counts}); move or resize split.test_areas "
                             f"or split.buffer_m so that both train and test hold frames")
    cities = {}
    for city, part in table.groupby("city", sort=True):
        test = part[part["split"] == TEST]
        train = part[part["split"] == TRAIN]
        record = {**{s: int((part["split"] == s).sum()) for s in (TRAIN, TEST, BUFFER)},
                  "evaluated": int(part["evaluate"].sum()), "min_train_test_m": None}
        cities[str(city)] = record
        if len(test) == 0 or len(train) == 0:
            continue
        d, i = cKDTree(test[["x", "y"]].to_numpy()).query(train[["x", "y"]].to_numpy())
        record["min_train_test_m"] = float(d.min())
        bad = d < min_distance_m
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            a, b = train.iloc[k], test.iloc[int(i[k])]
            raise SplitError(f"split: {int(bad.sum())} train frame(s) lie within {min_distance_m} m of a test frame in "
                             f"city {city}, e.g. {a['sequence']} frame {a['frame']} is {d[k]:.1f} m from "
                             f"{b['sequence']} frame {b['frame']} (expected >= split.buffer_m)")
        if min_distance_m < PAPER_BUFFER_M:
            log.warning("split: city %s: train frames come within %.1f m of test frames (split.buffer_m %g < the "
                        "paper's %g m, accepted by split.allow_train_near_test)", city, d.min(), min_distance_m,
                        PAPER_BUFFER_M)
    log.info("split check: %s frames over %d sequences; evaluated test frames: %d", counts, len(splits),
             int(table["evaluate"].sum()))
    return {"min_distance_m": float(min_distance_m), "cities": cities, "sequences": list(splits)}


def lidar_xy(poses: pd.DataFrame, T_vehicle_lidar: np.ndarray) -> np.ndarray:
    """[N,2] world x, y of the LiDAR at each row of a pose table (the origin labels are rendered from)."""
    return (RawDrive.poses_matrix(poses)[1] @ T_vehicle_lidar)[:, :2, 3]


def match_objects(maps: dict[str, pd.DataFrame], match_m: float) -> dict[str, np.ndarray]:
    """{sequence: object id per map row}: elements of one class whose centres lie within match_m
    (horizontally) of each other, in any sequences, are one object (connected components)."""
    seqs = list(maps)
    xy = np.concatenate([centres(maps[s])[:, :2] for s in seqs]) if seqs else np.zeros((0, 2))
    cls = np.concatenate([maps[s]["class"].to_numpy(np.int64) for s in seqs]) if seqs else np.zeros(0, np.int64)
    pairs = cKDTree(xy).query_pairs(match_m, output_type="ndarray") if len(xy) else np.zeros((0, 2), np.int64)
    pairs = pairs[cls[pairs[:, 0]] == cls[pairs[:, 1]]]
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(xy), len(xy)))
    _, labels = connected_components(graph, directed=False)
    bounds = np.cumsum([0] + [len(maps[s]) for s in seqs])
    return {s: labels[bounds[k]:bounds[k + 1]] for k, s in enumerate(seqs)}


LEAK_COLUMNS = ["city", "range_m", "rate_hz", "train_frames_used", "evaluated_frames", "objects_evaluated",
                "objects_trained", "objects_leaked", "leaked_pct", "example"]


def object_leak(splits: dict[str, pd.DataFrame], origins: dict[str, np.ndarray], maps: dict[str, pd.DataFrame],
                exposures: list[tuple[float, float]], frame_rate_hz: float, match_m: float) -> pd.DataFrame:
    """Per city and (range tau in m, training rate in Hz): the objects within tau of an evaluated
    test frame, of a training frame a model sees, and of both (the leak; see the module doc).
    ``origins`` holds each split row's LiDAR x, y (:func:`lidar_xy`); ``maps`` each sequence's map."""
    rows = []
    cities = sorted({str(t["city"].iloc[0]) for t in splits.values() if len(t)})
    for city in cities:
        seqs = [s for s, t in splits.items() if len(t) and t["city"].iloc[0] == city]
        objects = match_objects({s: maps[s] for s in seqs}, match_m)
        xy = {s: centres(maps[s])[:, :2] for s in seqs}
        for range_m, rate_hz in exposures:
            trained, evaluated, n_train, n_eval = {}, {}, 0, 0
            for s in seqs:
                frames = splits[s]["frame"].to_numpy()
                used = np.isin(frames, sampled_frames(frames[(splits[s]["split"] == TRAIN).to_numpy()], frame_rate_hz,
                                                      rate_hz))
                scored = splits[s]["evaluate"].to_numpy(bool)
                _within(s, origins[s][used], frames[used], xy[s], objects[s], range_m, trained)
                _within(s, origins[s][scored], frames[scored], xy[s], objects[s], range_m, evaluated)
                n_train += int(used.sum())
                n_eval += int(scored.sum())
            leaked = sorted(set(trained) & set(evaluated))
            example = ""
            if leaked:
                (ts, tf, td), (es, ef, ed) = trained[leaked[0]], evaluated[leaked[0]]
                example = f"{ts} frame {tf} at {td:.1f} m and {es} frame {ef} at {ed:.1f} m"
            rows.append({"city": city, "range_m": float(range_m), "rate_hz": float(rate_hz),
                         "train_frames_used": n_train, "evaluated_frames": n_eval,
                         "objects_evaluated": len(evaluated), "objects_trained": len(trained),
                         "objects_leaked": len(leaked),
                         "leaked_pct": 100.0 * len(leaked) / len(evaluated) if evaluated else 0.0,
                         "example": example})
    return pd.DataFrame(rows, columns=LEAK_COLUMNS)


def _within(seq: str, origins: np.ndarray, frames: np.ndarray, xy: np.ndarray, objects: np.ndarray, range_m: float,
            seen: dict[int, tuple[str, int, float]]) -> None:
    """Add to ``seen`` {object: (sequence, nearest frame, distance)} the objects of the elements at
    ``xy`` within range_m of one of the frames' origins; an object seen before keeps its entry."""
    if len(origins) == 0 or len(xy) == 0:
        return
    d, i = cKDTree(origins).query(xy)
    near = d <= range_m
    for obj, dist, frame in zip(objects[near], d[near], frames[i[near]]):
        seen.setdefault(int(obj), (seq, int(frame), float(dist)))


def object_leak_of(splits: dict[str, pd.DataFrame], poses: dict[str, pd.DataFrame], maps: dict[str, pd.DataFrame],
                   rigs: dict[str, np.ndarray], variants: list[str], frame_rate_hz: float,
                   match_m: float) -> pd.DataFrame:
    """:func:`object_leak` of the rendered variants from each sequence's split, poses, map and
    T_vehicle_lidar (all keyed by sequence; the poses' rows are the split's frames)."""
    for name, table in (("poses", poses), ("maps", maps), ("rigs", rigs)):
        if set(table) != set(splits):
            raise SplitError(f"split check: {name} of sequences {sorted(table)}, splits of {sorted(splits)} "
                             "(expected the same sequences)")
    origins = {}
    for seq, split in splits.items():
        if not np.array_equal(poses[seq]["frame"].to_numpy(), split["frame"].to_numpy()):
            raise SplitError(f"split check: {seq}: the poses' frames are not the split's (expected one row per frame)")
        origins[seq] = lidar_xy(poses[seq], rigs[seq])
    return object_leak(splits, origins, maps, exposures_of(variants), frame_rate_hz, match_m)


def enforce_object_leak(leak: pd.DataFrame, policy: str) -> None:
    """Log every leak; with policy ``refuse`` a leak is a SplitError naming its first example."""
    for row in leak[leak["objects_leaked"] > 0].itertuples():
        message = (f"split: city {row.city}, tau {row.range_m:g} m, training at {row.rate_hz:g} Hz: "
                   f"{row.objects_leaked} of {row.objects_evaluated} objects of evaluated test frames are within tau "
                   f"of a training frame too, e.g. one within tau of {row.example}")
        if policy == REFUSE:
            raise SplitError(message + " (split.object_leak is refuse: widen split.buffer_m, or set it to report)")
        log.warning("%s (split.object_leak: report)", message)


def exposures_of(variants: list[str]) -> list[tuple[float, float]]:
    """The distinct (range tau in m, training rate in Hz) of the rendered variants, sorted."""
    parsed = [Variant.parse(v) for v in variants]
    return sorted({(float(v.range_m), float(v.rate_hz)) for v in parsed})


def split_table(check: dict, leak: pd.DataFrame) -> pd.DataFrame:
    """The split table: per city its frames by split and measured train-test gap, then per
    (tau, rate) the training frames used and the object leak (:func:`object_leak`)."""
    frames = pd.DataFrame([{"city": city, **{k: record[k] for k in (TRAIN, TEST, BUFFER, "evaluated")},
                            "min_train_test_m": record["min_train_test_m"], "buffer_m": check["min_distance_m"]}
                           for city, record in check["cities"].items()])
    return frames.merge(leak.drop(columns="evaluated_frames"), on="city", how="left")
