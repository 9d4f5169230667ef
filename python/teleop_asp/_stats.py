"""Student's t quantiles, without SciPy: the 95 % interval of a mean over a few seeds.

The interval of the mean of ``n`` values is ``mean ± t(0.975, n − 1) · s / √n``; for 20
seeds ``t = 2.093``, not the normal 1.96. :func:`t_ppf` solves the t distribution's CDF,
exact in closed form for an integer number of degrees of freedom (Abramowitz & Stegun
26.7.3–26.7.4), by Newton's method in a bracket; beyond :data:`_SERIES_MAX_DF` degrees of
freedom it uses the Cornish–Fisher expansion about the normal quantile (A&S 26.7.5),
whose error there is far below 1e-12.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache
from statistics import NormalDist

__all__ = [
    "clopper_pearson",
    "holm",
    "mean_interval",
    "t_cdf",
    "t_ppf",
    "wilcoxon_greater",
    "wilcoxon_two_sided",
]

# The closed-form CDF sums df/2 terms; past this the expansion is exact to rounding.
_SERIES_MAX_DF = 1000


def _check_df(df: int) -> None:
    if isinstance(df, bool) or not isinstance(df, int) or df < 1:
        raise ValueError(f"degrees of freedom must be an integer >= 1, got {df!r}")


def _a(t: float, df: int) -> float:
    """``A(t | df) = P(|T| <= |t|)``, A&S 26.7.3 (odd df) and 26.7.4 (even df)."""
    theta = math.atan2(abs(t), math.sqrt(df))
    s, c = math.sin(theta), math.cos(theta)
    c2 = c * c
    if df % 2 == 1:
        if df == 1:
            return 2.0 * theta / math.pi
        term, total = c, c  # c · (1 + 2/3 c² + (2·4)/(3·5) c⁴ + ...), df − 2 powers of c
        for k in range(1, (df - 3) // 2 + 1):
            term *= c2 * (2 * k) / (2 * k + 1)
            total += term
        return 2.0 / math.pi * (theta + s * total)
    term, total = 1.0, 1.0  # 1 + 1/2 c² + (1·3)/(2·4) c⁴ + ..., up to c^(df − 2)
    for k in range(1, (df - 2) // 2 + 1):
        term *= c2 * (2 * k - 1) / (2 * k)
        total += term
    return s * total


def t_cdf(t: float, df: int) -> float:
    """The CDF of Student's t distribution with ``df`` degrees of freedom.

    Parameters
    ----------
    t : float
    df : int
        Degrees of freedom, >= 1.

    Returns
    -------
    float
        ``P(T <= t)``.
    """
    _check_df(df)
    a = _a(t, df)
    return 0.5 + 0.5 * a if t >= 0 else 0.5 - 0.5 * a


def _pdf(t: float, df: int) -> float:
    log_norm = math.lgamma((df + 1) / 2) - math.lgamma(df / 2) - 0.5 * math.log(df * math.pi)
    return math.exp(log_norm - (df + 1) / 2 * math.log1p(t * t / df))


def _cornish_fisher(p: float, df: int) -> float:
    x = NormalDist().inv_cdf(p)
    x2 = x * x
    g1 = (x2 + 1) * x / 4
    g2 = ((5 * x2 + 16) * x2 + 3) * x / 96
    g3 = (((3 * x2 + 19) * x2 + 17) * x2 - 15) * x / 384
    g4 = ((((79 * x2 + 776) * x2 + 1482) * x2 - 1920) * x2 - 945) * x / 92160
    return x + g1 / df + g2 / df**2 + g3 / df**3 + g4 / df**4


@lru_cache(maxsize=256)
def t_ppf(p: float, df: int) -> float:
    """The ``p`` quantile of Student's t distribution with ``df`` degrees of freedom.

    Parameters
    ----------
    p : float
        Probability, in (0, 1).
    df : int
        Degrees of freedom, an integer >= 1.

    Returns
    -------
    float
        ``t`` with ``P(T <= t) = p``; ``t_ppf(0.975, 19) = 2.0930...``.

    Raises
    ------
    ValueError
        If ``p`` is not in (0, 1) or ``df`` is not an integer >= 1.
    """
    _check_df(df)
    if not 0.0 < p < 1.0:
        raise ValueError(f"p must lie in (0, 1), got {p!r}")
    if p < 0.5:
        return -t_ppf(1.0 - p, df)
    if p == 0.5:
        return 0.0
    if df > _SERIES_MAX_DF:
        return _cornish_fisher(p, df)
    target = 2.0 * p - 1.0  # A(t) = P(|T| <= t)
    lo, hi = 0.0, 1.0
    while _a(hi, df) < target:  # bracket: A rises from 0 to 1
        lo, hi = hi, 2.0 * hi
    t = min(max(_cornish_fisher(p, df), lo), hi)
    for _ in range(100):
        f = _a(t, df) - target
        if f > 0.0:
            hi = t
        else:
            lo = t
        step = f / (2.0 * _pdf(t, df))  # dA/dt = 2 pdf(t)
        nxt = t - step
        if not lo < nxt < hi:  # Newton left the bracket: bisect
            nxt = 0.5 * (lo + hi)
        if abs(nxt - t) <= 1e-15 * max(1.0, abs(t)):
            return nxt
        t = nxt
    return t


def wilcoxon_greater(x: Sequence[float], y: Sequence[float]) -> float:
    """One-sided p-value of the paired Wilcoxon signed-rank test that ``x`` tends to exceed
    ``y`` (H1: the differences ``x − y`` lean positive).

    Pairs with a zero difference are dropped (Wilcoxon's rule); an infinite value ranks
    above every finite one, and a pair of two equal infinities is a zero difference. Without
    ties among ``|x − y|`` the null distribution of ``W+`` is exact (counted over the
    ``2^n`` sign patterns by dynamic programming); with ties, midranks and the normal
    approximation with the tie correction and a continuity correction.

    Parameters
    ----------
    x, y : sequence of float, length n
        Paired values (``x[i]`` and ``y[i]`` on the same seed).

    Returns
    -------
    float
        ``P(W+ >= observed)`` under the null; 1.0 when every pair ties.
    """
    if len(x) != len(y):
        raise ValueError(f"paired samples of lengths {len(x)} and {len(y)}")
    d: list[float] = []
    for a, b in zip(x, y, strict=True):
        if math.isnan(a) or math.isnan(b):
            raise ValueError("a NaN in a paired sample")
        if a == b:
            continue
        if math.isinf(a) or math.isinf(b):
            d.append(math.inf if a > b else -math.inf)
        else:
            d.append(a - b)
    n = len(d)
    if n == 0:
        return 1.0
    order = sorted(range(n), key=lambda i: abs(d[i]))
    ranks = [0.0] * n
    i = 0
    ties = False
    tie_term = 0.0
    while i < n:
        j = i
        while j + 1 < n and abs(d[order[j + 1]]) == abs(d[order[i]]):
            j += 1
        mid = (i + j) / 2 + 1
        for k in range(i, j + 1):
            ranks[order[k]] = mid
        t = j - i + 1
        if t > 1:
            ties = True
            tie_term += t**3 - t
        i = j + 1
    w = sum(r for r, v in zip(ranks, d, strict=True) if v > 0)
    if not ties:
        # counts[s]: sign patterns of ranks 1..n whose positive ranks sum to s
        top = n * (n + 1) // 2
        counts = [0] * (top + 1)
        counts[0] = 1
        for r in range(1, n + 1):
            for s in range(top, r - 1, -1):
                counts[s] += counts[s - r]
        return float(sum(counts[int(w) :])) / float(2**n)
    mean = n * (n + 1) / 4
    var = n * (n + 1) * (2 * n + 1) / 24 - tie_term / 48
    if var <= 0:
        return 1.0
    z = (w - mean - 0.5) / math.sqrt(var)
    return float(1.0 - NormalDist().cdf(z))


def mean_interval(x: Sequence[float]) -> tuple[float, float, float]:
    """Mean and the 95 % interval of the mean, ``mean ± t(0.975, n − 1) · s/√n`` (2.093
    standard errors for 20 values); NaN values are left out; all NaN gives NaN, one value
    an interval of zero width.

    Parameters
    ----------
    x : sequence of float, length n
        The values (one per seed, say); NaN are left out.

    Returns
    -------
    tuple of float
        ``(mean, low, high)``.
    """
    import numpy as np

    a = np.asarray([v for v in x if not math.isnan(v)], dtype=np.float64)
    if a.size == 0:
        return math.nan, math.nan, math.nan
    m = float(a.mean())
    if a.size == 1:
        return m, m, m
    half = t_ppf(0.975, a.size - 1) * float(a.std(ddof=1)) / math.sqrt(a.size)
    return m, m - half, m + half


def wilcoxon_two_sided(x: Sequence[float], y: Sequence[float]) -> float:
    """Two-sided p-value of the paired Wilcoxon signed-rank test (H1: the differences
    ``x − y`` are not centred on zero): twice the smaller one-sided p-value of
    :func:`wilcoxon_greater`, at most 1.

    Parameters
    ----------
    x, y : sequence of float, length n
        Paired values.

    Returns
    -------
    float
    """
    return min(1.0, 2.0 * min(wilcoxon_greater(x, y), wilcoxon_greater(y, x)))


def holm(p: Sequence[float]) -> list[float]:
    """Holm's step-down adjustment of a family of p-values: the ``i``-th smallest is
    multiplied by ``m − i`` (``i`` from 0), made non-decreasing in that order and capped
    at 1. Rejecting where the adjusted value is below ``α`` holds the family-wise error
    rate at ``α`` under any dependence. NaN (a test that could not be made) stays NaN and
    does not count in ``m``.

    Parameters
    ----------
    p : sequence of float, length m
        The p-values, in any order.

    Returns
    -------
    list of float, length m
        The adjusted p-values, in the order given.
    """
    idx = sorted((i for i, v in enumerate(p) if not math.isnan(v)), key=lambda i: p[i])
    out = [math.nan] * len(p)
    running = 0.0
    for rank, i in enumerate(idx):
        running = max(running, min(1.0, (len(idx) - rank) * p[i]))
        out[i] = running
    return out


def _binom_tail(k: int, n: int, p: float) -> float:
    """``P(X >= k)`` for ``X ~ Binomial(n, p)``, summed in log space."""
    if k <= 0:
        return 1.0
    if p <= 0.0:
        return 0.0
    if p >= 1.0:
        return 1.0
    lp, lq = math.log(p), math.log1p(-p)
    logs = [math.lgamma(n + 1) - math.lgamma(j + 1) - math.lgamma(n - j + 1) + j * lp
            + (n - j) * lq for j in range(k, n + 1)]  # fmt: skip
    top = max(logs)
    return min(1.0, math.exp(top) * sum(math.exp(v - top) for v in logs))


def _solve_p(f: object, target: float) -> float:
    """The ``p`` in [0, 1] where the increasing ``f(p)`` reaches ``target``, by bisection
    to rounding."""
    lo, hi = 0.0, 1.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if f(mid) < target:  # type: ignore[operator]
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-15:
            break
    return 0.5 * (lo + hi)


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float, float]:
    """A fraction ``k/n`` and its Clopper–Pearson (exact binomial) interval: the ``p`` at
    which ``P(X >= k) = α/2`` and the one at which ``P(X <= k) = α/2``, ``α = 1 − level``
    (0 and 1 at the ends: 20 of 20 stable gives [0.832, 1]).

    Parameters
    ----------
    k : int
        Successes, ``0 <= k <= n``.
    n : int
        Trials, ``n >= 1``.
    level : float, optional
        Coverage, in (0, 1).

    Returns
    -------
    tuple of float
        ``(k / n, low, high)``.

    Raises
    ------
    ValueError
        For counts or a level out of range.
    """
    if isinstance(k, bool) or isinstance(n, bool) or not 0 <= int(k) <= int(n) or n < 1:
        raise ValueError(f"need 0 <= k <= n and n >= 1, got k = {k!r}, n = {n!r}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"the level must be in (0, 1), got {level!r}")
    k, n = int(k), int(n)
    a = 0.5 * (1.0 - level)
    lo = 0.0 if k == 0 else _solve_p(lambda p: _binom_tail(k, n, p), a)
    # P(X <= k) = 1 − P(X >= k + 1) decreases in p: solve P(X >= k + 1) = 1 − α/2
    hi = 1.0 if k == n else _solve_p(lambda p: _binom_tail(k + 1, n, p), 1.0 - a)
    return k / n, lo, hi
