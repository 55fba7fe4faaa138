"""Small conversions shared by the steps of target extraction."""

from __future__ import annotations

import numpy as np


def _vec(a: np.ndarray) -> tuple[float, float, float]:
    return (float(a[0]), float(a[1]), float(a[2]))


def _box_text(lo: tuple[float, ...], hi: tuple[float, ...]) -> str:
    return "[" + ", ".join(f"{a:.4g}..{b:.4g}" for a, b in zip(lo, hi)) + "]"
