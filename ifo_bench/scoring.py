"""The normalized score of the paper's figures: random = 0, expert = 1.

The anchors are the frozen reference returns of each task (:mod:`ifo_bench.references`:
checksummed, verified at every load).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ifo_bench.references import reference_returns


def normalized_score(env_id: str, returns: float | ArrayLike) -> float | np.ndarray:
    """``(R - R_random) / (R_expert - R_random)``: random = 0, expert = 1, not clipped.

    Args:
        env_id: an ifo-bench id (pixel ids score against their task's references).
        returns: one episode return, or an array of them.

    Returns:
        A float for one return, else an array of the same shape.

    Raises:
        ValueError: an unknown id, no returns, or a non-finite return.
        LookupError: no reference recorded for the task.
    """
    values = np.asarray(returns, dtype=np.float64)
    if values.size == 0:
        raise ValueError(f"normalized_score({env_id!r}, ...) got no returns; pass at least one")
    if not np.isfinite(values).all():
        raise ValueError(f"normalized_score({env_id!r}, ...) got a non-finite return: {values.tolist()}")
    random, expert = reference_returns(env_id)
    scores = (values - random) / (expert - random)
    return float(scores) if scores.ndim == 0 else scores
