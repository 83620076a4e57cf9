"""One map per city from the maps of its sequences (``mapping.scope: city``).

Each sequence is mapped in its own estimated world frame (:func:`xdmap.mapping.build.build_map`).
The frames of two sequences differ by their GNSS biases: decimetres, wandering slowly along a
drive (the pose quality's global errors). Pooling the raw observations of every sequence into
one fit blurs every element two sequences share; measured on the default run it lowered pole
recall from 98.1 to 89.1 % and precision from 89.8 to 75.1 %, and raised the median pole height
error from 0.14 to 0.41 m. So the city map fuses elements, not observations:

1. **objects**: elements of one class from two sequences closer than ``fuse_m`` (cylinders by
   axis x, y; plates by centre x, y, z), once the second sequence's frame is shifted onto the
   first's (:func:`frame_shift`), are copies of one object: mutual nearest pairs, joined
   transitively, never two elements of one sequence in one object. Two frames can lie more
   than ``fuse_m`` apart: on the default drives with car-like turns, seq3's global error is
   1.04 m, and matching unshifted left seq3's and seq6's views with 48 and 54 extra poles;
2. **offsets**: between two sequences' frames near a point, the median difference of their
   copies of the shared objects within ``offset_radius_m`` of it (the ``offset_neighbours``
   nearest where fewer lie within); the fused residual, each shared copy against its partner
   moved by the offset of its neighbours (itself left out), is logged;
3. **views**: a sequence's map is its own elements, plus each object that only other sequences
   mapped, copied from the sequence that detected it most and moved into this sequence's frame
   by the local offset, with no detections (this sequence saw it too rarely, or not at all).
   Element ids are the city's object ids, the same in every view.

An object that one sequence detects too rarely to map (fewer than min_observations detections,
or a rate below the look-alike threshold there) reaches its labels from the sequences that map
it; a look-alike that one sequence maps reaches the others' views too.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from xdmap import artifacts
from xdmap.drive import RawDrive
from xdmap.mapping.associate import CYLINDER_CLASSES
from xdmap.mapping.build import MapParams, build_map
from xdmap.mapping.empty import refuse_empty
from xdmap.motion import PoseTrack

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CityParams:
    fuse_m: float = 1.0
    offset_radius_m: float = 100.0
    offset_neighbours: int = 5
    shift_m: float = 3.0

    @staticmethod
    def from_config(section: dict) -> "CityParams":
        return CityParams(**{k: section[k] for k in ("fuse_m", "offset_radius_m", "offset_neighbours", "shift_m")})


@dataclass(frozen=True, eq=False)
class Source:
    """One sequence's inputs to a map: its drive, detections and estimated pose track."""

    drive: RawDrive
    detections: pd.DataFrame
    track: PoseTrack


def city_sources(sequences: list[str], drives: dict[str, RawDrive], detections: dict[str, pd.DataFrame],
                 tracks: dict[str, PoseTrack]) -> list[Source]:
    """The Sources of a city's ``sequences``, in that order, from inputs keyed by the sequence each
    records; a sequence missing from any of them, or one that is not the city's, is an error."""
    for name, given in (("drives", drives), ("detections", detections), ("poses", tracks)):
        if set(given) != set(sequences):
            raise artifacts.ArtifactError(name, "sequence", f"the city's sequences {sorted(sequences)}",
                                          f"{sorted(given)}")
    return [Source(drives[s], detections[s], tracks[s]) for s in sequences]


def _key_points(table: pd.DataFrame) -> np.ndarray:
    """[N,3] where each element is matched: x, y and z (a cylinder's z is not compared)."""
    xyz = table[["x", "y", "z"]].to_numpy(np.float64).copy()
    xyz[np.isin(table["class"].to_numpy(), CYLINDER_CLASSES), 2] = 0.0
    return xyz


