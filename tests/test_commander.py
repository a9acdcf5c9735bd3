"""The commander (kapvik_bringup.commander) on a real lockstep graph in this process: it
paces the plant at fixed simulated times, reports results and feedback, cancels with the
plant paused, and a refused goal leaves the graph as it was.

The motions are short (a 3 deg azimuth nudge of a description written for the test), so
each graph runs seconds of simulated time. Nothing is timed: the assertions are on stamps,
orders and counts."""

from __future__ import annotations

from collections.abc import Iterator
import math
import os
import signal

import numpy as np
import pytest

from description_helpers import NUDGE, nudge_description
from kapvik_bringup.commander import (
    GRAPH_TIMEOUT,
    HOLD_AFTER_TRAJECTORY,
    READY_TIME_NS,
    ArmCommander,
    CommanderError,
    GraphOptions,
    QuietPeriod,
)
from kapvik_bringup.graph import LOCKSTEP_START_DELAY
from kapvik_description import load_description

NANOSECONDS = 1_000_000_000
PERIOD_NS = 10_000_000


@pytest.fixture
def nudged(tmp_path, monkeypatch):
    """The test description, for this process's nodes and for the commander."""
    path = nudge_description(tmp_path / 'kapvik.yaml')
    monkeypatch.setenv('KAPVIK_DESCRIPTION', str(path))
    return load_description(path)


@pytest.fixture
def arm(nudged) -> Iterator[ArmCommander]:
    with ArmCommander(nudged, GraphOptions(start='stowage', seed=2)) as commander:
        yield commander


def test_a_paced_motion_starts_and_ends_at_fixed_simulated_times(arm, nudged):
    arm.wait_until_ready()
    assert arm.log.reached(READY_TIME_NS)
    ticks_at_ready = arm.log.ticks
    feedback = []
    arm.move_to_configuration(NUDGE)
    while not arm.is_task_complete():
        if arm.feedback() is not None:
            feedback.append(arm.feedback().progress)
    result = arm.result()
    arm.settle()
    assert result.status == 'SUCCEEDED' and result.success, result.message
    # the goal was planned with the plant paused at READY_TIME: the trajectory starts
    # start_delay later, and the run pauses HOLD_AFTER_TRAJECTORY after its end
    (start, end), = arm.log.trajectories
    assert start == READY_TIME_NS + round(LOCKSTEP_START_DELAY * NANOSECONDS)
    assert end == start + 4 * NANOSECONDS
    pause_at = end + round(HOLD_AFTER_TRAJECTORY * NANOSECONDS)
    assert max(arm.log.true_by_stamp) == pause_at
    stamps = np.array(sorted(arm.log.true_by_stamp))
    assert stamps[0] == 0 and np.all(np.diff(stamps) == PERIOD_NS)
    assert ticks_at_ready == READY_TIME_NS // PERIOD_NS + 1
    assert feedback and feedback == sorted(feedback) and feedback[-1] == pytest.approx(1.0)
    metrics = arm.tracking_metrics(nudged.configuration(NUDGE).positions)
    assert all(joint.max_error_deg < 0.075 and abs(joint.final_error_deg) < 0.01
               for joint in metrics.joints), metrics


def test_a_refused_goal_leaves_the_graph_paused_and_ready(arm, nudged):
    arm.wait_until_ready()
    ticks = arm.log.ticks
    result = arm.run(lambda: arm.move_to_configuration('nowhere'))
    assert result.status == 'ABORTED' and not result.success
    assert 'unknown configuration' in result.message
    assert arm.log.ticks == ticks and not arm.log.trajectories   # nothing moved
    result = arm.run(lambda: arm.move_to_configuration(NUDGE))
    assert result.success, result.message
    assert len(arm.log.trajectories) == 1


def test_a_cancel_is_sent_with_the_plant_paused_and_ends_canceled(arm, nudged):
    arm.wait_until_ready()
    arm.move_to_configuration(NUDGE, duration_scale=10.0)   # a 40 s nudge
    (start, end), = arm.log.trajectories
    half_way = (start + end) // 2
    assert arm.spin_until(lambda: arm.log.reached(half_way), 120.0)
    assert arm.cancel_task()
    result = arm.wait_for_result(120.0)
    assert result.status == 'CANCELED', result.message
    assert 'stopped on the way' in result.message
    # the stop trajectory replaced the motion at the tick where the plant was paused
    assert len(arm.log.trajectories) == 2
    stop_start, stop_end = arm.log.trajectories[1]
    assert half_way <= stop_start < end and stop_end < end
    arm.settle()
    position = arm.log.true_by_stamp[max(arm.log.true_by_stamp)][0]
    goal = nudged.configuration(NUDGE).positions
    assert 0.0 < position[0] < goal[0] - math.radians(0.5)   # stopped short of the goal


def test_waiting_for_a_graph_that_is_not_there_times_out(nudged):
    with ArmCommander(nudged, GraphOptions(mode='realtime'), launch=False) as arm, \
            pytest.raises(CommanderError, match='timed out after 1 s'):
        arm.wait_until_ready(timeout=1.0)


def test_a_second_graph_on_the_domain_is_refused_before_it_starts_a_node(arm, nudged):
    """Another launched graph on this ROS domain would answer the first one's /plant/run and
    trajectories; it is refused whole, and the first graph goes on as it was."""
    plant_nodes = sum(name == 'plant_node' for name, _ in
                      arm.node.get_node_names_and_namespaces())
    second = ArmCommander(nudged, GraphOptions(start='stowage', seed=2))
    with pytest.raises(CommanderError, match='another Kapvik graph runs on ROS domain'):
        second.start()
    assert second.nodes == {} and second.node is None
    assert sum(name == 'plant_node' for name, _ in
               arm.node.get_node_names_and_namespaces()) == plant_nodes == 1
    arm.wait_until_ready()                  # its plant runs to the ready pause as ever
    assert arm.log.reached(READY_TIME_NS)


def test_a_node_process_that_dies_ends_the_wait_with_its_exit_code(nudged):
    """A crashed node process is reported at once, not after the wait's timeout."""
    options = GraphOptions(mode='realtime', processes=True, roles=('description',))
    with ArmCommander(nudged, options) as arm:
        assert arm.spin_until(lambda: True, 1.0)
        pid = arm.process_id('description')
        assert pid is not None and arm.process_id('plant') is None
        os.kill(pid, signal.SIGKILL)     # a crash: not stop_node
        with pytest.raises(CommanderError, match='the description node process exited '
                                                 'with code -9'):
            arm.spin_until(lambda: False, GRAPH_TIMEOUT)


def test_a_quiet_period_holds_only_once_nothing_changed_for_its_length():
    """The realtime plant starts once the graph stayed the same for DISCOVERY_QUIET: each
    change restarts the count, and the first sight counts as a change."""
    quiet = QuietPeriod(0.5)
    assert not quiet.observe('a', 10.0)
    assert not quiet.observe('a', 10.4)
    assert not quiet.observe('b', 10.6)     # changed: from 10.6 now
    assert not quiet.observe('b', 11.0)
    assert quiet.observe('b', 11.1)
    assert not quiet.observe('a', 11.2)
