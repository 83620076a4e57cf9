"""Variant names are readable, parseable, and the matrix is the paper's."""

import pytest

from xdmap.variants import Variant, paper_matrix, sampled_frames


def test_names_round_trip():
    for v in paper_matrix():
        assert Variant.parse(v.name) == v
    assert Variant.parse("xdmap_r50_f0p5_mc") == Variant("xdmap", 50, 0.5, True)
    assert Variant("b2", 50, 10.0, False).name == "b2_r50_f10_nomc"


@pytest.mark.parametrize("bad", ["xdmap_r50_f10", "b3_r50_f10_mc", "xdmap_r5.0_f10_mc", "XDMAP_r50_f10_mc"])
def test_bad_names_are_refused_with_the_expected_form(bad):
    with pytest.raises(ValueError, match="expected .*xdmap_r50_f10_mc"):
        Variant.parse(bad)


def test_the_matrix_and_the_sampling():
    names = {v.name for v in paper_matrix()}
    assert len(names) == 12
    assert {"b1_r50_f10_mc", "b2_r50_f10_nomc", "xdmap_r30_f10_nomc", "xdmap_r70_f10_mc", "xdmap_r50_f2_mc",
            "xdmap_r50_f0p5_mc"} <= names
    assert sampled_frames(range(100), 10.0, 2.0) == list(range(0, 100, 5))
    assert sampled_frames([3, 1, 2], 10.0, 10.0) == [1, 2, 3]
    assert len(sampled_frames(range(100), 10.0, 0.5)) == 5


@pytest.mark.parametrize("name", ["xdmap_r50_f0_mc", "xdmap_r0_f10_mc", "b1_r50_f0p0_nomc"])
def test_a_zero_range_or_rate_is_refused_by_name(name):
    with pytest.raises(ValueError, match=f"variant '{name}': .*expected both > 0"):
        Variant.parse(name)
