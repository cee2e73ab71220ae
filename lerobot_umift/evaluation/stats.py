"""Small-sample statistics for success counts: how sure a k-of-n score is, and whether one policy beats another.

Ten episodes a scenario leave wide margins (4/10 is anything from 17 % to 69 %), so the report prints
an interval beside each overall rate and tests the paper's ordering instead of reading it off the
table. Pure functions of integer counts; exact where it matters (no normal approximation for the test).
"""

from __future__ import annotations

from math import comb, sqrt

Z_95 = 1.959963984540054  # two-sided 95 % quantile of the standard normal


def _check_counts(successes: int, episodes: int) -> None:
    if episodes < 1 or not 0 <= successes <= episodes:
        raise ValueError(f"need 0 <= successes <= episodes and episodes >= 1, got {successes}/{episodes}")


def wilson_interval(successes: int, episodes: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval (fractions) of a success rate; sensible at 0/n and n/n, unlike the normal one."""
    _check_counts(successes, episodes)
    p = successes / episodes
    denominator = 1.0 + z * z / episodes
    centre = (p + z * z / (2 * episodes)) / denominator
    half = z * sqrt(p * (1 - p) / episodes + z * z / (4 * episodes * episodes)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)


def fisher_one_sided(successes_a: int, episodes_a: int, successes_b: int, episodes_b: int) -> float:
    """One-sided Fisher exact p-value that policy A succeeds more often than B.

    The probability, given both policies' totals, of A scoring ``successes_a`` or more if the two
    were the same policy (hypergeometric tail). Small means A is really ahead.
    """
    _check_counts(successes_a, episodes_a)
    _check_counts(successes_b, episodes_b)
    total_successes, total = successes_a + successes_b, episodes_a + episodes_b
    tail = sum(
        comb(total_successes, k) * comb(total - total_successes, episodes_a - k)
        for k in range(successes_a, min(total_successes, episodes_a) + 1)
    )
    return tail / comb(total, episodes_a)
