"""The statistics of the comparisons (teleop_asp._stats) against SciPy on synthetic
samples: the paired Wilcoxon tests, Holm's adjustment, Clopper–Pearson intervals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from teleop_asp._stats import clopper_pearson, holm, wilcoxon_greater, wilcoxon_two_sided

stats = pytest.importorskip("scipy.stats")


@pytest.mark.parametrize("seed", range(6))
def test_the_wilcoxon_tests_match_scipy_without_ties(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(6, 25))
    x = rng.normal(size=n)
    y = x + rng.normal(0.3 * (seed - 2), 1.0, size=n)
    for alt, ours in (("greater", wilcoxon_greater(x, y)), ("two-sided", wilcoxon_two_sided(x, y))):
        ref = stats.wilcoxon(x, y, alternative=alt, method="exact").pvalue
        assert ours == pytest.approx(ref, rel=1e-12, abs=1e-15), alt


def test_the_wilcoxon_tests_match_scipy_with_ties() -> None:
    x = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0])
    y = x - np.array([0.5, -0.5, 1.0, 1.0, 2.0, -2.0, 3.0, 3.0, 0.5, 4.0, 0.0, 1.5])
    for alt, ours in (("greater", wilcoxon_greater(x, y)), ("two-sided", wilcoxon_two_sided(x, y))):
        ref = stats.wilcoxon(x, y, alternative=alt, method="asymptotic", correction=True,
                             zero_method="wilcox").pvalue  # fmt: skip
        assert ours == pytest.approx(ref, rel=1e-9), alt


def test_holm_matches_its_definition_and_keeps_nan() -> None:
    p = [0.01, 0.04, 0.03, 0.005, math.nan, 0.5]
    got = holm(p)
    # m = 5 tests: sorted 0.005, 0.01, 0.03, 0.04, 0.5 -> ×5, ×4, ×3, ×2, ×1, running max
    want = {3: 0.025, 0: 0.04, 2: 0.09, 1: 0.09, 5: 0.5}
    for i, v in want.items():
        assert got[i] == pytest.approx(v, rel=1e-15)
    assert math.isnan(got[4])
    assert holm([0.9, 0.8]) == [1.0, 1.0] and holm([]) == []


@pytest.mark.parametrize(("k", "n"), [(0, 20), (1, 20), (7, 20), (19, 20), (20, 20), (3, 7),
                                      (500, 1000), (1, 1)])  # fmt: skip
def test_clopper_pearson_matches_the_beta_quantiles(k: int, n: int) -> None:
    frac, lo, hi = clopper_pearson(k, n)
    assert frac == k / n
    ref_lo = 0.0 if k == 0 else stats.beta.ppf(0.025, k, n - k + 1)
    ref_hi = 1.0 if k == n else stats.beta.ppf(0.975, k + 1, n - k)
    assert lo == pytest.approx(ref_lo, abs=1e-12) and hi == pytest.approx(ref_hi, abs=1e-12)
    assert lo <= frac <= hi


def test_twenty_of_twenty_is_not_certainty_and_bad_counts_are_refused() -> None:
    assert clopper_pearson(20, 20)[1] == pytest.approx(0.8316, abs=1e-4)
    for k, n in ((3, 2), (-1, 5), (0, 0)):
        with pytest.raises(ValueError):
            clopper_pearson(k, n)
    with pytest.raises(ValueError):
        clopper_pearson(1, 2, level=1.0)
