"""Realtime mode (issue 16): scheduling, the heap kept out of the loop, the phase of the
loop, the stray-controller guard. Mechanics only: policies, counts, orders and stamps,
never a timing threshold (those are `make bench`'s)."""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import gc
import json
import os
import pathlib
import resource
import subprocess
import sys
import time

from builtin_interfaces.msg import Duration
import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from kapvik_bringup.commander import ArmCommander, GraphOptions
from kapvik_common.joint_state_io import joint_state_msg
from kapvik_common.qos import LATCHED_QOS, LOOP_QOS
from kapvik_common.realtime import (
    HEAP,
    REALTIME_PARAMETERS,
    LoopHeap,
    RealtimeSettings,
    apply_realtime,
)
from kapvik_common.stamps import nanoseconds, time_msg
from kapvik_dynamics.dynamics import ArmDynamics
from kapvik_dynamics.plant_node import PlantNode
from kapvik_interfaces.msg import ControllerState, PlantStatus
from ros_helpers import events_executor, spin_until

BIN = pathlib.Path(sys.prefix) / 'bin'
PR_CAPBSET_DROP = 24   # <linux/prctl.h>
CAP_SYS_NICE = 23      # <linux/capability.h>


# -- scheduling ---------------------------------------------------------------------------

def test_priority_goes_to_every_thread_and_a_refusal_is_one_warning():
    calls = []
    report = apply_realtime(RealtimeSettings(priority=50), threads=lambda: [11, 12, 13],
                            set_scheduler=lambda tid, policy, param: calls.append(
                                (tid, policy, param.sched_priority)))
    assert calls == [(tid, os.SCHED_FIFO, 50) for tid in (11, 12, 13)]
    assert report.fifo_threads == 3 and report.warnings == []

    def refuse(tid, policy, param):
        raise PermissionError(1, 'Operation not permitted')

    refused = apply_realtime(RealtimeSettings(priority=50), threads=lambda: [11, 12, 13],
                             set_scheduler=refuse)
    assert refused.fifo_threads == 0
    assert len(refused.warnings) == 1 and 'not permitted' in refused.warnings[0]


def test_affinity_and_memory_lock_refusals_are_warnings():
    def refuse(*args):
        raise OSError(22, 'Invalid argument')

    pinned = []
    report = apply_realtime(RealtimeSettings(cpu_affinity=(1,), lock_memory=True),
                            threads=lambda: [5, 6],
                            set_affinity=lambda tid, cpus: pinned.append((tid, cpus)),
                            lock_all=refuse)
    assert pinned == [(5, {1}), (6, {1})] and report.affinity == (1,)
    assert not report.memory_locked and len(report.warnings) == 1
    assert 'lock memory' in report.warnings[0]
    assert not RealtimeSettings().requested
    assert RealtimeSettings.from_values({'realtime_priority': 7, 'cpu_affinity': [0],
                                         'lock_memory': True}) == \
        RealtimeSettings(7, (0,), True)


APPLY = """
import json, os
from kapvik_common.realtime import RealtimeSettings, apply_realtime
report = apply_realtime(RealtimeSettings(priority=20))
print(json.dumps({'fifo_threads': report.fifo_threads, 'warnings': report.warnings,
                  'policy': os.sched_getscheduler(0)}))
"""


def _apply_in_subprocess(unprivileged: bool) -> dict:
    def drop_privileges():
        # no RT priority allowed, and CAP_SYS_NICE out of the bounding set: the program
        # exec'd next has it in none of its capability sets, root or not
        resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
        libc = ctypes.CDLL(ctypes.util.find_library('c'), use_errno=True)
        if libc.prctl(PR_CAPBSET_DROP, CAP_SYS_NICE, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), 'prctl(PR_CAPBSET_DROP, CAP_SYS_NICE)')

    result = subprocess.run([sys.executable, '-c', APPLY], capture_output=True, text=True,
                            timeout=60, preexec_fn=drop_privileges if unprivileged else None,
                            check=True)
    return json.loads(result.stdout)


def test_fifo_applied_where_permitted_and_warned_where_not():
    if os.geteuid() != 0:
        pytest.skip('needs root: to be permitted, and to drop the permission')
    permitted = _apply_in_subprocess(unprivileged=False)
    assert permitted['warnings'] == [] and permitted['fifo_threads'] >= 1
    assert permitted['policy'] == os.SCHED_FIFO
    refused = _apply_in_subprocess(unprivileged=True)
    assert refused['fifo_threads'] == 0 and len(refused['warnings']) == 1
    assert 'not permitted' in refused['warnings'][0]
    assert refused['policy'] == os.SCHED_OTHER     # and it ran on


