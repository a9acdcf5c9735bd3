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

from kapvik_description.attitude import LEVEL, Attitude, attitude_from_specific_force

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
    starts with (the description's: level). A reading costs a few float operations (a
    running sum, the cosine of the turn against the model's vertical): the controller takes
    one every control tick.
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
        self._cos_threshold = math.cos(self.threshold)
        self._readings: deque[tuple[float, float, float]] = deque(maxlen=window)
        self._sum = [0.0, 0.0, 0.0]
        self._added = 0              # readings since the sum was last added up afresh
        self.model = model

    @property
    def model(self) -> Attitude:
        return self._model

    @model.setter
    def model(self, attitude: Attitude) -> None:
        self._model = attitude
        self._model_up = tuple(float(value) for value in attitude.up)

    @property
    def readings(self) -> int:
        """How many readings the mean holds now (up to window)."""
        return len(self._readings)

    @property
    def estimate(self) -> Attitude | None:
        """The attitude of the mean of the readings (None before the first)."""
        if not self._readings:
            return None
        return attitude_from_specific_force(self._sum)

    def add(self, specific_force: Any) -> Attitude | None:
        """Take one reading; the new model attitude when the estimate has turned past the
        threshold from the model's (it becomes the model's), else None. ValueError for a
        reading that is not 3 finite numbers, or all zero."""
        try:
            x, y, z = (float(value) for value in specific_force)
        except (TypeError, ValueError):
            raise ValueError(f'a specific force must be 3 finite numbers, got '
                             f'{specific_force!r}') from None
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)) \
                or x == y == z == 0.0:
            raise ValueError(f'a specific force must be 3 finite numbers, not all 0, got '
                             f'{[x, y, z]}')
        readings = self._readings
        total = self._sum
        if len(readings) == self.window:
            old = readings[0]
            total[0] -= old[0]
            total[1] -= old[1]
            total[2] -= old[2]
        readings.append((x, y, z))
        total[0] += x
        total[1] += y
        total[2] += z
        self._added += 1
        if self._added >= self.window:   # add up afresh: no rounding drift over a long run
            self._sum = total = [math.fsum(axis) for axis in zip(*readings, strict=True)]
            self._added = 0
        if len(readings) < min(self.window, FIRST_CHANGE_AFTER):
            return None
        norm = math.sqrt(total[0] * total[0] + total[1] * total[1] + total[2] * total[2])
        up = self._model_up
        cosine = (total[0] * up[0] + total[1] * up[1] + total[2] * up[2]) / norm \
            if norm > 0.0 else -1.0
        if cosine >= self._cos_threshold:
            return None
        estimate = self.estimate
        assert estimate is not None
        self.model = estimate
        return estimate
