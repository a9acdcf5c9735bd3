"""Array helpers shared by the description and every pure core (no ROS imports).

They live here because the description is the one package that all the cores depend on:
read-only arrays for values that are shared with their readers and must never be written,
and the finiteness check that every joint-vector input goes through.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def read_only_array(values: Any, dtype: Any = float) -> npt.NDArray[Any]:
    """A new array of values (float by default) that nobody can write to."""
    array = np.array(values, dtype=dtype)
    array.flags.writeable = False
    return array


def all_finite(vector: FloatArray) -> bool:
    """No NaN or inf in a float vector. A Python sum of the elements is the cheapest test
    (0.3 us for a few joints); only when it is not finite (a NaN, an inf, or an overflow
    of huge finite values) look element by element. Every joint-vector check uses this."""
    return math.isfinite(sum(vector.tolist())) or bool(np.isfinite(vector).all())
