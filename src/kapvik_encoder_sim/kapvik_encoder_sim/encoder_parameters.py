"""The parameters of encoder_node: the one table its declarations, docs and params file
come from (kapvik_common.parameters). No rclpy here, so the table loads without ROS.
All are read-only: the noise model is built once."""

from __future__ import annotations

from dataclasses import dataclass
import math

from kapvik_common.parameters import FromDescription, NodeParameters, ParameterSpec
from kapvik_common.realtime import MODES, REALTIME_PARAMETERS, REALTIME_TRIGGERS, RealtimeValues
from kapvik_encoder_sim.encoder_model import DEFAULT_TRUNCATE_SIGMA

ENCODER_PARAMETERS = NodeParameters('encoder_node', 'kapvik_encoder_sim', (
    ParameterSpec('mode', 'string', 'lockstep', "'lockstep': one reading per true state; "
                  "'realtime': on the wall clock, see `realtime_trigger`", choices=MODES),
    ParameterSpec('realtime_trigger', 'string', 'arrival',
                  "realtime: 'arrival': one reading per true state as it arrives, in phase "
                  "with the plant; 'timer': a timer at `rate` samples the latest",
                  choices=REALTIME_TRIGGERS),
    ParameterSpec('seed', 'integer', 0, 'seed of the noise and dropout streams (a run with '
                  'the same seed reads the same noise)', (0, 2 ** 31 - 1)),
    ParameterSpec('noise_stddev_deg', 'double',
                  FromDescription(lambda robot: math.degrees(robot.encoder_noise_stddev),
                                  '`encoder.position_noise_stddev_deg`'),
                  'standard deviation of the Gaussian noise of one reading (deg)', (0.0, 1.0)),
    ParameterSpec('truncate_sigma', 'double', DEFAULT_TRUNCATE_SIGMA,
                  'noise beyond this many sigma is redrawn; 0 keeps the full Gaussian, else '
                  'at least 0.5', (0.0, 10.0)),
    ParameterSpec('quantization_deg', 'double', 0.0,
                  'encoder resolution (deg per count); 0: off', (0.0, 1.0)),
    ParameterSpec('dropout_probability', 'double', 0.0, 'chance that a reading is lost',
                  (0.0, 0.99)),
    ParameterSpec('rate', 'double', FromDescription(lambda robot: robot.control.rate,
                                                    '`control.rate`'),
                  "realtime, trigger 'timer': readings per second (Hz)", (1.0, 1000.0)),
    *REALTIME_PARAMETERS,
))


@dataclass(frozen=True)
class EncoderValues(RealtimeValues):
    """The values of ENCODER_PARAMETERS, typed (kapvik_common.parameters.declare_values)."""

    mode: str
    realtime_trigger: str
    seed: int
    noise_stddev_deg: float
    truncate_sigma: float
    quantization_deg: float
    dropout_probability: float
    rate: float
