"""The parameters of foxglove_bridge: the one table its declarations, docs and params file
come from (kapvik_common.parameters). No rclpy here, so the table loads without ROS.
All are read-only: the server, its channel rules and its capabilities are set up once."""

from __future__ import annotations

from kapvik_common.parameters import NodeParameters, ParameterSpec

DEFAULT_PORT = 8765          # Foxglove's default for a WebSocket data source
DEFAULT_EXCLUDE = ('/parameter_events',)

BRIDGE_PARAMETERS = NodeParameters('foxglove_bridge', 'kapvik_foxglove_bridge', (
    ParameterSpec('host', 'string', '127.0.0.1', 'address the WebSocket server binds to; '
                  'this host only unless another address (0.0.0.0: every interface) is '
                  'asked for'),
    ParameterSpec('port', 'integer', DEFAULT_PORT, 'TCP port of the WebSocket server; 0: a '
                  'free port chosen by the system (logged)', (0, 65535)),
    ParameterSpec('topics', 'string[]', [], 'topics to advertise; empty: all discovered'),
    ParameterSpec('exclude', 'string[]', list(DEFAULT_EXCLUDE), 'topics never advertised'),
    ParameterSpec('discovery_period', 'double', 1.0, 'wall s between topic discoveries',
                  (0.01, 60.0)),
    ParameterSpec('queue_depth', 'integer', 10, 'history of each ROS subscription (a live '
                  'view drops what it cannot keep up with)', (1, 10000)),
    ParameterSpec('derive_tf', 'bool', True,
                  'advertise /tf (tf2_msgs/TFMessage) derived from tf_source'),
    ParameterSpec('tf_source', 'string', '/plant/joint_states',
                  'true joint states the /tf channel is derived from'),
    ParameterSpec('description', 'string', '', "robot description YAML for the kinematics "
                  "and the URDF served while no node publishes /robot_description; '': the "
                  'installed one'),
    ParameterSpec('allow_commands', 'bool', False, "offer the protocol's command "
                  'capabilities: services (call any service of the graph: move the arm), '
                  "parameters and parametersSubscribe (read and set any node's parameters), "
                  'clientPublish (publish to any topic). Anyone who reaches the port may then '
                  'command the arm: the protocol has no authentication'),
    ParameterSpec('command_timeout', 'double', 5.0, 'wall s a service call or a parameter '
                  'request from a client waits for the graph to answer', (0.1, 600.0)),
))
