"""The geographic split: known assignments, per sequence; the leakage check over all sequences, empty splits."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from xdmap import artifacts
from xdmap.split import BUFFER, TEST, TRAIN, SplitError, TestArea, assign, check_split, frames_used, split_sequence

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
    assert check["cities"] == {"town": {TRAIN: len(table) - 51 - 100, TEST: 51, BUFFER: 100, "evaluated": 11}}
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
