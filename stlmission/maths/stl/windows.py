"""Vectorised sliding-window minimum and maximum (van Herk / Gil-Werman).

For a window of w samples the signal is cut into blocks of w; inside each block a
prefix minimum g and a suffix minimum h are taken with ``np.minimum.accumulate``. Any
window [t, t + w − 1] spans at most two consecutive blocks, so its minimum is
``min(h[t], g[t + w − 1])``: O(n) work, no Python loop over samples or windows.
"""

from __future__ import annotations

import numpy as np

from stlmission.kernel._types import FloatArray


def _window_reduce(x: FloatArray, width: int, ufunc: np.ufunc, pad: float) -> FloatArray:
    n = x.shape[0]
    out_len = n - width + 1
    if out_len <= 0:
        return np.empty(0, dtype=np.float64)
    if width == 1:
        return x.copy()
    blocks = -(-n // width)
    padded = np.full(blocks * width, pad, dtype=np.float64)
    padded[:n] = x
    shaped = padded.reshape(blocks, width)
    prefix = ufunc.accumulate(shaped, axis=1).reshape(-1)
    suffix = ufunc.accumulate(shaped[:, ::-1], axis=1)[:, ::-1].reshape(-1)
    result: FloatArray = ufunc(suffix[:out_len], prefix[width - 1 : width - 1 + out_len])
    return result


def sliding_min(x: FloatArray, lo: int, hi: int) -> FloatArray:
    """Return y with ``y[t] = min(x[t + lo], ..., x[t + hi])`` for ``t + hi < len(x)``.

    Parameters
    ----------
    x : ndarray (n,)
    lo, hi : int
        Window offsets in samples, ``0 <= lo <= hi``.
    """
    return _window_reduce(np.asarray(x, dtype=np.float64)[lo:], hi - lo + 1, np.minimum, np.inf)


def sliding_max(x: FloatArray, lo: int, hi: int) -> FloatArray:
    """Return y with ``y[t] = max(x[t + lo], ..., x[t + hi])`` for ``t + hi < len(x)``."""
    return _window_reduce(np.asarray(x, dtype=np.float64)[lo:], hi - lo + 1, np.maximum, -np.inf)