def test_a_realtime_node_process_runs_its_threads_on_fifo(tmp_path):
    """run_node applies the node's realtime_priority to every thread of its process."""
    if os.geteuid() != 0:
        pytest.skip('SCHED_FIFO needs root (or CAP_SYS_NICE) here')
    log = tmp_path / 'plant.log'
    env = dict(os.environ, RCUTILS_LOGGING_BUFFERED_STREAM='0', ROS_LOG_DIR=str(tmp_path))
    with log.open('wb') as output:
        process = subprocess.Popen([str(BIN / 'plant_node'), '--ros-args', '-p',
                                    'mode:=realtime', '-p', 'realtime_priority:=10'],
                                   stdout=output, stderr=subprocess.STDOUT, env=env,
                                   stdin=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while 'SCHED_FIFO priority 10 on' not in log.read_text():
            assert process.poll() is None, log.read_text()
            assert time.monotonic() < deadline, log.read_text()
            time.sleep(0.1)
        tids = [int(name) for name in os.listdir(f'/proc/{process.pid}/task')]
        policies = {tid: os.sched_getscheduler(tid) for tid in tids}
        assert policies[process.pid] == os.SCHED_FIFO   # the executor's thread
        assert all(policy == os.SCHED_FIFO for policy in policies.values()), policies
        assert os.sched_getparam(process.pid).sched_priority == 10
    finally:
        process.send_signal(subprocess.signal.SIGINT)
        process.wait(timeout=20)


def test_realtime_parameters_are_in_the_loop_nodes_tables():
    from kapvik_controller.controller_parameters import CONTROLLER_PARAMETERS
    from kapvik_dynamics.plant_parameters import PLANT_PARAMETERS
    from kapvik_encoder_sim.encoder_parameters import ENCODER_PARAMETERS

    for table in (PLANT_PARAMETERS, ENCODER_PARAMETERS, CONTROLLER_PARAMETERS):
        for spec in REALTIME_PARAMETERS:
            assert table[spec.name] == spec


# -- the heap -----------------------------------------------------------------------------

def test_loop_heap_freezes_and_collects_only_when_idle():
    heap = LoopHeap()
    was_enabled = gc.isenabled()
    try:
        heap.start()
        assert not gc.isenabled() and gc.get_freeze_count() > 0
        heap.mark('controller', True)
        garbage = [[] for _ in range(5000)]
        for item in garbage:
            item.append(item)           # cycles only a collection frees
        del garbage
        assert not heap.collect_idle()   # in a motion: never
        assert heap.collections == 0 and heap.busy_collections == 0
        heap.mark('controller', False)
        assert heap.collect_idle()
        assert heap.idle_collections == 1 and heap.busy_collections == 0
        assert not heap.collect_idle(minimum=10**9)   # nothing worth a collection
    finally:
        heap.stop()
    assert gc.isenabled() == was_enabled and gc.get_freeze_count() == 0


# -- the stray-controller guard -----------------------------------------------------------

class Commander(Node):
    """A controller stand-in: answers each true state with tau = G(q), stamped alike."""

    def __init__(self, name, robot, context):
        super().__init__(name, context=context)
        self.dynamics = ArmDynamics(robot)
        self.command = self.create_publisher(JointState, 'effort_command', LOOP_QOS)
        self.create_subscription(JointState, 'plant/joint_states', self.on_state, LOOP_QOS)

    def on_state(self, msg):
        torque = self.dynamics.gravity_torque(np.array(msg.position))
        self.command.publish(joint_state_msg(msg.name, msg.header.stamp, effort=torque))


def test_a_second_controller_brakes_the_plant_and_is_reported(robot, ros_context):
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('mode', value='realtime'), Parameter('exclusive_command', value=True),
        Parameter('initial_configuration', value='navigation')])
    first = Commander('first_controller', robot, ros_context)
    watcher = Node('status_watcher', context=ros_context)
    statuses: list[PlantStatus] = []
    watcher.create_subscription(PlantStatus, 'plant/status', statuses.append, LOOP_QOS)
    executor = events_executor(ros_context)
    for node in (plant, first, watcher):
        executor.add_node(node)
    # one controller: it commands, nothing is reported
    assert spin_until(executor, lambda: any(s.command_publishers == 1 and not s.braking
                                            for s in statuses), 20.0)
    assert not any(s.command_conflict for s in statuses)

    stray = Commander('stray_controller', robot, ros_context)
    executor.add_node(stray)
    assert spin_until(executor, lambda: statuses[-1].command_conflict, 20.0)
    conflict = statuses[-1]
    assert conflict.braking and conflict.command_publishers == 2
    assert plant.plant.braked
    held = plant.plant.positions.copy()
    count = len(statuses)
    assert spin_until(executor, lambda: len(statuses) >= count + 3, 20.0)
    assert plant.plant.positions == pytest.approx(held, abs=1e-12)  # commands ignored

    executor.remove_node(stray)
    stray.destroy_node()
    assert spin_until(executor, lambda: not statuses[-1].command_conflict
                      and not statuses[-1].braking, 20.0)
    assert statuses[-1].command_publishers == 1


