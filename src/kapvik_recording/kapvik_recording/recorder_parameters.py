"""The parameters of recorder_node: the one table its declarations, docs and params file
come from (kapvik_common.parameters). No rclpy here, so the table loads without ROS.
All are read-only: the bag and its subscriptions are set up once."""

from __future__ import annotations

from dataclasses import dataclass

from kapvik_common.clock_parameters import CLOCK_PARAMETERS
from kapvik_common.parameters import NodeParameters, ParameterSpec
from kapvik_recording.bag_writer import COMPRESSIONS, DEFAULT_CHUNK_SIZE

DEFAULT_EXCLUDE = ('/parameter_events',)

RECORDER_PARAMETERS = NodeParameters('recorder_node', 'kapvik_recording', (
    ParameterSpec('output', 'string', '', 'bag folder (`<name>/<name>_0.mcap` + '
                  "`metadata.yaml`) or a file ending in `.mcap`; '': `rosbag2_<date>-<time>` "
                  'in the working directory'),
    ParameterSpec('topics', 'string[]', [], 'topics to record; empty: all discovered topics'),
    ParameterSpec('exclude', 'string[]', list(DEFAULT_EXCLUDE), 'topics never recorded'),
    ParameterSpec('compression', 'string', 'zstd', 'MCAP chunk compression',
                  choices=tuple(COMPRESSIONS)),
    ParameterSpec('chunk_size', 'integer', DEFAULT_CHUNK_SIZE,
                  'bytes of an MCAP chunk before compression', (1024, 64 * 1024 * 1024)),
    ParameterSpec('flush_period', 'double', 1.0, 'wall s after which an open chunk is '
                  'written (what a crash can lose at most)', (0.05, 60.0)),
    ParameterSpec('discovery_period', 'double', 0.25, 'wall s between topic discoveries',
                  (0.01, 60.0)),
    ParameterSpec('queue_depth', 'integer', 1000, 'subscription history per topic (a lagging '
                  'recorder must not lose lockstep ticks)', (1, 100000)),
    ParameterSpec('derive_tf', 'bool', True,
                  'write /tf (tf2_msgs/TFMessage) derived from tf_source'),
    ParameterSpec('tf_source', 'string', '/plant/joint_states',
                  'true joint states the /tf channel is derived from'),
    ParameterSpec('description', 'string', '',
                  "robot description YAML for the kinematics; '': the installed one"),
    *CLOCK_PARAMETERS,
))


@dataclass(frozen=True)
class RecorderValues:
    """The values of RECORDER_PARAMETERS, typed (kapvik_common.parameters.declare_values)."""

    output: str
    topics: tuple[str, ...]
    exclude: tuple[str, ...]
    compression: str
    chunk_size: int
    flush_period: float
    discovery_period: float
    queue_depth: int
    derive_tf: bool
    tf_source: str
    description: str
    clock_from_stamps: bool
