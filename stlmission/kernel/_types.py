"""The package's shared type aliases, defined once and imported everywhere.

``FloatArray`` needs numpy at runtime (the artefact codec resolves type hints), which
every module that uses it imports anyway.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

#: A point or vector in the world frame (metres, m/s, m/s²): x, y, z.
Vec3 = tuple[float, float, float]
#: A numpy array of doubles (any shape; the docstring of its user says which).
FloatArray = NDArray[np.float64]

__all__ = ["FloatArray", "Vec3"]
