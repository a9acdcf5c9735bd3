"""Encoder model (noise, seeds, truncation, quantisation, dropouts) and encoder_node."""

from __future__ import annotations

import math

from builtin_interfaces.msg import Time
import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from kapvik_common.joint_state_io import joint_state_msg
from kapvik_encoder_sim.encoder_model import EncoderModel
from kapvik_encoder_sim.encoder_node import LOOP_QOS, SILENT_PLANT_PERIODS, EncoderNode
from ros_helpers import events_executor, spin_until

TRUE_POSITIONS = np.array([0.1, -0.2, 0.3, -0.4])


def noise_samples(model: EncoderModel, count: int) -> np.ndarray:
    return np.array([model.measure(TRUE_POSITIONS) - TRUE_POSITIONS for _ in range(count)])


# -- the model -----------------------------------------------------------------------------

def test_noise_stddev_is_the_description_sigma_within_5_percent(robot):
    model = EncoderModel(robot.encoder_noise_stddev, seed=3, truncate_sigma=None)
    noise = noise_samples(model, 5000)
    assert robot.encoder_noise_stddev == pytest.approx(math.radians(0.025))
    for joint in range(robot.dof):
        assert noise[:, joint].std() == pytest.approx(robot.encoder_noise_stddev, rel=0.05)
        assert abs(noise[:, joint].mean()) < 4 * robot.encoder_noise_stddev / math.sqrt(5000)
    # readings are independent: neighbours do not correlate
    flat = noise[:, 0]
    assert abs(np.corrcoef(flat[:-1], flat[1:])[0, 1]) < 0.05


def test_truncation_at_3_sigma_bounds_the_noise_and_keeps_its_spread(robot):
    sigma = robot.encoder_noise_stddev
    model = EncoderModel(sigma, seed=4)           # truncated at 3 sigma by default
    noise = noise_samples(model, 5000)
    assert np.abs(noise).max() <= 3.0 * sigma
    assert np.abs(noise).max() > 2.5 * sigma      # redrawn, not shrunk
    # the truncated normal's standard deviation is 0.9866 sigma
    assert noise.std() == pytest.approx(0.9866 * sigma, rel=0.03)
    full = noise_samples(EncoderModel(sigma, seed=4, truncate_sigma=None), 5000)
    assert np.abs(full).max() > 3.0 * sigma       # 0.27 % of 20000 samples lie beyond


def test_same_seed_same_stream_different_seeds_differ(robot):
    first = noise_samples(EncoderModel(robot.encoder_noise_stddev, seed=11), 50)
    again = noise_samples(EncoderModel(robot.encoder_noise_stddev, seed=11), 50)
    other = noise_samples(EncoderModel(robot.encoder_noise_stddev, seed=12), 50)
    assert np.array_equal(first, again)
    assert not np.allclose(first, other)


def test_quantisation_rounds_to_whole_counts(robot):
    quantum = math.radians(360.0 / 2 ** 14)       # a 14-bit magnetic encoder
    model = EncoderModel(robot.encoder_noise_stddev, seed=5, quantization=quantum)
    readings = np.array([model.measure(TRUE_POSITIONS) for _ in range(200)])
    counts = readings / quantum
    assert np.allclose(counts, np.round(counts), atol=1e-6)
    # rounding adds at most half a count to the (truncated) noise
    assert np.abs(readings - TRUE_POSITIONS).max() <= 3 * robot.encoder_noise_stddev \
        + quantum / 2 + 1e-12
    exact = EncoderModel(0.0, seed=5, quantization=quantum).measure(TRUE_POSITIONS)
    assert np.abs(exact - TRUE_POSITIONS).max() <= quantum / 2


def test_dropouts_happen_at_their_rate_and_do_not_shift_the_noise(robot):
    sigma = robot.encoder_noise_stddev
    lossy = EncoderModel(sigma, seed=6, dropout_probability=0.2)
    clean = EncoderModel(sigma, seed=6)
    lossy_readings = [lossy.measure(TRUE_POSITIONS) for _ in range(2000)]
    clean_readings = [clean.measure(TRUE_POSITIONS) for _ in range(2000)]
    lost = [reading is None for reading in lossy_readings]
    assert 0.17 < np.mean(lost) < 0.23
    assert lossy.dropouts == sum(lost) and lossy.readings == 2000 - sum(lost)
    # the readings that get through carry the same noise as without dropouts
    for kept, reference in zip(lossy_readings, clean_readings, strict=True):
        if kept is not None:
            assert np.array_equal(kept, reference)


def test_zero_noise_reads_the_truth_and_reports_positions_only(robot):
    reading = EncoderModel(0.0, seed=1).measure(TRUE_POSITIONS)
    assert np.array_equal(reading, TRUE_POSITIONS)
    assert reading.shape == TRUE_POSITIONS.shape


