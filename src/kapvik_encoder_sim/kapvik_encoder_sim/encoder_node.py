"""encoder_node: the arm's load-side magnetic encoders, reading the simulated true state.

The noise model is kapvik_encoder_sim.encoder_model.EncoderModel; this node wires it to ROS.

Subscribed topics:
  /plant/joint_states (sensor_msgs/JointState): the plant's true state; only the positions
    are used (an encoder cannot know velocities).
Published topics:
  /joint_states (sensor_msgs/JointState): one noisy reading, names and positions only,
    header stamp = the stamp of the true state it measured. A lost reading (dropout) is a
    message with the names and an empty position array (the controller answers it with a
    predicted estimate), except in realtime on a timer, where it is no message.
Both reliable, volatile, depth 10 (docs/architecture.md).

Modes (parameter `mode`):
  lockstep: one reading per received true state, published from the subscription callback.
  realtime: with `realtime_trigger` 'arrival' (default) one reading per true state as it
    arrives, as in lockstep: the plant's timer is the loop's only clock, and a reading is
    of the plant's state of that period. With 'timer', a timer at `rate` Hz samples the
    latest true state (none if the plant has been silent for more than three periods).
Malformed true states (NaN, inf, wrong length, unknown or missing joint names) are
rejected, counted in `rejected_states` and logged with a throttle; the node keeps running.
"""

from __future__ import annotations

from collections.abc import Sequence
import math
from typing import Any

from rclpy.node import Node
from rclpy.time import Time
from sensor_msgs.msg import JointState

from kapvik_common import intra_process
from kapvik_common.joint_state_io import JointStateMessages, read_joint_vector
from kapvik_common.node_main import run_node
from kapvik_common.parameters import declare_values
from kapvik_common.qos import LOOP_QOS
from kapvik_common.realtime import HEAP, IDLE_GARBAGE
from kapvik_common.stamps import NANOSECONDS, nanoseconds
from kapvik_description import load_description
from kapvik_encoder_sim.encoder_model import EncoderModel
from kapvik_encoder_sim.encoder_parameters import ENCODER_PARAMETERS, EncoderValues

SILENT_PLANT_PERIODS = 3.0     # realtime: no reading from a true state older than this
LOG_THROTTLE = 1.0             # s between repeated warnings


class EncoderNode(Node):
    """Noisy, seeded position readings of the plant's true state."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(ENCODER_PARAMETERS.node, **kwargs)
        self.robot = load_description()
        values = declare_values(self, ENCODER_PARAMETERS, EncoderValues, self.robot)
        self.mode = values.mode
        seed = values.seed
        noise_deg = values.noise_stddev_deg
        truncate = values.truncate_sigma
        quantization_deg = values.quantization_deg
        dropout = values.dropout_probability
        self.rate = values.rate
        self.on_arrival = self.mode == 'lockstep' or values.realtime_trigger == 'arrival'
        self.model = EncoderModel(
            math.radians(noise_deg), seed=seed,
            truncate_sigma=truncate if truncate > 0.0 else None,
            quantization=math.radians(quantization_deg), dropout_probability=dropout)
        self.rejected_states = 0      # malformed true states
        self.readings_published = 0
        self.dropouts = 0
        self._latest: tuple[Any, Any, Time] | None = None   # stamp, positions, received
        self._answered: tuple[int, Any] | None = None   # lockstep: stamp (ns), its reading

        self.publisher = intra_process.create_publisher(self, JointState, 'joint_states', LOOP_QOS)
        self.readings = JointStateMessages(self.robot.joint_names,
                                           reuse=self.publisher.serializes)
        intra_process.create_subscription(self, JointState, 'plant/joint_states',
                                          self.on_true_state, LOOP_QOS)
        if not self.on_arrival:
            self.timer = self.create_timer(1.0 / self.rate, self.on_timer)
        self.get_logger().info(
            f'{self.mode} encoder: sigma {noise_deg:g} deg, seed {seed}, truncated at '
            f'{truncate:g} sigma, quantum {quantization_deg:g} deg, dropouts {dropout:g}')

    # -- callbacks -------------------------------------------------------------------------
    def on_true_state(self, msg: JointState) -> None:
        try:
            positions = read_joint_vector(msg, 'position', self.robot.joint_names)
        except ValueError as error:
            self.rejected_states += 1
            self.get_logger().warning(
                f'rejected /plant/joint_states ({self.rejected_states} so far): {error}',
                throttle_duration_sec=LOG_THROTTLE)
            return
        if not self.on_arrival:
            self._latest = (msg.header.stamp, positions, self.get_clock().now())
            return
        stamp_ns = nanoseconds(msg.header.stamp)
        if self._answered is not None and self._answered[0] == stamp_ns:
            # a true state sent again (the plant's first tick, unanswered): the same reading,
            # no new draw, so that the noise stream stays the run's
            self._publish(msg.header.stamp, self._answered[1])
            return
        self._answered = (stamp_ns, self.publish_reading(msg.header.stamp, positions))
        if self.mode == 'realtime':   # after the reading: collect only with the arm at rest
            HEAP.mark('encoder', any(velocity != 0.0 for velocity in msg.velocity))
            HEAP.collect_idle(IDLE_GARBAGE)

    def on_timer(self) -> None:
        if self._latest is None:
            return
        stamp, positions, received = self._latest
        silent = (self.get_clock().now() - received).nanoseconds / NANOSECONDS
        if silent > SILENT_PLANT_PERIODS / self.rate:
            self.get_logger().warning(
                f'no true state for {silent:.3f} s: is the plant running?',
                throttle_duration_sec=LOG_THROTTLE)
            return
        self.publish_reading(stamp, positions)

    def publish_reading(self, stamp: Any, positions: Any) -> Any:
        """Measure and publish; the reading (None: a dropout)."""
        reading = self.model.measure(positions)
        if reading is None:
            self.dropouts += 1
        self._publish(stamp, reading)
        return reading

    def _publish(self, stamp: Any, reading: Any) -> None:
        if reading is None:
            if self.on_arrival:   # the ring goes on: "no position known"
                self.publisher.publish(self.readings.make(stamp))
            return
        self.publisher.publish(self.readings.make(stamp, position=reading))
        self.readings_published += 1


def main(args: Sequence[str] | None = None) -> int:
    return run_node(EncoderNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