def test_without_exclusive_command_a_second_publisher_is_only_counted(robot, ros_context):
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('mode', value='realtime'),
        Parameter('initial_configuration', value='navigation')])
    nodes = [plant, Commander('one', robot, ros_context), Commander('two', robot, ros_context)]
    statuses: list[PlantStatus] = []
    nodes[1].create_subscription(PlantStatus, 'plant/status', statuses.append, LOOP_QOS)
    executor = events_executor(ros_context)
    for node in nodes:
        executor.add_node(node)
    # two publishers, and the commands still drive the arm
    assert spin_until(executor, lambda: any(s.command_publishers == 2 and not s.braking
                                            for s in statuses), 20.0)
    assert not any(s.command_conflict for s in statuses)


def test_heap_is_inactive_in_a_test_process():
    """Nodes built in a process that never started the loop heap leave gc alone."""
    assert not HEAP.active and not HEAP.collect_idle()


# -- the loop in phase, the heap in a motion ----------------------------------------------

class LoopWatcher(Node):
    """Records the loop's messages in arrival order: (topic, stamp ns)."""

    def __init__(self, context, controller):
        super().__init__('loop_watcher', context=context)
        self.controller = controller
        self.events: list[tuple[str, int]] = []
        self.tracking = False            # the controller's last state: in a motion
        self.collections_in_motion = 0
        self.trajectory = self.create_publisher(JointTrajectory, 'planned_trajectory',
                                                LATCHED_QOS)
        for topic in ('plant/joint_states', 'joint_states', 'effort_command'):
            self.create_subscription(JointState, topic, functools.partial(self.record, topic),
                                     LOOP_QOS)
        self.create_subscription(ControllerState, 'controller/state', self.on_state, LOOP_QOS)

    def record(self, topic, msg):
        self.events.append((topic, nanoseconds(msg.header.stamp)))

    def on_state(self, msg):
        self.tracking = msg.tracking

    def on_collection(self, phase, info):
        """Count a collection if the controller's last tick was inside its trajectory (its
        own state, not the /controller/state messages, which arrive a little later)."""
        trajectory, last_ns = self.controller.trajectory, self.controller._last_stamp_ns
        if phase == 'start' and trajectory is not None and last_ns is not None \
                and trajectory.start_time < last_ns * 1e-9 < trajectory.end_time:
            self.collections_in_motion += 1

    def stamps(self, topic):
        return [stamp for name, stamp in self.events if name == topic]


def _nudge(robot, start_ns, positions):
    """A 2 s cubic move of the azimuth by 1 deg, starting at start_ns."""
    msg = JointTrajectory(joint_names=list(robot.joint_names))
    msg.header.stamp = time_msg(start_ns)
    goal = list(positions)
    goal[0] += np.radians(1.0)
    for seconds, point in ((0, positions), (2, goal)):
        msg.points.append(JointTrajectoryPoint(
            positions=[float(value) for value in point], velocities=[0.0] * robot.dof,
            time_from_start=Duration(sec=seconds)))
    return msg


