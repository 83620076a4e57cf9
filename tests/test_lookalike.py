"""The look-alike test: the detector's rate on look-alikes estimated without the truth, the
binomial chance, and the ROC (xdmap.mapping.lookalike)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import binom

from xdmap.mapping import lookalike


def _candidates(rate=0.08, n_false=300, n_real=600, seed=0):
    rng = np.random.default_rng(seed)
    n = rng.integers(10, 80, n_false + n_real)
    p = np.concatenate([np.full(n_false, rate), rng.uniform(0.45, 1.0, n_real)])
    return rng.binomial(n, p), n, np.arange(n_false + n_real) >= n_false


def test_two_groups_of_equal_counts_give_their_rates():
    k = np.array([1] * 10 + [18] * 10)
    est = lookalike.estimate_rate(k, np.full(20, 20), components=2)
    assert est.rates == pytest.approx((0.05, 0.9), abs=1e-9)
    assert est.shares == pytest.approx((0.5, 0.5), abs=1e-9)
    assert est.rate == pytest.approx(0.05, abs=1e-9) and est.candidates == 20


@pytest.mark.parametrize("rate", [0.03, 0.08, 0.15])
def test_the_rate_is_recovered_from_a_mixture_with_spread_real_rates(rate):
    k, n, _ = _candidates(rate)
    est = lookalike.estimate_rate(k, n)
    assert est.rate == pytest.approx(rate, abs=0.012)
    assert est.shares[0] == pytest.approx(1 / 3, abs=0.05)


def test_one_binomial_for_the_real_objects_biases_the_estimate_more():
    k, n, _ = _candidates(0.08, seed=3)
    three, two = lookalike.estimate_rate(k, n, components=3), lookalike.estimate_rate(k, n, components=2)
    assert abs(three.rate - 0.08) < abs(two.rate - 0.08) + 1e-3


def test_candidates_seen_in_few_frames_are_left_out_of_the_fit():
    k, n, _ = _candidates(0.08)
    few_k, few_n = np.full(200, 3), np.full(200, 5)  # k / n = 0.6: would pull a component
    with_few = lookalike.estimate_rate(np.concatenate([k, few_k]), np.concatenate([n, few_n]), min_visible=10)
    assert with_few == lookalike.estimate_rate(k, n, min_visible=10)


def test_too_few_candidates_and_bad_counts_are_errors():
    with pytest.raises(ValueError, match="candidates seen in >= 10 frames"):
        lookalike.estimate_rate([1, 2, 3], [20, 20, 20])
    with pytest.raises(ValueError, match="negative"):
        lookalike.chance([-1], [3], 0.1)
    with pytest.raises(ValueError, match="rate in"):
        lookalike.chance([1], [3], 0.0)
    with pytest.raises(ValueError, match="2 detection counts and 1"):
        lookalike.chance([1, 2], [3], 0.1)


def test_the_estimate_is_deterministic_and_independent_of_the_candidates_order():
    k, n, _ = _candidates(0.1, seed=5)
    assert lookalike.estimate_rate(k, n) == lookalike.estimate_rate(k.copy(), n.copy())
    shuffled = np.random.default_rng(9).permutation(len(k))
    assert lookalike.estimate_rate(k[shuffled], n[shuffled]) == lookalike.estimate_rate(k, n)


def test_a_detector_without_look_alikes_gives_no_rate_to_test_at():
    rng = np.random.default_rng(4)
    n = rng.integers(10, 80, 300)
    k = rng.binomial(n, rng.uniform(0.3, 1.0, 300))  # real objects only, some seen in a third of the frames
    est = lookalike.estimate_rate(k, n)
    assert est.rate >= 0.2
    rate, why, _ = lookalike.test_rate(k, n, 0.05, 10, 0.2)
    assert rate == 0.05 and "no rare component" in why
    few_rate, few_why, _ = lookalike.test_rate(k[:3], n[:3], 0.05, 10, 0.2)
    assert few_rate == 0.05 and "candidates seen in >= 10 frames" in few_why
    with_fakes = lookalike.test_rate(np.r_[k, rng.binomial(30, 0.08, 100)], np.r_[n, np.full(100, 30)], 0.05, 10, 0.2)
    assert with_fakes[1] == "" and 0.06 <= with_fakes[0] <= 0.12  # real objects down to 0.3 pull it up a little


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 60), st.integers(10, 60)), min_size=6, max_size=60))
def test_the_mixture_is_a_distribution_of_rates_in_range(pairs):
    k = np.array([min(a, b) for a, b in pairs])
    n = np.array([b for _, b in pairs])
    est = lookalike.estimate_rate(k, n)
    assert list(est.rates) == sorted(est.rates) and est.rate in est.rates
    assert all(lookalike.RATE_FLOOR <= p <= 1 - lookalike.RATE_FLOOR for p in est.rates)
    assert sum(est.shares) == pytest.approx(1.0, abs=1e-9) and np.isfinite(est.log_likelihood)


def test_chance_is_the_binomial_tail():
    k, n = np.array([0, 1, 3, 5, 5]), np.array([5, 5, 5, 5, 3])
    got = lookalike.chance(k, n, 0.2)
    want = [1.0, 1 - 0.8**5, sum(binom.pmf(j, 5, 0.2) for j in (3, 4, 5)), 0.2**5, 0.2**5]  # n < k: n = k
    assert got == pytest.approx(want, rel=1e-12)


def test_roc_counts_what_each_threshold_keeps():
    score = np.array([0.001, 0.01, 0.01, 0.2, 0.5, 0.9])
    real = np.array([True, True, False, True, False, False])
    curve = lookalike.roc(score, real)
    assert curve["threshold"].tolist() == [0.001, 0.01, 0.2, 0.5, 0.9]
    assert curve["kept_real"].tolist() == [1, 2, 3, 3, 3]
    assert curve["kept_false"].tolist() == [0, 1, 1, 2, 3]
    assert curve["tpr"].iloc[1] == pytest.approx(2 / 3) and curve["fpr"].iloc[1] == pytest.approx(1 / 3)
    # (fpr, tpr): (0, 0), (0, 1/3), (1/3, 2/3), (1/3, 1), (2/3, 1), (1, 1)
    assert lookalike.auc(curve) == pytest.approx(1 / 3 * (1 / 3 + 2 / 3) / 2 + 2 / 3, abs=1e-12)


def test_a_perfect_and_a_useless_test_have_auc_one_and_a_half():
    real = np.array([True] * 5 + [False] * 5)
    assert lookalike.auc(lookalike.roc(np.r_[np.arange(5), 10 + np.arange(5)].astype(float), real)) == 1.0
    assert lookalike.auc(lookalike.roc(np.zeros(10), real)) == pytest.approx(0.5)


def test_the_estimated_test_separates_a_simulated_mixture():
    k, n, real = _candidates(0.08, seed=7)
    est = lookalike.estimate_rate(k, n)
    keep = lookalike.chance(k, n, est.rate) <= 0.01
    assert keep[real].mean() > 0.99 and keep[~real].mean() < 0.05


def _table(seed=0):
    k, n, real = _candidates(0.08, n_false=60, n_real=120, seed=seed)
    seq = np.where(np.arange(len(k)) % 2 == 0, "a", "b")
    return lookalike.pd.DataFrame({"sequence": seq, "detected": k, "visible": n, "real": real})


def test_candidate_scores_take_each_sequence_its_own_estimate():
    table = _table()
    scored = lookalike.candidate_scores(table, 0.05)
    for seq in ("a", "b"):
        rows = table[table["sequence"] == seq]
        rate = lookalike.estimate_rate(rows["detected"], rows["visible"]).rate
        assert (scored.loc[rows.index, "rate_estimated"] == rate).all()
        assert scored.loc[rows.index, "estimated"].to_numpy() == pytest.approx(
            lookalike.chance(rows["detected"], rows["visible"], rate))
    assert scored["rate"].to_numpy() == pytest.approx(1 - table["detected"] / table["visible"])
    assert scored["binomial"].to_numpy() == pytest.approx(lookalike.chance(table["detected"], table["visible"], 0.05))
    few = lookalike.candidate_scores(table.iloc[:8], 0.05)  # 4 a sequence: no estimate, the configured rate
    assert (few["rate_estimated"] == 0.05).all()


def test_roc_tables_report_the_configured_and_the_best_threshold():
    scored = lookalike.candidate_scores(_table(1), 0.05)
    curves, summary = lookalike.roc_tables(scored, {"rate": 0.8, "binomial": 0.01, "estimated": 0.01})
    assert summary["test"].tolist() == list(lookalike.TESTS) and set(curves["test"]) == set(lookalike.TESTS)
    real = scored["real"].to_numpy()
    for test, threshold in (("rate", 0.8), ("estimated", 0.01)):
        row = summary.set_index("test").loc[test]
        keep = scored[test].to_numpy() <= threshold
        assert (row["kept_real"], row["kept_negatives"]) == (int(keep[real].sum()), int(keep[~real].sum()))
        assert row["best_tpr"] - row["best_fpr"] >= row["tpr"] - row["fpr"] - 1e-12
    est = summary.set_index("test").loc["estimated"]
    assert est["auc"] > 0.97 and est["tpr"] > 0.95 and est["fpr"] < 0.1
    truth = scored.assign(truth=np.where(real, "object", np.where(np.arange(len(real)) % 3 == 0, "duplicate", "look-alike")))
    by_kind = lookalike.roc_tables(truth, {"rate": 0.8, "binomial": 0.01, "estimated": 0.01})[1].set_index("test")
    assert (by_kind["kept_duplicate"] + by_kind["kept_look_alike"] == by_kind["kept_negatives"]).all()
    empty = lookalike.roc_tables(scored.iloc[:0], {"rate": 0.8, "binomial": 0.01, "estimated": 0.01})[1]
    assert (empty["kept_real"] == 0).all() and empty["best_threshold"].isna().all()
