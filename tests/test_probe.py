"""The recipe probe (xdmap.learn.probe) scores held-out *training* frames only, and refuses a
setting the config does not have."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from xdmap.learn.probe import holdout_split, set_key


def test_the_holdout_scores_every_nth_labelled_training_frame_and_no_test_frame():
    split = pd.DataFrame({"frame": np.arange(12), "split": ["train"] * 5 + ["buffer", "test", "test"] + ["train"] * 4,
                          "evaluate": [False] * 6 + [True, False] + [False] * 4})
    out = holdout_split(split, labelled_frames=np.array([0, 1, 2, 3, 4, 6, 8, 9, 10]), every=2)
    assert out["frame"][out["evaluate"]].tolist() == [0, 2, 4, 9]  # train and labelled: 0 1 2 3 4 8 9 10
    assert not out.loc[out["split"] != "train", "evaluate"].any()
    assert split["evaluate"].tolist()[6]  # the input is not changed


def test_set_key_edits_a_copy_and_refuses_a_typo():
    section = {"steps": 300, "model": {"pixel_ce_weight": 2.0}}
    edited = set_key(section, "model.pixel_ce_weight", 0)
    assert edited["model"]["pixel_ce_weight"] == 0 and section["model"]["pixel_ce_weight"] == 2.0
    with pytest.raises(KeyError, match="no key 'pixel_ce_wieght'"):
        set_key(section, "model.pixel_ce_wieght", 0)
    with pytest.raises(KeyError, match="'steps' is not a section"):
        set_key(section, "steps.x", 1)
