"""Grasp-set metrics that several components report (one definition each)."""

from __future__ import annotations

import numpy as np

__all__ = ["joint_diversity"]


def joint_diversity(values: np.ndarray, ddof: int = 1) -> float:
    """D(R,O) diversity: the mean over columns of the standard deviation over rows.

    Parameters
    ----------
    values : ndarray
        (N, J) joint values (radians) of a set of grasps (or any per-grasp features).
    ddof : int
        1 (unbiased, D(R,O)) or 0 (DexGrasp Anything's per-object figure).

    Returns
    -------
    float
        NaN when there are not more than ``ddof`` rows.
    """
    x = np.asarray(values, dtype=np.float64)
    if x.ndim != 2 or len(x) <= ddof:
        return float("nan")
    return float(np.std(x, axis=0, ddof=ddof).mean())
