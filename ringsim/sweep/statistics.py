"""Statistics over replicates (spec §8a): confidence intervals of means, paired comparisons of
two groups, rank correlation.

Every function takes plain sequences of numbers and returns JSON-ready dicts (``None`` where a
quantity is undefined, e.g. the interval of a single value), so the summaries can be stored as
strict JSON and printed as they are.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["describe", "paired", "spearman", "CONFIDENCE"]

#: Two-sided confidence level of every interval.
CONFIDENCE = 0.95


def _t(n):
    """Student-t quantile of the interval (``scipy.special.stdtrit``: the same value as
    ``scipy.stats.t.ppf`` without building a distribution object per call)."""
    from scipy.special import stdtrit

    return float(stdtrit(n - 1, 0.5 + CONFIDENCE / 2))


def _finite(values):
    arr = np.asarray(values, dtype=float)
    return arr[np.isfinite(arr)]


def describe(values):
    """``{"n", "mean", "median", "std", "ci95"}`` of the finite ``values``.

    ``ci95`` is the 95 % confidence interval of the mean (Student t, ``n >= 2``); every
    entry but ``n`` is None when there are no values.
    """
    x = _finite(values)
    n = int(x.size)
    if n == 0:
        return {"n": 0, "mean": None, "median": None, "std": None, "ci95": None}
    mean = float(x.mean())
    std = float(x.std(ddof=1)) if n > 1 else None
    ci = None
    if n > 1:
        half = _t(n) * std / math.sqrt(n)
        ci = [mean - half, mean + half]
    return {"n": n, "mean": mean, "median": float(np.median(x)), "std": std, "ci95": ci}


def paired(a, b):
    """Paired comparison of ``a`` and ``b`` (lower is better), over the pairs where both are
    finite.

    Returns
    -------
    dict
        ``n`` pairs, ``excluded`` pairs (a value missing), ``wins_a``, ``wins_b``, ``ties``,
        ``mean_difference`` (of ``a - b``) with its ``ci95`` (Student t), and
        ``wilcoxon_p``, the two-sided p-value of the Wilcoxon signed-rank test of the
        differences (scipy.stats.wilcoxon; 1.0 when every difference is zero, None with
        fewer than two pairs).
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ok = np.isfinite(a) & np.isfinite(b)
    d = a[ok] - b[ok]
    out = {"n": int(d.size), "excluded": int((~ok).sum()), "wins_a": int((d < 0).sum()),
           "wins_b": int((d > 0).sum()), "ties": int((d == 0).sum())}
    desc = describe(d)
    out.update(mean_difference=desc["mean"], ci95=desc["ci95"], wilcoxon_p=None)
    if d.size >= 2:
        if not np.any(d != 0):
            out["wilcoxon_p"] = 1.0
        else:
            from scipy.stats import wilcoxon

            out["wilcoxon_p"] = float(wilcoxon(d).pvalue)
    return out


def spearman(x, y):
    """Spearman's rank correlation of ``x`` and ``y`` over the pairs where both are finite.

    Returns
    -------
    dict
        ``n``, ``rho`` and the two-sided ``p`` value (scipy.stats.spearmanr); None with
        fewer than three pairs or a constant series.
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    n = int(ok.sum())
    if n < 3 or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
        return {"n": n, "rho": None, "p": None}
    from scipy.stats import spearmanr

    r = spearmanr(x[ok], y[ok])
    return {"n": n, "rho": float(r.statistic), "p": float(r.pvalue)}