@pytest.mark.parametrize('arguments, message', [
    ({'noise_stddev': -1e-4}, 'noise_stddev'),
    ({'noise_stddev': math.nan}, 'noise_stddev'),
    ({'truncate_sigma': 0.1}, 'truncate_sigma'),
    ({'quantization': -1.0}, 'quantization'),
    ({'dropout_probability': 1.0}, 'dropout_probability'),
    ({'seed': -3}, 'seed'),
    ({'seed': 1.5}, 'seed'),
])
def test_bad_parameters_are_refused_by_name(robot, arguments, message):
    values = {'noise_stddev': robot.encoder_noise_stddev, 'seed': 1, **arguments}
    noise = values.pop('noise_stddev')
    with pytest.raises(ValueError, match=message):
        EncoderModel(noise, **values)


@pytest.mark.parametrize('truth, message', [
    ([0.1, math.nan, 0.0, 0.0], 'finite'),
    ([0.1, math.inf, 0.0, 0.0], 'finite'),
    ([[0.1, 0.2]], '1-D'),
    ([], '1-D'),
])
def test_bad_true_positions_are_refused(robot, truth, message):
    with pytest.raises(ValueError, match=message):
        EncoderModel(robot.encoder_noise_stddev, seed=1).measure(truth)


# -- the node ------------------------------------------------------------------------------

class FakePlant(Node):
    """Publishes true states and collects what the encoder reads."""

    def __init__(self, context):
        super().__init__('fake_plant', context=context)
        self.true_state = self.create_publisher(JointState, 'plant/joint_states', LOOP_QOS)
        self.readings: list[JointState] = []
        self.create_subscription(JointState, 'joint_states', self.readings.append, LOOP_QOS)

    def publish(self, names, positions, tick):
        sec, nanosec = divmod(tick * 10_000_000, 10 ** 9)
        self.true_state.publish(joint_state_msg(
            names, Time(sec=sec, nanosec=nanosec), position=positions,
            velocity=[0.0] * len(positions)))


def make_encoder(context, overrides=()):
    node = EncoderNode(context=context, parameter_overrides=list(overrides))
    plant = FakePlant(context)
    executor = events_executor(context)
    executor.add_node(node)
    executor.add_node(plant)
    assert spin_until(executor, lambda: node.count_publishers('plant/joint_states') > 0
                      and plant.count_subscribers('joint_states') > 0, 10.0)
    return node, plant, executor


def feed(robot, node, plant, executor, ticks, *, bad_every=0):
    """Publish one true state per tick (every bad_every-th one malformed), wait for each."""
    for tick in range(ticks):
        expected_readings = len(plant.readings) + 1
        rejected = node.rejected_states
        if bad_every and tick % bad_every == 1:
            plant.publish(robot.joint_names, [0.1, math.nan, 0.0, 0.0], tick)
            assert spin_until(
                executor, lambda rejected=rejected: node.rejected_states > rejected, 5.0)
            continue
        plant.publish(robot.joint_names, TRUE_POSITIONS.tolist(), tick)
        assert spin_until(
            executor, lambda expected=expected_readings: len(plant.readings) >= expected, 5.0)


def test_node_reads_each_true_state_once_with_noise_and_its_stamp(robot, ros_context):
    node, plant, executor = make_encoder(ros_context, [Parameter('seed', value=7)])
    feed(robot, node, plant, executor, 30)
    assert len(plant.readings) == 30
    for tick, reading in enumerate(plant.readings):
        assert reading.header.stamp.sec * 10 ** 9 + reading.header.stamp.nanosec \
            == tick * 10_000_000
        assert list(reading.name) == list(robot.joint_names)
        assert len(reading.velocity) == 0 and len(reading.effort) == 0   # positions only
        error = np.array(reading.position) - TRUE_POSITIONS
        assert np.all(error != 0.0)
        assert np.abs(error).max() <= 3 * robot.encoder_noise_stddev
    # the stream is the model's with the node's seed
    model = EncoderModel(robot.encoder_noise_stddev, seed=7)
    expected = [model.measure(TRUE_POSITIONS) for _ in range(30)]
    assert np.array_equal([r.position for r in plant.readings], expected)


