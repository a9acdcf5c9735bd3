"""The rover's attitude from its IMU, for the models of the controller and the planner.

Pure Python (no rclpy), SI and radians. The rover stands still, so its accelerometer reads
the specific force -g (kapvik_encoder_sim.imu_model): the mean of the last `window` readings
averages the noise down by sqrt(window), and attitude_from_specific_force levels it
(kapvik_description.attitude). A model built on an attitude is rebuilt only when the
estimate has turned by more than `threshold` from it (the angle between the two verticals):
the noise of the mean must not rebuild it at every reading, and on a level deck the
description's exact level model stays in use. The first change waits for FIRST_CHANGE_AFTER
readings (or the whole window, if shorter).

kapvik_dynamics.gravity_parameters has the node parameters of a node that takes gravity
from the IMU (the controller and the planner).
"""

from __future__ import annotations

from collections import deque
import math
from typing import Any

import numpy as np
import numpy.typing as npt

from kapvik_description.attitude import LEVEL, Attitude, attitude_from_specific_force

FloatArray = npt.NDArray[np.float64]

GRAVITY_SOURCES = ('imu', 'level')
DEFAULT_WINDOW = 100              # readings: 1 s of the plant's 100 Hz IMU
DEFAULT_THRESHOLD_DEG = 0.1       # deg
# readings before the first change of the model: the mean of 10 is 1/sqrt(10) as noisy as one
# reading, so that a level deck's first readings never turn the model away from level
FIRST_CHANGE_AFTER = 10


class AttitudeEstimator:
    """The attitude of the mean of the last `window` specific forces (m/s^2, (3,) each),
    and the attitude a model should use: `model`, changed by add() only past `threshold`.

    window: readings averaged (>= 1). threshold: rad (>= 0). model: the attitude the model
    starts with (the description's: level).
    """

    def __init__(self, window: int = DEFAULT_WINDOW,
                 threshold: float = math.radians(DEFAULT_THRESHOLD_DEG),
                 model: Attitude = LEVEL) -> None:
        if isinstance(window, bool) or not isinstance(window, int) or window < 1:
            raise ValueError(f'window must be an integer >= 1, got {window!r}')
        if not (math.isfinite(threshold) and threshold >= 0.0):
            raise ValueError(f'threshold must be a finite angle >= 0 rad, got {threshold!r}')
        self.window = window
        self.threshold = float(threshold)
        self.model = model
        self._readings: deque[FloatArray] = deque(maxlen=window)
        self.estimate: Attitude | None = None   # None until the first reading

    @property
    def readings(self) -> int:
        """How many readings the mean holds now (up to window)."""
        return len(self._readings)

    def add(self, specific_force: Any) -> Attitude | None:
        """Take one reading; the new model attitude when the estimate has turned past the
        threshold from the model's (it becomes the model's), else None. ValueError for a
        reading that is not 3 finite numbers, or all zero."""
        force = np.array(specific_force, dtype=np.float64)
        if force.shape != (3,) or not np.all(np.isfinite(force)) or not np.any(force != 0.0):
            raise ValueError(f'a specific force must be 3 finite numbers, not all 0, got '
                             f'{force.tolist()}')
        self._readings.append(force)
        self.estimate = attitude_from_specific_force(np.mean(np.array(self._readings), axis=0))
        if len(self._readings) < min(self.window, FIRST_CHANGE_AFTER) \
                or self.estimate.angle_to(self.model) <= self.threshold:
            return None
        self.model = self.estimate
        return self.model
