"""`kapvik sim <mission>`: a described mission on the simulated graph, per leg and in total.

The graph is sim.py's (description, plant, encoder, controller, planner, recorder); the
runner sends the planner's `run_mission` goal and keeps, per control tick, the true state,
the controller's reference, the plant's power and work (/plant/power), the base wrench
(/arm/base_wrench) and the payload (/plant/payload). A leg is the time from its
trajectory's start to the next leg's start (the last: to the end of the run); its tracking
metrics count from 1 s after its start (tracking_metrics' settle time).

Lockstep: the goal is sent while the plant is paused (the planner plans and checks every
leg then), then the run goes on until the mission's result and 3 s of hold. The legs start
when the planner sees the previous one settled, on its 0.1 s monitor of the simulated
clock: the runs are reproducible to that monitor's tick, not bit for bit as single
scenarios are (those pause at fixed simulated times).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import dataclasses
from dataclasses import dataclass
import math
import time
from typing import Any

import numpy as np

from kapvik_bringup import sim
from kapvik_bringup.tracking_metrics import JointMetrics, RunMetrics, tracking_metrics
from kapvik_common.stamps import nanoseconds
from kapvik_description import RobotDescription
from kapvik_description.model import Mission


@dataclass(frozen=True)
class LoadSummary:
    """The drives and the deck over a stretch of the run, per joint where it says so."""

    positive_work: tuple[float, ...]   # J, integral of max(tau qd, 0)
    net_work: tuple[float, ...]        # J, integral of tau qd
    peak_power: tuple[float, ...]      # W, largest |tau qd|
    peak_current: tuple[float, ...]    # A, largest |tau| / (G k_t)
    peak_base_force: float             # N, largest |F| on the deck
    peak_base_moment: float            # N m, largest |M| on the deck (about the arm base)
    payload_mass: float                # kg carried (a leg: at its start; a total: largest)

    def as_dict(self, joint_names: Sequence[str]) -> dict[str, object]:
        def per_joint(values: tuple[float, ...]) -> dict[str, float]:
            return dict(zip(joint_names, values, strict=True))

        return {'positive_work_j': per_joint(self.positive_work),
                'net_work_j': per_joint(self.net_work),
                'total_positive_work_j': math.fsum(self.positive_work),
                'total_net_work_j': math.fsum(self.net_work),
                'peak_power_w': per_joint(self.peak_power),
                'peak_current_a': per_joint(self.peak_current),
                'peak_base_force_n': self.peak_base_force,
                'peak_base_moment_nm': self.peak_base_moment,
                'payload_mass_kg': self.payload_mass}


@dataclass(frozen=True)
class LegResult:
    name: str
    goal: str
    payload_event: str | None
    metrics: RunMetrics
    loads: LoadSummary

    def as_dict(self, joint_names: Sequence[str]) -> dict[str, object]:
        return {'leg': self.name, 'goal': self.goal, 'payload_event': self.payload_event,
                **self.metrics.as_dict(), 'loads': self.loads.as_dict(joint_names)}


@dataclass(frozen=True)
class MissionResult(sim.ScenarioResult):
    legs: tuple[LegResult, ...] = ()
    loads: LoadSummary | None = None
    joint_names: tuple[str, ...] = ()

    def as_dict(self) -> dict[str, object]:
        result = super().as_dict()
        result['legs'] = [leg.as_dict(self.joint_names) for leg in self.legs]
        if self.loads is not None:
            result['loads'] = self.loads.as_dict(self.joint_names)
        return result


class _MissionSupervisor(sim._Supervisor):
    """sim's supervisor plus the loads, the payload, the legs' trajectories and the
    mission action."""

    def __init__(self, node: Any, robot: RobotDescription) -> None:
        super().__init__(node, robot)
        from geometry_msgs.msg import WrenchStamped
        from rclpy.action import ActionClient
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from trajectory_msgs.msg import JointTrajectory

        from kapvik_common.intra_process import create_subscription
        from kapvik_common.qos import LATCHED_QOS
        from kapvik_interfaces.action import RunMission
        from kapvik_interfaces.msg import JointPower, Payload

        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.power_by_stamp: dict[int, tuple[list[float], ...]] = {}
        self.wrench_by_stamp: dict[int, tuple[float, float]] = {}
        self.payload_events: list[tuple[int, float]] = []   # (stamp, mass; 0: none)
        self.leg_starts: list[int] = []                     # ns, each trajectory's start
        create_subscription(node, JointPower, 'plant/power', self.on_power, qos)
        create_subscription(node, WrenchStamped, 'arm/base_wrench', self.on_wrench, qos)
        node.create_subscription(Payload, 'plant/payload', self.on_payload, LATCHED_QOS)
        node.create_subscription(JointTrajectory, 'planned_trajectory', self.on_leg,
                                 LATCHED_QOS)
        self.mission_client = ActionClient(node, RunMission, 'run_mission')
        self.mission_goal = RunMission.Goal

    def on_power(self, msg: Any) -> None:
        self.power_by_stamp[self._stamp(msg)] = (
            list(msg.positive_work), list(msg.net_work), list(msg.power), list(msg.current))

    def on_wrench(self, msg: Any) -> None:
        force, moment = msg.wrench.force, msg.wrench.torque
        self.wrench_by_stamp[self._stamp(msg)] = (
            math.sqrt(force.x ** 2 + force.y ** 2 + force.z ** 2),
            math.sqrt(moment.x ** 2 + moment.y ** 2 + moment.z ** 2))

    def on_payload(self, msg: Any) -> None:
        self.payload_events.append((self._stamp(msg), float(msg.mass) if msg.attached else 0.0))

    def on_leg(self, msg: Any) -> None:
        if msg.points:
            self.leg_starts.append(nanoseconds(msg.header.stamp))

    def leg_results(self, mission: Mission, wall: float) -> list[LegResult]:
        stamps = sorted(set(self.true_by_stamp) & set(self.reference_by_stamp)
                        & set(self.power_by_stamp) & set(self.wrench_by_stamp))
        if not stamps:
            raise sim.SimError('no control tick was recorded: is the controller running?')
        times = np.array(stamps, dtype=np.int64)
        starts = self.leg_starts[:len(mission.legs)]
        results = []
        for index, (leg, start) in enumerate(zip(mission.legs, starts, strict=False)):
            end = starts[index + 1] if index + 1 < len(starts) else int(times[-1]) + 1
            window = [stamp for stamp in stamps if start <= stamp < end]
            if len(window) < 2:
                continue
            metrics = self._metrics(window, self.robot.configuration(leg.goal).positions,
                                    wall * len(window) / len(stamps))
            results.append(LegResult(name=leg.name, goal=leg.goal,
                                     payload_event=leg.payload_event, metrics=metrics,
                                     loads=self._loads(window)))
        return results

    def _metrics(self, window: list[int], goal: Sequence[float], wall: float) -> RunMetrics:
        dof = self.robot.dof
        return tracking_metrics(
            self.robot.joint_names, np.array(window) * 1e-9,
            np.array([self.reference_by_stamp[stamp] for stamp in window]),
            np.array([self.true_by_stamp[stamp][0] for stamp in window]),
            np.array([self.true_by_stamp[stamp][1] for stamp in window]),
            np.array([self.saturated_by_stamp.get(stamp, [False] * dof) for stamp in window]),
            goal, wall_duration=wall)

    def _loads(self, window: list[int]) -> LoadSummary:
        first, last = self.power_by_stamp[window[0]], self.power_by_stamp[window[-1]]
        power = np.array([self.power_by_stamp[stamp][2] for stamp in window])
        current = np.array([self.power_by_stamp[stamp][3] for stamp in window])
        wrench = np.array([self.wrench_by_stamp[stamp] for stamp in window])
        # the events come at the legs' ends: a leg carries what the tool held at its start
        carried = [mass for stamp, mass in self.payload_events if stamp <= window[0]]
        return LoadSummary(
            positive_work=tuple((np.array(last[0]) - first[0]).tolist()),
            net_work=tuple((np.array(last[1]) - first[1]).tolist()),
            peak_power=tuple(np.abs(power).max(axis=0).tolist()),
            peak_current=tuple(current.max(axis=0).tolist()),
            peak_base_force=float(wrench[:, 0].max()),
            peak_base_moment=float(wrench[:, 1].max()),
            payload_mass=carried[-1] if carried else 0.0)


def total_metrics(legs: Sequence[LegResult]) -> RunMetrics:
    """The legs' metrics together: largest errors, RMS over all their counted ticks."""
    joints = []
    for index, name in enumerate(legs[0].metrics.joints[i].name
                                 for i in range(len(legs[0].metrics.joints))):
        per_leg = [leg.metrics.joints[index] for leg in legs]
        counts = [max(leg.metrics.ticks - round(leg.metrics.settle_time * 100), 1)
                  for leg in legs]
        mean_square = sum(count * joint.rms_error_deg ** 2
                          for count, joint in zip(counts, per_leg, strict=True)) / sum(counts)
        joints.append(JointMetrics(
            name=name, max_error_deg=max(joint.max_error_deg for joint in per_leg),
            rms_error_deg=math.sqrt(mean_square), final_error_deg=per_leg[-1].final_error_deg,
            max_torque=max(joint.max_torque for joint in per_leg),
            saturations=sum(joint.saturations for joint in per_leg)))
    return RunMetrics(joints=tuple(joints), ticks=sum(leg.metrics.ticks for leg in legs),
                      sim_duration=sum(leg.metrics.sim_duration for leg in legs),
                      wall_duration=sum(leg.metrics.wall_duration for leg in legs),
                      settle_time=legs[0].metrics.settle_time)


