"""The geographic split: known assignments, per sequence; the leakage check over all sequences, empty splits."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from xdmap import artifacts
from xdmap.split import (BUFFER, REFUSE, REPORT, TEST, TRAIN, SplitError, TestArea, assign, check_split, enforce_object_leak,
                         exposures_of, frames_used, match_objects, object_leak, split_sequence, split_table)

SQUARE = TestArea("sq", "town", np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0]]))


def test_assign_known_positions():
    xy = np.array([[50.0, 50.0], [150.0, 50.0], [250.0, 50.0], [-30.0, -40.0], [-60.0, -80.0]])
    split, area = assign(xy, "town", [SQUARE], buffer_m=100.0)
    # inside; 50 m east; 150 m east; 50 m from the corner; 100 m from the corner (on the buffer edge)
    assert list(split) == [TEST, BUFFER, TRAIN, BUFFER, BUFFER]
    assert list(area) == ["sq", "sq", "", "sq", "sq"]
    assert np.allclose(SQUARE.distance(xy), [0, 50, 150, 50, 100])
    # a test area of another city does not touch this one
    assert list(assign(xy, "elsewhere", [SQUARE], 100.0)[0]) == [TRAIN] * 5


@settings(max_examples=50, deadline=None)
@given(st.floats(-300, 400), st.floats(-300, 400), st.floats(0, 150))
def test_distance_is_zero_inside_and_positive_outside(x, y, buffer_m):
    d = SQUARE.distance(np.array([[x, y]]))[0]
    inside = 0 < x < 100 and 0 < y < 100
    if inside:
        assert d == 0
    elif not (0 <= x <= 100 and 0 <= y <= 100):
        assert d == pytest.approx(np.hypot(max(-x, 0, x - 100), max(-y, 0, y - 100)))
    split = assign(np.array([[x, y]]), "town", [SQUARE], buffer_m)[0][0]
    assert split == (TEST if d == 0 else BUFFER if d <= buffer_m else TRAIN)


def _poses(xs):
    return pd.DataFrame({"frame": np.arange(len(xs)), "t": 0.1 * np.arange(len(xs)), "x": xs, "y": np.full(len(xs), 50.0)})


def test_split_of_a_sequence_and_evaluation_every_nth():
    table = split_sequence("a", "town", _poses(np.arange(-300.0, 400.0, 2.0)), [SQUARE], 100.0, eval_every=5)
    assert list(table.columns) == artifacts.SPLIT.names and (table["sequence"] == "a").all()
    test = table[table["split"] == TEST]
    assert len(test) == 51 and test["x"].between(0, 100).all()  # the boundary counts as test
    assert table.loc[table["evaluate"], "frame"].tolist() == test["frame"].iloc[::5].tolist()
    check = check_split({"a": table}, 100.0)
    assert check["cities"] == {"town": {TRAIN: len(table) - 51 - 100, TEST: 51, BUFFER: 100, "evaluated": 11,
                                        "min_train_test_m": 102.0}}  # x = 202 is the first train frame east
    assert check["sequences"] == ["a"] and check["min_distance_m"] == 100.0


def test_a_sequence_is_split_by_its_own_frames_alone():
    # the same frames split alone or beside another sequence of the city give the same rows
    alone = split_sequence("a", "town", _poses(np.arange(-300.0, 400.0, 2.0)), [SQUARE], 100.0, eval_every=5)
    other = split_sequence("b", "town", _poses(np.arange(40.0, 60.0, 1.0)), [SQUARE], 100.0, eval_every=5)
    assert check_split({"a": alone, "b": other}, 100.0)["cities"]["town"][TEST] == 51 + 20
    pd.testing.assert_frame_equal(alone, split_sequence("a", "town", _poses(np.arange(-300.0, 400.0, 2.0)), [SQUARE],
                                                        100.0, eval_every=5))


def test_frames_used_sample_the_training_frames_and_keep_every_evaluated_one():
    table = split_sequence("a", "town", _poses(np.arange(-300.0, 400.0, 2.0)), [SQUARE], 100.0, eval_every=5)
    train = table.loc[table["split"] == TRAIN, "frame"].tolist()
    evaluated = table.loc[table["evaluate"], "frame"].tolist()
    assert frames_used(table, 10.0, 10.0) == sorted(train + evaluated)
    assert frames_used(table, 10.0, 2.0) == sorted(train[::5] + evaluated)


def test_a_train_frame_near_a_test_frame_fails_the_split():
    table = split_sequence("a", "town", _poses(np.arange(-300.0, 400.0, 2.0)), [SQUARE], 100.0, eval_every=5)
    table.loc[table["x"] == 150.0, "split"] = TRAIN  # a mislabelled buffer frame, 50 m from test frame x = 100
    with pytest.raises(SplitError, match="1 train frame.*within 100.0 m of a test frame in city town.*a frame 225"):
        check_split({"a": table}, 100.0)


def test_a_leak_between_two_sequences_fails_the_split():
    test = split_sequence("a", "town", _poses(np.arange(20.0, 80.0, 2.0)), [SQUARE], 100.0, eval_every=5)
    train = split_sequence("b", "town", _poses(np.arange(300.0, 400.0, 2.0)), [SQUARE], 100.0, eval_every=5)
    train.loc[0, ["x", "y"]] = [120.0, 50.0]  # a train frame of b 42 m from a's test frames
    with pytest.raises(SplitError, match="b frame 0 is 42.0 m from a frame 29"):
        check_split({"a": test, "b": train}, 100.0)


@pytest.mark.parametrize("xs, missing", [(np.arange(300.0, 400.0, 2.0), "test"), (np.arange(0.0, 100.0, 2.0), "train")])
def test_an_empty_split_fails(xs, missing):
    table = split_sequence("a", "town", _poses(xs), [SQUARE], 100.0, eval_every=5)
    with pytest.raises(SplitError, match=f"no {missing} frames"):
        check_split({"a": table}, 100.0)


def test_without_test_areas_every_frame_trains_and_the_check_passes():
    table = split_sequence("a", "town", _poses(np.arange(0.0, 100.0, 2.0)), [], 100.0, eval_every=5)
    assert (table["split"] == TRAIN).all() and not table["evaluate"].any()
    check = check_split({"a": table}, 100.0, test_areas=False)
    assert check["cities"]["town"][TRAIN] == 50 and check["cities"]["town"]["min_train_test_m"] is None
    with pytest.raises(SplitError, match="no test frames"):  # areas given but missed: still an error
        check_split({"a": table}, 100.0)
    nothing = table.assign(split=TEST)
    with pytest.raises(SplitError, match="no train frames"):
        check_split({"a": nothing}, 100.0, test_areas=False)


def _map(xy, cls):
    rows = []
    for k, ((x, y), c) in enumerate(zip(xy, cls)):
        row = {col: np.nan for col in artifacts.MAP.names}
        row.update(element=k, **{"class": c}, shape="cylinder", x=x, y=y, z=0.0, radius=0.1, height=4.0, tilt_x=0.0,
                   tilt_y=0.0, facing="", detections=[], **{n: 0 for n in ("n_detections", "n_views", "n_visible",
                                                                             "n_points", "n_rays")})
        rows.append(row)
    return artifacts.MAP.conform(pd.DataFrame(rows, columns=artifacts.MAP.names))


def _leak_case():
    """Sequence a drives x = -300..398 along y = 50 through the square test area (x 0..100)."""
    table = split_sequence("a", "town", _poses(np.arange(-300.0, 400.0, 2.0)), [SQUARE], 100.0, eval_every=5)
    origins = {"a": table[["x", "y"]].to_numpy()}
    # objects 60 m east of the area: 60 m from the last test frame (x = 100), 42 m from the first
    # train frame (x = 202); a second sequence's element of the same pole 0.4 m away; a sign beside it
    maps = {"a": _map([(160.0, 50.0), (160.0, 52.0), (-250.0, 50.0)], [1, 3, 1]),
            "b": _map([(160.3, 50.2)], [1])}
    other = split_sequence("b", "town", _poses(np.arange(300.0, 400.0, 2.0)), [SQUARE], 100.0, eval_every=5)
    return {"a": table, "b": other}, {**origins, "b": other[["x", "y"]].to_numpy()}, maps


def test_objects_within_tau_of_training_and_evaluated_frames_are_the_leak():
    splits, origins, maps = _leak_case()
    assert [list(v) for v in match_objects(maps, 1.0).values()] == [[0, 1, 2], [0]]  # b's element is a's pole
    leak = object_leak(splits, origins, maps, [(30.0, 10.0), (70.0, 10.0), (70.0, 0.5)], 10.0, 1.0)
    by = {(r.range_m, r.rate_hz): r for r in leak.itertuples()}
    # tau 30: the pole and the sign are 60 m from the nearest evaluated frame (x = 100); x = -250 is 250 m off
    assert by[(30.0, 10.0)].objects_leaked == 0
    # tau 70: the evaluated frame at x = 100 has both within 60 m, and so has the first train frame (x = 202, 42 m)
    r = by[(70.0, 10.0)]
    assert r.objects_leaked == 2 and r.objects_evaluated == 2 and r.leaked_pct == 100.0
    assert r.example.startswith("a frame 251 at 42.0 m and a frame")
    # at 0.5 Hz a model sees every 20th train frame; x = 202 is still one of them
    assert by[(70.0, 0.5)].train_frames_used < by[(70.0, 10.0)].train_frames_used
    assert exposures_of(["xdmap_r70_f10_mc", "b1_r70_f10_nomc", "xdmap_r30_f10_mc"]) == [(30.0, 10.0), (70.0, 10.0)]


def test_an_object_leak_is_reported_or_refused(caplog):
    splits, origins, maps = _leak_case()
    leak = object_leak(splits, origins, maps, [(70.0, 10.0)], 10.0, 1.0)
    enforce_object_leak(leak, REPORT)
    assert "2 of 2 objects of evaluated test frames are within tau of a training frame too" in caplog.text
    with pytest.raises(SplitError, match="city town, tau 70 m, training at 10 Hz: 2 of 2 objects.*object_leak is refuse"):
        enforce_object_leak(leak, REFUSE)
    table = split_table(check_split(splits, 100.0), leak)
    assert table.loc[0, "min_train_test_m"] == 102.0 and table.loc[0, "objects_leaked"] == 2



def test_the_leak_inputs_must_cover_the_same_sequences_and_frames():
    from xdmap.split import object_leak_of
    splits, _, maps = _leak_case()
    poses = {s: t[["frame", "t", "x", "y"]].assign(z=0.0, qx=0.0, qy=0.0, qz=0.0, qw=1.0) for s, t in splits.items()}
    rigs = {s: np.eye(4) for s in splits}
    leak = object_leak_of(splits, poses, maps, rigs, ["xdmap_r70_f10_mc"], 10.0, 1.0)
    assert leak["objects_leaked"].tolist() == [2]
    with pytest.raises(SplitError, match=r"maps of sequences \['a'\], splits of \['a', 'b'\]"):
        object_leak_of(splits, poses, {"a": maps["a"]}, rigs, ["xdmap_r70_f10_mc"], 10.0, 1.0)
    with pytest.raises(SplitError, match="b: the poses' frames are not the split's"):
        object_leak_of(splits, {**poses, "b": poses["b"].iloc[1:]}, maps, rigs, ["xdmap_r70_f10_mc"], 10.0, 1.0)