def city_map(sources: list[Source], params: MapParams = MapParams(), city: CityParams = CityParams(),
             workers: int = 1) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(artifacts.CITY_MAP, artifacts.CITY_REJECTED) of a city's sources: each sequence mapped alone
    (build_map, ``workers`` processes), then fused (:func:`fuse`). A city map without elements is an
    EmptyMapError unless params.allow_empty."""
    maps, rejected = {}, []
    for source in sources:
        seq = source.drive.meta.sequence
        maps[seq], out = build_map(source.drive, source.detections, source.track, params, workers)
        rejected.append(out.assign(sequence=seq))
    rejected = pd.concat(rejected, ignore_index=True) if rejected else artifacts.CITY_REJECTED.empty()
    table = fuse(maps, city)
    refuse_empty(table, f"city map of sequences {', '.join(maps)}", params.allow_empty)
    return table, artifacts.CITY_REJECTED.conform(rejected)


def _mutual_pairs(key_a: np.ndarray, cls_a: np.ndarray, key_b: np.ndarray, cls_b: np.ndarray,
                  within_m: float) -> list[tuple[float, int, int]]:
    """(distance, index in a, index in b) of the mutual nearest elements of one class closer than within_m."""
    pairs = []
    for c in np.intersect1d(cls_a, cls_b):
        ia, ib = np.flatnonzero(cls_a == c), np.flatnonzero(cls_b == c)
        d_ab, j_ab = cKDTree(key_b[ib]).query(key_a[ia])
        _, j_ba = cKDTree(key_a[ia]).query(key_b[ib])
        pairs += [(float(d), int(ia[k]), int(ib[j])) for k, (d, j) in enumerate(zip(d_ab, j_ab))
                  if d < within_m and j_ba[j] == k]
    return pairs


def frame_shift(key_a: np.ndarray, cls_a: np.ndarray, key_b: np.ndarray, cls_b: np.ndarray,
                params: CityParams = CityParams()) -> tuple[np.ndarray, int]:
    """The horizontal shift [3] (m; z 0) that moves sequence b's frame onto a's, and the pairs it
    rests on: the median of (a - b) over the mutual nearest elements of one class within shift_m
    (key points [N,3] and classes [N] of each), then again over those within fuse_m once b is
    shifted by it. Zero with no pair: the frames are taken as they are."""
    def median_shift(pairs: list[tuple[float, int, int]]) -> np.ndarray:
        ia, ib = np.array([p[1] for p in pairs]), np.array([p[2] for p in pairs])
        return np.r_[np.median(key_a[ia, :2] - key_b[ib, :2], axis=0), 0.0]

    coarse = _mutual_pairs(key_a, cls_a, key_b, cls_b, params.shift_m)
    fine = _mutual_pairs(key_a, cls_a, key_b + median_shift(coarse), cls_b, params.fuse_m) if coarse else []
    return (median_shift(fine), len(fine)) if fine else (np.zeros(3), 0)


def fuse(maps: dict[str, pd.DataFrame], params: CityParams = CityParams()) -> pd.DataFrame:
    """The city map (artifacts.CITY_MAP) of the sequences' maps ({sequence: MAP rows}, in order):
    every element of every sequence with its sequence and the object it is a copy of."""
    parts = [table.assign(sequence=seq) for seq, table in maps.items() if len(table)]
    if not parts:
        return artifacts.CITY_MAP.empty()
    rows = pd.concat(parts, ignore_index=True)
    seq_of = rows["sequence"].to_numpy()
    key, cls = _key_points(rows), rows["class"].to_numpy()
    pairs = []
    names = list(dict.fromkeys(seq_of))
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            ia, ib = np.flatnonzero(seq_of == a), np.flatnonzero(seq_of == b)
            shift, n = frame_shift(key[ia], cls[ia], key[ib], cls[ib], params)
            if n:
                log.info("city map: %s's frame lies (%.3f, %.3f) m from %s's, from %d shared elements", b,
                         -shift[0], -shift[1], a, n)
            pairs += [(d, int(ia[p]), int(ib[q])) for d, p, q in
                      _mutual_pairs(key[ia], cls[ia], key[ib] + shift, cls[ib], params.fuse_m)]
    parent = np.arange(len(rows))
    members = [{s} for s in seq_of]

    def root(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    refused = 0
    for _, p, q in sorted(pairs):
        rp, rq = root(p), root(q)
        if rp == rq:
            continue
        if members[rp] & members[rq]:
            refused += 1  # would put two elements of one sequence into one object
            continue
        parent[rq] = rp
        members[rp] |= members[rq]
    roots = np.array([root(k) for k in range(len(rows))])
    _, first = np.unique(roots, return_index=True)
    number = {int(roots[k]): n + 1 for n, k in enumerate(sorted(first))}
    rows["object"] = [number[int(r)] for r in roots]
    copies = rows.groupby("object")["sequence"].nunique()
    log.info("city map: %d elements of %d sequences are %d objects (%d seen by several sequences, up to %d); "
             "%d joins refused (two elements of one sequence)", len(rows), len(parts), len(copies),
             int((copies > 1).sum()), int(copies.max()), refused)
    city = artifacts.CITY_MAP.conform(rows)
    _log_residual(city, params)
    return city


def _offset(shared_here: np.ndarray, shared_there: np.ndarray, tree: cKDTree | None, at: np.ndarray,
            params: CityParams, leave_out: int = -1) -> np.ndarray | None:
    """[3] the median of (here - there) over the shared objects near ``at`` (a point of the other
    sequence's frame): those within offset_radius_m, or the offset_neighbours nearest; None when
    no shared object is left."""
    if tree is None:
        return None
    near = [k for k in tree.query_ball_point(at[:2], params.offset_radius_m) if k != leave_out]
    if len(near) < params.offset_neighbours:
        n = min(params.offset_neighbours + (leave_out >= 0), len(shared_there))
        _, idx = tree.query(at[:2], k=n)
        near = [int(k) for k in np.atleast_1d(idx) if k != leave_out][: params.offset_neighbours]
    if not near:
        return None
    return np.median(shared_here[near] - shared_there[near], axis=0)


def _shared(city: pd.DataFrame, here: str, there: str) -> tuple[np.ndarray, np.ndarray, cKDTree | None]:
    """Positions [S,3] in ``here``'s and ``there``'s frames of the objects both mapped, and a tree
    over the latter's x, y."""
    a = city[city["sequence"] == here].set_index("object")[["x", "y", "z"]]
    b = city[city["sequence"] == there].set_index("object")[["x", "y", "z"]]
    both = a.index.intersection(b.index)
    if len(both) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3)), None
    P_here, P_there = a.loc[both].to_numpy(np.float64), b.loc[both].to_numpy(np.float64)
    return P_here, P_there, cKDTree(P_there[:, :2])