def test_realtime_loop_is_in_phase_and_collects_only_between_motions(robot, ros_context):
    """Each command answers the reading of the plant's state of its own period (stamp for
    stamp, in the order state, reading, command), and no collection starts while the
    controller tracks; the holds before and after the motion collect."""
    options = GraphOptions(mode='realtime', start='navigation',
                           roles=('plant', 'encoder', 'controller'))
    with ArmCommander(robot, options, context=ros_context) as arm:
        plant, controller = arm.nodes['plant'], arm.nodes['controller']
        nodes = [plant, arm.nodes['encoder'], controller]
        # run_node spins the loop's clock, the plant's wall timer, on the
        # SingleThreadedExecutor
        assert [getattr(node, 'wall_clock_loop', False) for node in nodes] == [
            True, False, False]
        assert HEAP.active   # the commander of a realtime graph keeps collections out
        watcher = LoopWatcher(ros_context, controller)
        arm.add_node(watcher)
        gc.callbacks.append(watcher.on_collection)
        try:
            assert arm.spin_until(lambda: len(watcher.stamps('effort_command')) >= 50, 20.0)
            start_ns = watcher.get_clock().now().nanoseconds + 300_000_000
            watcher.trajectory.publish(_nudge(robot, start_ns, plant.plant.positions.copy()))
            assert arm.spin_until(lambda: watcher.tracking, 20.0)
            idle_before = HEAP.idle_collections
            assert arm.spin_until(lambda: not watcher.tracking, 30.0)   # motion over
            in_motion = watcher.collections_in_motion
            assert arm.spin_until(lambda: HEAP.idle_collections > idle_before, 20.0)
        finally:
            gc.callbacks.remove(watcher.on_collection)
    assert not HEAP.active
    assert in_motion == 0 and HEAP.busy_collections == 0

    states, readings = watcher.stamps('plant/joint_states'), watcher.stamps('joint_states')
    commands = watcher.stamps('effort_command')
    assert len(set(commands)) == len(commands)            # one command per period
    assert set(commands) <= set(readings) <= set(states)  # each answers its own period
    assert len(commands) >= len(states) - 2               # all but those still in flight
    order = {event: index for index, event in enumerate(watcher.events)}
    for stamp in commands:
        assert (order[('plant/joint_states', stamp)] < order[('joint_states', stamp)]
                < order[('effort_command', stamp)])


# -- the loop's figures -------------------------------------------------------------------

def test_loop_timing_counts_gaps_latencies_and_brakes():
    from kapvik_bringup.loop_timing import loop_timing

    ms = 1_000_000
    # commands at 0, 10, 20, 50 (two periods missing), 60 ms; readings 1 ms before each
    receipts = [(stamp * ms, (stamp + 1) * ms) for stamp in (0, 10, 20, 50, 60)]
    readings = {stamp * ms: stamp * ms for stamp in (0, 10, 20, 50, 60)}
    states = [stamp * ms for stamp in range(0, 70, 10)]   # the plant ticked throughout
    timing = loop_timing(receipts, readings, [True, False, False, True, False, True],
                         10 * ms, states)
    assert timing.plant_period_max_ms == 10.0 and timing.unanswered_states == 2
    assert timing.commands == 5 and timing.period_max_ms == 30.0
    assert timing.period_max_at_s == 0.05   # the gap ends with the command at 50 ms
    assert timing.period_p50_ms == 10.0
    assert timing.periods_without_command == 2
    assert timing.latency_p50_ms == timing.latency_p99_ms == timing.latency_max_ms == 1.0
    assert timing.receipt_gap_max_ms == 30.0
    # a command held up on its way: its stamp keeps the period, its receipt does not
    late = [(0, ms), (10 * ms, 11 * ms), (20 * ms, 75 * ms), (30 * ms, 76 * ms)]
    held = loop_timing(late, readings | {30 * ms: 30 * ms}, [], 10 * ms)
    assert held.period_max_ms == 10.0 and held.periods_without_command == 0
    assert held.receipt_gap_max_ms == 64.0 and held.latency_max_ms == 55.0
    assert timing.watchdog_brakes == 2     # the first braking is the start, not a brake
    with pytest.raises(ValueError):
        loop_timing(receipts[:1], readings, [], 10 * ms)


def test_sim_gives_the_priority_to_the_realtime_loop_nodes_only():
    from kapvik_bringup.graph import GraphOptions, node_parameters

    realtime = GraphOptions(mode='realtime', realtime_priority=50)
    for role in ('plant', 'encoder', 'controller'):
        assert node_parameters(role, realtime)['realtime_priority'] == 50
        assert 'realtime_priority' not in node_parameters(
            role, GraphOptions(mode='lockstep', realtime_priority=50))
        assert 'realtime_priority' not in node_parameters(role, GraphOptions(mode='realtime'))
    assert 'realtime_priority' not in node_parameters('planner', realtime)
