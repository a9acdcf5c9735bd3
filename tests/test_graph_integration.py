"""The whole graph, spawned in-process without launch, driven through the planner's action.

These are the acceptance runs of the closed loop (report tasks 6 and 7): every scenario
reaches its goal, the true tracking error stays bounded by the encoder's 3 sigma at every
tick after the first second, the bag holds every tick, and lockstep runs are reproducible.
"""

from __future__ import annotations

import math
import pathlib

import numpy as np
import pytest

from description_helpers import NUDGE, nudged_robot
from kapvik_bringup.sim import GoalRun, SimOptions, run_goal, run_scenario
from kapvik_recording.bag_reader import bag_info, read_topic_series

SIGMA_DEG = 0.025
SCENARIOS = ('stowage_to_navigation', 'stowage_to_sample_retrieval',
             'sample_retrieval_to_sample_transfer')


def check_tracking(result, robot, *, max_error_deg=3 * SIGMA_DEG, rms_error_deg=SIGMA_DEG / 2):
    assert result.success, result.message
    for joint in result.metrics.joints:
        assert abs(joint.final_error_deg) < 0.01, joint
        assert joint.max_error_deg <= max_error_deg, joint
        assert joint.rms_error_deg <= rms_error_deg, joint
        assert joint.saturations == 0, joint
    torques = np.array([joint.max_torque for joint in result.metrics.joints])
    assert np.all(torques <= robot.torque_limits), torques


@pytest.fixture(scope='module')
def runs(robot, tmp_path_factory):
    """Each report scenario once, recorded, lockstep, seed 1."""
    results = {}
    for name in SCENARIOS:
        bag = tmp_path_factory.mktemp(name) / 'bag'
        results[name] = run_scenario(robot, robot.scenario(name), SimOptions(seed=1, bag=bag))
    return results


@pytest.mark.parametrize('name', SCENARIOS)
def test_scenario_reaches_its_goal_within_three_sigma(runs, robot, name):
    check_tracking(runs[name], robot)


@pytest.mark.parametrize('name', SCENARIOS)
def test_bag_holds_every_control_tick(runs, robot, name):
    bag = runs[name].bag
    info = bag_info(bag)
    counts = {topic.name: topic.message_count for topic in info.topics}
    controller = read_topic_series(bag, '/controller/state', ['reference_position'],
                                   robot.joint_names)
    duration = controller.stamp[-1] - controller.stamp[0]
    assert abs(len(controller) - (round(duration * 100) + 1)) <= 1   # the 100 Hz rate holds
    stamps = np.round(controller.stamp * 100)
    assert np.all(np.diff(stamps) == 1)                               # no tick missing
    for topic in ('/plant/joint_states', '/joint_states', '/effort_command'):
        assert abs(counts[topic] - len(controller)) <= 1, (topic, counts)
    assert counts['/robot_description'] == 1
    assert counts['/planned_trajectory'] >= 1
    assert counts['/tf'] == counts['/plant/joint_states']


@pytest.mark.parametrize('name', SCENARIOS)
def test_measured_encoder_noise_is_the_reports_sigma(runs, robot, name):
    bag = runs[name].bag
    true = read_topic_series(bag, '/plant/joint_states', ['position'], robot.joint_names)
    measured = read_topic_series(bag, '/joint_states', ['position'], robot.joint_names)
    true_by_stamp = dict(zip(np.round(true.stamp * 1e9).astype(np.int64), true['position'],
                             strict=True))
    noise = np.array([position - true_by_stamp[stamp] for stamp, position in zip(
        np.round(measured.stamp * 1e9).astype(np.int64), measured['position'], strict=True)
        if stamp in true_by_stamp])
    assert noise.shape[0] >= len(measured) - 1
    assert math.degrees(np.std(noise)) == pytest.approx(SIGMA_DEG, rel=0.05)


NUDGE_SCENARIO = f'stowage_to_{NUDGE}'


def nudged(tmp_path, monkeypatch):
    """The description with the 4 s nudge, for this process's nodes and its node processes
    (KAPVIK_DESCRIPTION)."""
    robot = nudged_robot(tmp_path / 'kapvik.yaml')
    monkeypatch.setenv('KAPVIK_DESCRIPTION', robot.source_path)
    return robot


GRAPH_NODE_NAMES = {'description_node', 'plant_node', 'encoder_node', 'planner_node',
                    'controller_node', 'recorder_node', 'kapvik_commander'}


def test_a_finished_run_leaves_nothing_in_the_graph(ros_context, tmp_path, monkeypatch):
    """Every node of a run goes from the DDS graph with it. A node left standing (kept by
    its executor, or by an action server that destroy_node leaves alone) would serve its
    latched trajectory to the next run, or offer it a phantom action server. Any motion
    ends the same way: the short nudge of a description written for the test."""
    from rclpy.node import Node

    from ros_helpers import events_executor, spin_until

    observer = Node('graph_observer', context=ros_context)
    executor = events_executor(ros_context)
    executor.add_node(observer)
    seen: set[str] = set()

    def graph_of_the_run() -> set[str]:
        names = set(observer.get_node_names()) & GRAPH_NODE_NAMES
        seen.update(names)
        return names

    robot = nudged(tmp_path, monkeypatch)
    result = run_scenario(robot, robot.scenario(NUDGE_SCENARIO),
                          SimOptions(seed=1, progress=lambda text: graph_of_the_run()))
    assert result.success, result.message
    assert seen >= {'planner_node', 'controller_node'}    # the observer did see the graph
    assert spin_until(executor, lambda: not graph_of_the_run(), 5.0), graph_of_the_run()
    services = [name for name, _ in observer.get_service_names_and_types()]
    assert not [name for name in services if 'move_to_configuration' in name], services


