"""The parameters of replay_node: the one table its declarations, docs and params file come
from (kapvik_common.parameters). No rclpy here, so the table loads without ROS.
All are read-only: the replay is set up once."""

from __future__ import annotations

from dataclasses import dataclass

from kapvik_common.parameters import NodeParameters, ParameterSpec

REPLAY_PARAMETERS = NodeParameters('replay_node', 'kapvik_recording', (
    ParameterSpec('bag', 'string', '', 'bag to replay (rosbag2 folder or .mcap file); '
                  'required'),
    ParameterSpec('rate', 'double', 1.0, 'speed factor (2 = twice as fast)', (1e-3, 1e3)),
    ParameterSpec('topics', 'string[]', [], 'topics to replay; empty: all'),
    ParameterSpec('clock', 'bool', False, 'publish /clock from the logTimes'),
    ParameterSpec('loop', 'bool', False, 'start over when the bag ends'),
    ParameterSpec('start_delay', 'double', 1.0,
                  'wall s before the first message, for subscribers to connect', (0.0, 60.0)),
    ParameterSpec('tick', 'double', 0.002,
                  'wall s between pacing checks (the timing resolution)', (1e-4, 1.0)),
    ParameterSpec('wait_for_subscribers', 'integer', 0,
                  'matched subscriptions every replayed topic needs before the first message '
                  '(as `ros2 topic pub --wait-matching-subscriptions`: discovery can take '
                  'longer than any fixed delay); 0: do not wait', (0, 1000)),
))


@dataclass(frozen=True)
class ReplayValues:
    """The values of REPLAY_PARAMETERS, typed (kapvik_common.parameters.declare_values)."""

    bag: str
    rate: float
    topics: tuple[str, ...]
    clock: bool
    loop: bool
    start_delay: float
    tick: float
    wait_for_subscribers: int