def _log_residual(city: pd.DataFrame, params: CityParams) -> None:
    """The fused residual: each shared copy against its partner's copy moved by the local offset of
    the other shared objects (leave one out); and the raw distance between copies."""
    seqs = list(dict.fromkeys(city["sequence"]))
    raw, residual = [], []
    for i, here in enumerate(seqs):
        for there in seqs[i + 1:]:
            P_here, P_there, tree = _shared(city, here, there)
            for k in range(len(P_here)):
                raw.append(float(np.linalg.norm(P_here[k, :2] - P_there[k, :2])))
                off = _offset(P_here, P_there, tree, P_there[k], params, leave_out=k)
                if off is not None:
                    residual.append(float(np.linalg.norm(P_here[k, :2] - (P_there[k, :2] + off[:2]))))
    if raw:
        log.info("city map: %d shared copies; horizontal distance between copies median %.3f m, after the local "
                 "offset between the sequences' frames %s m", len(raw), float(np.median(raw)),
                 f"{np.median(residual):.3f}" if residual else "n/a")


def sequence_view(city: pd.DataFrame, sequence: str, params: CityParams = CityParams()) -> pd.DataFrame:
    """The city map as ``sequence`` uses it (artifacts.MAP, element = the city's object id): its own
    elements, and each object only the others mapped, from the sequence that detected it most,
    moved into this sequence's frame by the local offset (see the module doc), without detections."""
    own = city[city["sequence"] == sequence]
    rows = [own.assign(element=own["object"])]
    borrowed = city[(city["sequence"] != sequence) & ~city["object"].isin(own["object"])]
    own_key, own_class = _key_points(own), own["class"].to_numpy()
    shared = {}
    unaligned, copies = 0, 0
    for obj, group in borrowed.groupby("object", sort=True):
        donor = group.sort_values(["n_detections", "sequence"], ascending=[False, True]).iloc[0]
        if donor["sequence"] not in shared:
            shared[donor["sequence"]] = _shared(city, sequence, donor["sequence"])
        P_here, P_there, tree = shared[donor["sequence"]]
        off = _offset(P_here, P_there, tree, donor[["x", "y", "z"]].to_numpy(np.float64), params)
        if off is None:
            off, unaligned = np.zeros(3), unaligned + 1
        row = donor.copy()
        row["x"], row["y"], row["z"] = donor["x"] + off[0], donor["y"] + off[1], donor["z"] + off[2]
        row["element"], row["detections"] = obj, []
        lent = row.to_frame().T
        # moved into this frame, it may land on an own element that the raw positions kept apart
        # (frames more than fuse_m apart there): a copy of it, not another object
        same = own_class == donor["class"]
        if same.any() and np.min(np.linalg.norm(own_key[same] - _key_points(lent)[0], axis=1)) < params.fuse_m:
            copies += 1
            continue
        rows.append(lent)
    view = pd.concat(rows, ignore_index=True).sort_values("element", kind="stable")
    log.info("%s: its map view holds %d own elements and %d of other sequences (%d without a shared object to "
             "align them by, placed as mapped; %d left out: copies of own elements once aligned)", sequence,
             len(own), len(rows) - 1, unaligned, copies)
    return artifacts.MAP.conform(view[artifacts.MAP.names].reset_index(drop=True))


def city_objects(city: pd.DataFrame) -> pd.DataFrame:
    """One copy per object (the most detected; artifacts.MAP rows, element = object), in the frame of
    the sequence it comes from: what the city's PLY shows."""
    best = city.sort_values(["object", "n_detections", "sequence"], ascending=[True, False, True], kind="stable")
    best = best.drop_duplicates("object").assign(element=lambda t: t["object"])
    return artifacts.MAP.conform(best[artifacts.MAP.names].reset_index(drop=True))