def test_tracking_holds_with_the_plant_perturbed(robot):
    """Plant masses x1.1 and friction x0.9 off the controller's model reach the plant node
    and the tracking holds. Lockstep runs repeat bit for bit, so the perturbed run's other
    errors on the same readings are the plant's other dynamics. The bounds over a report
    scenario with every +-10 % combination are the cores' (test_control_law's closed
    loop); the graph shows the wiring on a short time-optimal goal that moves the shoulder
    and the elbow against gravity."""
    goal = GoalRun(start='stowage', kind='joints', target=(0.05, 1.45, 0.1, 0.0))
    nominal, perturbed = (run_goal(robot, goal, SimOptions(
        seed=2, mass_scale=mass, friction_scale=friction, timing='time_optimal'))
        for mass, friction in ((1.0, 1.0), (1.1, 0.9)))
    check_tracking(perturbed, robot)
    errors = [np.array([(joint.max_error_deg, joint.rms_error_deg)
                        for joint in result.metrics.joints]) for result in (nominal, perturbed)]
    assert not np.array_equal(errors[0][:3], errors[1][:3])   # every moving joint
    # the heavier arm lags its model's feedforward on the joints that carry it
    assert np.all(errors[1][1:3, 1] > errors[0][1:3, 1]), errors


def test_lockstep_runs_are_reproducible(tmp_path, monkeypatch):
    """A run again with the same seed gives its bag bit for bit; another seed gives other
    readings from the first tick on. A short motion shows both (the nudge of a description
    written for the test): the report scenarios' runs are held to their reference bags."""
    def record(robot, seed, bag):
        run_scenario(robot, robot.scenario(NUDGE_SCENARIO), SimOptions(seed=seed, bag=bag))
        series = read_topic_series(bag, '/plant/joint_states', ['position', 'effort'],
                                   robot.joint_names)
        return series.stamp, series['position'], series['effort']

    nudge = nudged(tmp_path, monkeypatch)
    seven, again, eight = (record(nudge, seed, tmp_path / f'run{index}')
                           for index, seed in enumerate((7, 7, 8)))
    for left, right in zip(seven, again, strict=True):
        np.testing.assert_array_equal(left, right)
    count = min(len(seven[0]), len(eight[0]))
    np.testing.assert_array_equal(seven[0][:count], eight[0][:count])   # the same ticks
    assert not np.array_equal(seven[1][:count], eight[1][:count])       # other readings


def test_graph_with_one_process_per_node(tmp_path, monkeypatch):
    """Each node as its own process, started from its installed executable. The wiring is
    what is checked (the report scenarios run in one process above): the short nudge of a
    description written for the test, which every node process reads from
    KAPVIK_DESCRIPTION."""
    robot = nudged(tmp_path, monkeypatch)
    result = run_scenario(robot, robot.scenario(NUDGE_SCENARIO),
                          SimOptions(seed=3, processes=True, bag=tmp_path / 'bag'))
    check_tracking(result, robot)
    # The other processes run on until they get SIGINT: the bag may hold a few more ticks,
    # but none missing.
    controller = read_topic_series(tmp_path / 'bag', '/controller/state',
                                   ['reference_position'], robot.joint_names)
    assert len(controller) >= result.metrics.ticks
    assert np.all(np.diff(np.round(controller.stamp * 100)) == 1)


REFERENCE_BAGS = pathlib.Path(__file__).resolve().parent.parent / 'bags'


@pytest.mark.parametrize('name', SCENARIOS)
def test_run_matches_its_reference_bag(runs, robot, name):
    """Regression guard: `make bags` recorded these runs (lockstep, seed 1)."""
    reference = REFERENCE_BAGS / name
    assert reference.is_dir(), f'{reference} is missing: run `make bags` and commit it'
    for topic, field, tolerance in (('/plant/joint_states', 'position', 1e-7),
                                    ('/effort_command', 'effort', 1e-4),
                                    ('/joint_states', 'position', 1e-7)):
        now = read_topic_series(runs[name].bag, topic, [field], robot.joint_names)
        then = read_topic_series(reference, topic, [field], robot.joint_names)
        assert abs(len(now) - len(then)) <= 1, (topic, len(now), len(then))
        count = min(len(now), len(then))
        np.testing.assert_array_equal(now.stamp[:count], then.stamp[:count])
        np.testing.assert_allclose(now[field][:count], then[field][:count], rtol=0,
                                   atol=tolerance, err_msg=topic)