def total_loads(legs: Sequence[LegResult]) -> LoadSummary:
    def column_sum(values: list[tuple[float, ...]]) -> tuple[float, ...]:
        return tuple(np.sum(values, axis=0).tolist())

    def column_max(values: list[tuple[float, ...]]) -> tuple[float, ...]:
        return tuple(np.max(values, axis=0).tolist())

    loads = [leg.loads for leg in legs]
    return LoadSummary(
        positive_work=column_sum([load.positive_work for load in loads]),
        net_work=column_sum([load.net_work for load in loads]),
        peak_power=column_max([load.peak_power for load in loads]),
        peak_current=column_max([load.peak_current for load in loads]),
        peak_base_force=max(load.peak_base_force for load in loads),
        peak_base_moment=max(load.peak_base_moment for load in loads),
        payload_mass=max(load.payload_mass for load in loads))


def run_mission(robot: RobotDescription, mission: Mission, options: sim.SimOptions
                ) -> MissionResult:
    """Run the mission on a fresh graph; per-leg and total metrics and loads."""
    from kapvik_planner.planning import plan_between

    first = plan_between(robot, mission.legs[0].start, mission.legs[0].goal).route
    def drive(executor: Any, supervisor: Any, say: Callable[[str], None]) -> Any:
        return _drive_mission(executor, supervisor, mission, options, say)

    # the loads are the point
    options = dataclasses.replace(options, publish_loads=True, mission=True)
    wall_start = time.monotonic()
    supervisor, result = sim.run_graph(robot, first, options, drive, _MissionSupervisor)
    wall = time.monotonic() - wall_start
    legs = supervisor.leg_results(mission, wall)
    if not legs:
        raise sim.SimError(f'{mission.name}: no leg ran ({result.message})')
    return MissionResult(scenario=mission.name, success=bool(result.success),
                         message=result.message, metrics=total_metrics(legs), bag=options.bag,
                         legs=tuple(legs), loads=total_loads(legs),
                         joint_names=robot.joint_names)


