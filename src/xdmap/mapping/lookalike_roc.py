"""The ROC of the look-alike tests against the truth (rule look_alike_roc; an evaluation step: it
reads the true camera ids). Each candidate that a sequence's map judged is labelled by what its
detections saw (:func:`look_alike_candidates`), scored under every test
(:func:`xdmap.mapping.lookalike.candidate_scores`), and the tests' ROC curves, AUCs and what
they keep at the configured threshold are tabled (:func:`xdmap.mapping.lookalike.roc_tables`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from xdmap import artifacts, labels
from xdmap.drive import RawDrive
from xdmap.mapping import lookalike
from xdmap.mapping.quality import detection_instances


def look_alike_candidates(drive: RawDrive, detections: pd.DataFrame, own: pd.DataFrame,
                          rejected: pd.DataFrame) -> pd.DataFrame:
    """The candidates that a sequence's look-alike test judged (xdmap.mapping.lookalike), with the
    truth: its own map elements (``own``: artifacts.MAP rows this sequence detected) and the
    candidates it rejected as look-alikes (``rejected`` rows with n_visible >= 0). Columns:
    sequence, class, kept, detected (views), visible, truth and real. truth: ``object`` when more
    than half of the candidate's detections see one true instance of its class and no candidate
    of the sequence has more detections of that instance (ties: more views, then the smaller
    first detection id; never whether the map kept it); ``duplicate``, such a candidate with
    fewer (a fragment of an object another candidate holds); ``other class``, more than half on
    one true instance of another class; ``look-alike``, no true instance holds more than half (a
    tree, a bollard, a mix). real: truth is object, what the test should keep."""
    instance = pd.Series(detection_instances(drive, detections), index=detections["detection"].to_numpy())
    objects = drive.truth_objects()
    class_of = objects[objects["label"] != labels.BACKGROUND].groupby("instance")["label"].first()
    tested = rejected[rejected["n_visible"] >= 0]
    rows = []
    for table, kept in ((own[own["n_detections"] > 0], True), (tested, False)):
        for _, c in table.iterrows():
            seen = instance.reindex(list(c["detections"])).to_numpy()
            if np.isnan(seen.astype(np.float64)).any():
                raise artifacts.ArtifactError("map", "detections", f"detections of {drive.meta.sequence}'s detection "
                                              "table", f"ids {list(c['detections'])[:5]} not all among them")
            seen = seen.astype(np.int64)
            counts = np.bincount(seen[seen > 0]) if (seen > 0).any() else np.zeros(1, np.int64)
            top = int(counts.argmax())
            held = top > 0 and counts[top] > 0.5 * len(seen)
            rows.append({"sequence": drive.meta.sequence, "class": labels.class_name(int(c["class"])), "kept": kept,
                         "detected": int(c["n_views"]), "visible": int(c["n_visible"]),
                         "instance": top if held else 0, "hits": int(counts[top]) if held else 0,
                         "first": int(min(c["detections"])), "same_class": int(class_of.get(top, -1)) == int(c["class"])})
    out = pd.DataFrame(rows, columns=["sequence", "class", "kept", "detected", "visible", "instance", "hits", "first",
                                      "same_class"])
    truth = np.where(out["instance"] == 0, "look-alike", np.where(out["same_class"], "object", "other class"))
    ranked = out.assign(order=np.arange(len(out))).sort_values(["hits", "detected", "first"],
                                                               ascending=[False, False, True], kind="stable")
    first = ranked[truth[ranked["order"]] == "object"].drop_duplicates("instance")["order"]
    truth = np.where((truth == "object") & ~np.isin(np.arange(len(out)), first), "duplicate", truth)
    out = out.assign(truth=truth, real=truth == "object")
    return out[["sequence", "class", "kept", "detected", "visible", "truth", "real"]]


def roc_job(sequences: list[str], drives: list[str], detections: list[str], maps: list[str], rejected: list[str],
            map_of: list[tuple[str, int]], scope: str, mapping: dict) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(summary, curves) of the look-alike tests over ``sequences`` (each with its drive and
    detections folder or file, in that order, and ``map_of`` its map's (city or sequence, index
    into ``maps`` and ``rejected``)); every table is loaded with the identity it must have, so a
    file of another sequence or city is an error. ``mapping``: the config's section (its
    thresholds are the configured ones)."""
    lengths = {len(sequences), len(drives), len(detections), len(map_of)}
    if len(lengths) != 1:
        raise ValueError(f"look-alike ROC: {len(sequences)} sequences, {len(drives)} drives, {len(detections)} "
                         f"detection tables and {len(map_of)} map positions (expected one of each per sequence)")
    parts = []
    for seq, drive_dir, det_path, (name, k) in zip(sequences, drives, detections, map_of):
        drive = RawDrive.open(Path(drive_dir))
        if scope == "city":  # the city's map holds every sequence's own elements
            own = artifacts.CITY_MAP.load(maps[k], city=name)
            out = artifacts.CITY_REJECTED.load(rejected[k], city=name)
            own, out = own[own["sequence"] == seq], out[out["sequence"] == seq]
        else:
            own = artifacts.MAP.load(maps[k], sequence=seq)
            out = artifacts.REJECTED.load(rejected[k], sequence=seq)
        parts.append(look_alike_candidates(drive, artifacts.DETECTIONS.load(det_path, sequence=seq), own, out))
    scored = lookalike.candidate_scores(pd.concat(parts, ignore_index=True), mapping["look_alike_rate"],
                                        mapping["look_alike_min_visible"], mapping["min_detection_rate"])
    curves, summary = lookalike.roc_tables(scored, {"rate": 1.0 - mapping["min_detection_rate"],
                                                    "binomial": mapping["look_alike_alpha"],
                                                    "estimated": mapping["look_alike_alpha"]})
    return summary, curves
