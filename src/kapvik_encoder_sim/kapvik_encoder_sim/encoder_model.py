"""Load-side magnetic encoder model: what the controller can know of the joint positions.

Pure Python (no rclpy). One reading per call: the true joint positions plus Gaussian noise
(report sec. 7.1-7.2: sigma = 0.025 deg per reading), optionally truncated, quantised to
encoder counts, or lost (a dropout). Only positions: an encoder cannot know velocities.

Reproducible: the noise and the dropouts come from two numpy Generators spawned from one
SeedSequence, so a seed fixes the whole stream, and the noise of the readings that get
through does not depend on the dropout probability.

Truncation redraws the samples beyond truncate_sigma * sigma (a truncated normal, not a
clip, which would pile readings up at the bound). At 3 sigma the standard deviation of the
noise is 0.9866 sigma.

Typical use::

    model = EncoderModel(robot.encoder_noise_stddev, seed=1)
    reading = model.measure(true_positions)   # ndarray (rad) or None on a dropout
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from kapvik_description.arrays import all_finite

FloatArray = npt.NDArray[np.float64]

DEFAULT_TRUNCATE_SIGMA = 3.0
MIN_TRUNCATE_SIGMA = 0.5    # below this, redrawing until a sample falls inside gets slow
# Standard normal samples drawn per call to the Generator: the stream is the same whatever
# the batch (the Generator draws sample by sample), and a reading then costs a slice, not a
# draw of its own.
NOISE_BATCH = 4096


class EncoderModel:
    """Noisy position readings of the joints, seeded.

    noise_stddev: rad, standard deviation of the Gaussian noise of one reading (0: exact).
    seed: seeds the stream (None: fresh entropy, not reproducible).
    truncate_sigma: noise beyond this many sigma is redrawn; None keeps the full Gaussian.
    quantization: rad per encoder count; readings are rounded to whole counts (0: off).
    dropout_probability: chance in [0, 1) that a reading is lost (measure returns None).
    """

    def __init__(self, noise_stddev: float, *, seed: int | None,
                 truncate_sigma: float | None = DEFAULT_TRUNCATE_SIGMA,
                 quantization: float = 0.0, dropout_probability: float = 0.0) -> None:
        if not math.isfinite(noise_stddev) or noise_stddev < 0.0:
            raise ValueError(f'noise_stddev must be finite and >= 0 rad, got {noise_stddev}')
        if truncate_sigma is not None and not (math.isfinite(truncate_sigma)
                                               and truncate_sigma >= MIN_TRUNCATE_SIGMA):
            raise ValueError(f'truncate_sigma must be None or finite and >= '
                             f'{MIN_TRUNCATE_SIGMA}, got {truncate_sigma}')
        if not math.isfinite(quantization) or quantization < 0.0:
            raise ValueError(f'quantization must be finite and >= 0 rad per count, '
                             f'got {quantization}')
        if not (math.isfinite(dropout_probability) and 0.0 <= dropout_probability < 1.0):
            raise ValueError(f'dropout_probability must be in [0, 1), got {dropout_probability}')
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
            raise ValueError(f'seed must be a non-negative integer or None, got {seed!r}')
        self.noise_stddev = float(noise_stddev)
        self.truncate_sigma = None if truncate_sigma is None else float(truncate_sigma)
        self.quantization = float(quantization)
        self.dropout_probability = float(dropout_probability)
        self.seed = seed
        noise_seed, dropout_seed = np.random.SeedSequence(seed).spawn(2)
        self._noise = np.random.Generator(np.random.PCG64(noise_seed))
        self._dropout = np.random.Generator(np.random.PCG64(dropout_seed))
        self._batch: FloatArray = np.zeros(0)   # drawn from _noise, not yet used from _used
        self._used = 0
        self.readings = 0    # measure() calls that returned a reading
        self.dropouts = 0    # measure() calls that returned None

    def noise(self, count: int) -> FloatArray:
        """count samples of the reading noise (rad), truncated if configured."""
        samples = self._standard_normal(count)
        bound = self.truncate_sigma
        if bound is not None and max(map(abs, samples.tolist()), default=0.0) > bound:
            outside = np.abs(samples) > bound
            while outside.any():  # rare at 3 sigma: 0.27 % of the samples
                samples[outside] = self._standard_normal(int(outside.sum()))
                outside = np.abs(samples) > bound
        samples *= self.noise_stddev
        return samples

    def _standard_normal(self, count: int) -> FloatArray:
        """The next count samples of the noise stream (a copy: the caller may write it)."""
        start, end = self._used, self._used + count
        if end > self._batch.size:
            self._batch = np.concatenate((self._batch[start:], self._noise.standard_normal(
                max(NOISE_BATCH, count))))
            start, end = 0, count
        self._used = end
        return self._batch[start:end].copy()

    def measure(self, true_positions: npt.ArrayLike) -> FloatArray | None:
        """One reading (rad) of the true positions (rad), or None when it is lost."""
        truth = np.asarray(true_positions, dtype=float)
        if truth.ndim != 1 or truth.size == 0:
            raise ValueError(f'true positions must be a non-empty 1-D vector, '
                             f'got shape {truth.shape}')
        if not all_finite(truth):
            raise ValueError(f'true positions must be finite, got {truth.tolist()}')
        # Draw the noise before deciding on a dropout, so that the noise stream is the same
        # whatever the dropout probability.
        reading = truth + self.noise(truth.size)
        if self.dropout_probability > 0.0 and self._dropout.random() < self.dropout_probability:
            self.dropouts += 1
            return None
        if self.quantization > 0.0:
            reading = np.round(reading / self.quantization) * self.quantization
        self.readings += 1
        return reading