def test_node_answers_a_true_state_sent_again_with_the_same_reading(robot, ros_context):
    """The lockstep plant sends its first tick again while unanswered: the encoder answers
    with the reading it gave, drawing no noise, so the stream stays the run's."""
    node, plant, executor = make_encoder(ros_context, [Parameter('seed', value=7)])
    feed(robot, node, plant, executor, 1)
    plant.publish(robot.joint_names, TRUE_POSITIONS.tolist(), 0)   # tick 0 again
    assert spin_until(executor, lambda: len(plant.readings) == 2, 5.0)
    feed(robot, node, plant, executor, 2)    # ticks 0 (a third time) and 1
    model = EncoderModel(robot.encoder_noise_stddev, seed=7)
    first, second = (model.measure(TRUE_POSITIONS) for _ in range(2))
    assert [list(r.position) for r in plant.readings] == \
        [list(first)] * 3 + [list(second)]


def test_node_same_seed_same_stream(robot, ros_context):
    streams = []
    for seed in (2, 2, 3):
        node, plant, executor = make_encoder(ros_context, [Parameter('seed', value=seed)])
        feed(robot, node, plant, executor, 10)
        streams.append([list(r.position) for r in plant.readings])
        executor.shutdown()
        node.destroy_node()
        plant.destroy_node()
    assert streams[0] == streams[1]
    assert streams[0] != streams[2]


def test_node_rejects_malformed_true_states_and_keeps_reading(robot, ros_context):
    node, plant, executor = make_encoder(ros_context)
    feed(robot, node, plant, executor, 12, bad_every=4)
    assert node.rejected_states == 3
    assert len(plant.readings) == 9
    names = list(robot.joint_names)
    plant.publish(names[:3], [0.0, 0.0, 0.0], 100)                       # a joint missing
    plant.publish(names[:3] + ['gripper_joint'], [0.0] * 4, 101)         # an unknown one
    plant.publish(names, [0.0, math.inf, 0.0, 0.0], 102)                 # not finite
    assert spin_until(executor, lambda: node.rejected_states == 6, 5.0)
    plant.publish(list(reversed(names)), TRUE_POSITIONS[::-1].tolist(), 103)   # reordered
    assert spin_until(executor, lambda: len(plant.readings) == 10, 5.0)
    assert np.abs(np.array(plant.readings[-1].position) - TRUE_POSITIONS).max() \
        <= 3 * robot.encoder_noise_stddev


def test_node_lockstep_dropout_is_an_empty_reading(robot, ros_context):
    node, plant, executor = make_encoder(ros_context, [
        Parameter('seed', value=9), Parameter('dropout_probability', value=0.3)])
    feed(robot, node, plant, executor, 40)
    lost = [reading for reading in plant.readings if len(reading.position) == 0]
    assert node.dropouts == len(lost) > 0
    assert all(list(reading.name) == list(robot.joint_names) for reading in lost)
    assert node.readings_published == 40 - len(lost)


def test_node_realtime_samples_the_latest_state_on_its_timer(robot, ros_context):
    node, plant, executor = make_encoder(ros_context, [
        Parameter('mode', value='realtime'), Parameter('realtime_trigger', value='timer'),
        Parameter('rate', value=100.0)])
    spin_until(executor, lambda: False, 0.1)
    assert plant.readings == []                    # nothing to read before the plant talks
    tick = [0]

    def plant_step():
        tick[0] += 1
        plant.publish(robot.joint_names, TRUE_POSITIONS.tolist(), tick[0])
    timer = plant.create_timer(0.01, plant_step)
    assert spin_until(executor, lambda: len(plant.readings) >= 20, 10.0)
    stamps = [r.header.stamp.sec * 10 ** 9 + r.header.stamp.nanosec for r in plant.readings]
    assert all(stamp % 10_000_000 == 0 and stamp > 0 for stamp in stamps)
    assert stamps == sorted(stamps)
    # no bus on this context: one reading message, refilled (what arrived is checked above)
    assert node.readings.reuse
    # a silent plant: the last state is read on at most the ticks of SILENT_PLANT_PERIODS
    # (a late timer sees a longer silence, so load only makes that fewer), then no more
    plant.destroy_timer(timer)
    spin_until(executor, lambda: False, 0.3)
    stamps = [r.header.stamp.sec * 10 ** 9 + r.header.stamp.nanosec for r in plant.readings]
    last_state = tick[0] * 10_000_000
    assert max(stamps) <= last_state                  # only states the plant published
    assert stamps.count(last_state) <= SILENT_PLANT_PERIODS + 1


def test_node_refuses_an_unknown_mode_or_trigger(robot, ros_context):
    with pytest.raises(ValueError, match="mode must be one of 'lockstep', 'realtime'"):
        EncoderNode(context=ros_context, parameter_overrides=[Parameter('mode', value='fast')])
    with pytest.raises(ValueError, match="realtime_trigger must be one of 'arrival', 'timer'"):
        EncoderNode(context=ros_context, parameter_overrides=[
            Parameter('mode', value='realtime'), Parameter('realtime_trigger', value='poll')])
