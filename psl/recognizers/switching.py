"""The prediction step shared by every switching filter: the Bayes filter,
the PSLH filter, and the controllers' gate."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt


def switching_prior(
    posterior: Sequence[float] | npt.NDArray[np.float64], switch_probability: float
) -> list[float]:
    """The skill's probability one event later, before its evidence, in a
    sticky switching model: stay with probability 1 - s, else move to one
    of the K - 1 other skills, uniformly. P(beta_t) = (1 - s) p_beta +
    s / (K - 1) (1 - p_beta), since the posterior sums to 1; [1.0] for K = 1.
    The prediction step of every switching filter here (the Bayes filter,
    the PSLH filter, and the controllers' gate).

    >>> [round(p, 6) for p in switching_prior([0.5, 0.5, 0.0], 0.1)]
    [0.475, 0.475, 0.05]
    """
    count = len(posterior)
    if count == 1:
        return [1.0]
    move = switch_probability / (count - 1)
    return [(1.0 - switch_probability) * p + move * (1.0 - p) for p in posterior]