def _drive_mission(executor: Any, supervisor: _MissionSupervisor, mission: Mission,
                   options: sim.SimOptions, say: Callable[[str], None]) -> Any:
    lockstep = options.mode == 'lockstep'
    sim._spin_until(executor, supervisor.mission_client.server_is_ready, 60.0,
                    'the planner mission server')
    if lockstep:   # half a second of readings at rest for the planner, then pause
        sim.run_plant(executor, supervisor.node, sim.GOAL_TIME_NS)
    sim._spin_until(executor, (lambda: supervisor.reached(sim.GOAL_TIME_NS)) if lockstep
                    else (lambda: supervisor.ready_at(mission.start)), 60.0,
                    'the first control ticks' if lockstep
                    else f'the planner to see the arm at rest at {mission.start!r}')
    feedback: list[Any] = []
    future = supervisor.mission_client.send_goal_async(
        supervisor.mission_goal(mission=mission.name),
        feedback_callback=lambda message: feedback.append(message.feedback))
    sim._spin_until(executor, future.done, 60.0, 'the planner to answer the mission goal')
    goal_handle = future.result()
    if not goal_handle.accepted:
        raise sim.SimError(f'the planner refused the mission {mission.name!r}')
    result_future = goal_handle.get_result_async()
    if lockstep:
        # the planner plans and checks every leg while the plant is paused, then runs on
        sim._spin_until(executor, lambda: bool(supervisor.leg_starts) or result_future.done(),
                        120.0, 'the first leg')
        sim.run_plant(executor, supervisor.node, 0)
    say(f'{mission.name}: running {len(mission.legs)} legs')
    deadline = time.monotonic() + options.timeout
    reported = -1
    while not result_future.done():
        if time.monotonic() > deadline:
            raise sim.SimError(f'{mission.name} did not finish within {options.timeout:.0f} s')
        executor.spin_once(timeout_sec=0.05)
        if feedback and feedback[-1].leg_index != reported:
            reported = feedback[-1].leg_index
            say(f'{mission.name}: leg {reported + 1}/{feedback[-1].leg_count} '
                f'{feedback[-1].leg_name}')
    ticks = len(supervisor.true_by_stamp)
    sim._spin_until(executor, lambda: len(supervisor.true_by_stamp) >= ticks
                    + sim.SETTLE_HOLD_TICKS, 60.0, 'the arm to hold at the end')
    return result_future.result().result
