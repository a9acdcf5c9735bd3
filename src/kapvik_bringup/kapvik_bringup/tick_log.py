"""What a run did, tick by tick, as an observer of the graph received it (pure: messages in,
no rclpy), and the figures a run is judged by: tracking per joint, the loop's timing, the
loads on the drives and the deck, per leg of a mission and in total.

The commander feeds a TickLog from its subscriptions; every message is keyed by its
header stamp (integer ns), so the figures do not depend on when the observer ran.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
import math
import time
from typing import Any

import numpy as np

from kapvik_bringup.loop_timing import LoopTiming, loop_timing
from kapvik_bringup.tracking_metrics import JointMetrics, RunMetrics, tracking_metrics

NANOSECONDS = 1_000_000_000


def stamp_of(msg: Any) -> int:
    """The message's header stamp in ns."""
    stamp = msg.header.stamp
    return int(stamp.sec) * NANOSECONDS + int(stamp.nanosec)


def _duration_ns(duration: Any) -> int:
    return int(duration.sec) * NANOSECONDS + int(duration.nanosec)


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
    """One leg of a mission: from its trajectory's start to the next leg's."""

    name: str
    goal: str
    payload_event: str | None
    metrics: RunMetrics
    loads: LoadSummary
    goal_positions: tuple[float, ...] = ()   # rad

    def as_dict(self, joint_names: Sequence[str]) -> dict[str, object]:
        return {'leg': self.name, 'goal': self.goal, 'payload_event': self.payload_event,
                'goal_positions': list(self.goal_positions),
                **self.metrics.as_dict(), 'loads': self.loads.as_dict(joint_names)}

    @property
    def final_positions(self) -> tuple[float, ...]:
        """rad: the true positions at the leg's last tick (its goal less its final error)."""
        return tuple(goal - math.radians(joint.final_error_deg)
                     for goal, joint in zip(self.goal_positions, self.metrics.joints,
                                            strict=True))


@dataclass(frozen=True)
class LegSpec:
    """What a leg was asked: its name, goal (name or description) and goal positions."""

    name: str
    goal: str
    goal_positions: tuple[float, ...]
    payload_event: str | None = None


@dataclass
class TickLog:
    """Per control tick: the true state, the controller's reference, saturation, loads;
    the trajectories published; when readings and commands arrived (realtime timing)."""

    joint_names: tuple[str, ...]
    rate: float                                    # Hz, the control rate
    true_by_stamp: dict[int, tuple[list[float], list[float]]] = field(default_factory=dict)
    reference_by_stamp: dict[int, list[float]] = field(default_factory=dict)
    saturated_by_stamp: dict[int, list[bool]] = field(default_factory=dict)
    power_by_stamp: dict[int, tuple[list[float], ...]] = field(default_factory=dict)
    wrench_by_stamp: dict[int, tuple[float, float]] = field(default_factory=dict)
    payload_events: list[tuple[int, float]] = field(default_factory=list)   # stamp, kg
    # each trajectory published: (start ns, end ns); a new one per motion, preemption, stop
    trajectories: list[tuple[int, int]] = field(default_factory=list)
    trajectory_ends: list[tuple[float, ...]] = field(default_factory=list)   # rad, last points
    # the end (ns) of each planner trajectory the controller reported following
    followed_ends: list[int] = field(default_factory=list)
    braking: list[bool] = field(default_factory=list)
    reading_receipts: dict[int, int] = field(default_factory=dict)    # stamp -> wall ns
    command_receipts: list[tuple[int, int]] = field(default_factory=list)
    latest_true_ns: int = -1
    latest_reference_ns: int = -1

    # -- messages in ------------------------------------------------------------------------
    def on_true_state(self, msg: Any) -> None:
        stamp = stamp_of(msg)
        self.true_by_stamp[stamp] = (list(msg.position), list(msg.effort))
        self.latest_true_ns = max(self.latest_true_ns, stamp)

    def on_controller_state(self, msg: Any) -> None:
        stamp = stamp_of(msg)
        self.reference_by_stamp[stamp] = list(msg.reference_position)
        self.latest_reference_ns = max(self.latest_reference_ns, stamp)

    def on_plant_status(self, msg: Any) -> None:
        self.saturated_by_stamp[stamp_of(msg)] = list(msg.saturated)
        self.braking.append(bool(msg.braking))

    def on_reading(self, msg: Any) -> None:
        self.reading_receipts[stamp_of(msg)] = time.monotonic_ns()

    def on_command(self, msg: Any) -> None:
        self.command_receipts.append((stamp_of(msg), time.monotonic_ns()))

    def on_power(self, msg: Any) -> None:
        self.power_by_stamp[stamp_of(msg)] = (
            list(msg.positive_work), list(msg.net_work), list(msg.power), list(msg.current))

    def on_wrench(self, msg: Any) -> None:
        force, moment = msg.wrench.force, msg.wrench.torque
        self.wrench_by_stamp[stamp_of(msg)] = (
            math.sqrt(force.x ** 2 + force.y ** 2 + force.z ** 2),
            math.sqrt(moment.x ** 2 + moment.y ** 2 + moment.z ** 2))

    def on_reference_owner(self, msg: Any) -> None:
        if msg.source == 'planner' and msg.moving:
            end = msg.trajectory_end
            self.followed_ends.append(int(end.sec) * NANOSECONDS + int(end.nanosec))

    def follows(self, end_ns: int) -> bool:
        """The controller has reported following a planner trajectory ending at end_ns (to
        the microsecond: it reports the end as float seconds)."""
        return any(abs(end - end_ns) < 1_000 for end in self.followed_ends)

    def on_payload(self, msg: Any) -> None:
        self.payload_events.append((stamp_of(msg), float(msg.mass) if msg.attached else 0.0))

    def on_trajectory(self, msg: Any) -> None:
        if msg.points:
            start, last = stamp_of(msg), msg.points[-1]
            self.trajectories.append((start, start + _duration_ns(last.time_from_start)))
            order = [list(msg.joint_names).index(name) for name in self.joint_names]
            self.trajectory_ends.append(tuple(float(last.positions[index]) for index in order))

    # -- where the run is -------------------------------------------------------------------
    @property
    def ticks(self) -> int:
        return len(self.true_by_stamp)

    def reached(self, stamp_ns: int) -> bool:
        """The true state and the controller's state of the tick stamped stamp_ns (or of a
        later one) have both arrived: that tick is complete in the figures."""
        return min(self.latest_true_ns, self.latest_reference_ns) >= stamp_ns

    # -- figures ----------------------------------------------------------------------------
    def complete_stamps(self, *, loads: bool = False) -> list[int]:
        """Stamps of the ticks with a true state and a reference (and loads, if asked)."""
        stamps = set(self.true_by_stamp) & set(self.reference_by_stamp)
        if loads:
            stamps &= set(self.power_by_stamp) & set(self.wrench_by_stamp)
        return sorted(stamps)

    def metrics(self, goal: Sequence[float], wall_duration: float,
                stamps: Sequence[int] | None = None) -> RunMetrics:
        """Tracking metrics over stamps (default: every complete tick)."""
        stamps = self.complete_stamps() if stamps is None else stamps
        if not stamps:
            raise ValueError('no control tick was recorded: is the controller running?')
        dof = len(self.joint_names)
        return tracking_metrics(
            self.joint_names, np.array(stamps) / NANOSECONDS,
            np.array([self.reference_by_stamp[stamp] for stamp in stamps]),
            np.array([self.true_by_stamp[stamp][0] for stamp in stamps]),
            np.array([self.true_by_stamp[stamp][1] for stamp in stamps]),
            np.array([self.saturated_by_stamp.get(stamp, [False] * dof) for stamp in stamps]),
            goal, wall_duration=wall_duration)

    def loop_timing(self) -> LoopTiming | None:
        """Realtime: the loop's timing as received (None before two commands)."""
        if len(self.command_receipts) < 2:
            return None
        return loop_timing(self.command_receipts, self.reading_receipts, self.braking,
                           round(NANOSECONDS / self.rate), list(self.true_by_stamp))

    def loads(self, stamps: Sequence[int]) -> LoadSummary:
        """The loads over stamps (ticks with loads, in order)."""
        first, last = self.power_by_stamp[stamps[0]], self.power_by_stamp[stamps[-1]]
        power = np.array([self.power_by_stamp[stamp][2] for stamp in stamps])
        current = np.array([self.power_by_stamp[stamp][3] for stamp in stamps])
        wrench = np.array([self.wrench_by_stamp[stamp] for stamp in stamps])
        # the events come at the legs' ends: a stretch carries what the tool held at its start
        carried = [mass for stamp, mass in self.payload_events if stamp <= stamps[0]]
        return LoadSummary(
            positive_work=tuple((np.array(last[0]) - first[0]).tolist()),
            net_work=tuple((np.array(last[1]) - first[1]).tolist()),
            peak_power=tuple(np.abs(power).max(axis=0).tolist()),
            peak_current=tuple(current.max(axis=0).tolist()),
            peak_base_force=float(wrench[:, 0].max()),
            peak_base_moment=float(wrench[:, 1].max()),
            payload_mass=carried[-1] if carried else 0.0)

    def leg_results(self, legs: Sequence[LegSpec], wall_duration: float,
                    first_trajectory: int = 0) -> list[LegResult]:
        """Each leg from its trajectory's start to the next one's (the last: to the end),
        the legs' trajectories being those published from index first_trajectory on."""
        stamps = self.complete_stamps(loads=True)
        if not stamps:
            raise ValueError('no control tick was recorded: is the controller running?')
        starts = [start for start, _ in self.trajectories[first_trajectory:]][:len(legs)]
        results = []
        for index, (leg, start) in enumerate(zip(legs, starts, strict=False)):
            end = starts[index + 1] if index + 1 < len(starts) else stamps[-1] + 1
            window = [stamp for stamp in stamps if start <= stamp < end]
            if len(window) < 2:
                continue
            metrics = self.metrics(leg.goal_positions,
                                   wall_duration * len(window) / len(stamps), window)
            results.append(LegResult(name=leg.name, goal=leg.goal,
                                     payload_event=leg.payload_event, metrics=metrics,
                                     loads=self.loads(window),
                                     goal_positions=leg.goal_positions))
        return results


def total_metrics(legs: Sequence[LegResult]) -> RunMetrics:
    """The legs' metrics together: largest errors, RMS over all their counted ticks."""
    joints = []
    for index, first in enumerate(legs[0].metrics.joints):
        per_leg = [leg.metrics.joints[index] for leg in legs]
        counts = [max(leg.metrics.ticks - round(leg.metrics.settle_time * 100), 1)
                  for leg in legs]
        mean_square = sum(count * joint.rms_error_deg ** 2
                          for count, joint in zip(counts, per_leg, strict=True)) / sum(counts)
        joints.append(JointMetrics(
            name=first.name, max_error_deg=max(joint.max_error_deg for joint in per_leg),
            rms_error_deg=math.sqrt(mean_square), final_error_deg=per_leg[-1].final_error_deg,
            max_torque=max(joint.max_torque for joint in per_leg),
            saturations=sum(joint.saturations for joint in per_leg)))
    return RunMetrics(joints=tuple(joints), ticks=sum(leg.metrics.ticks for leg in legs),
                      sim_duration=sum(leg.metrics.sim_duration for leg in legs),
                      wall_duration=sum(leg.metrics.wall_duration for leg in legs),
                      settle_time=legs[0].metrics.settle_time)


def total_loads(legs: Sequence[LegResult]) -> LoadSummary:
    """The legs' loads together: work summed, peaks the largest."""
    loads = [leg.loads for leg in legs]

    def column_sum(values: list[tuple[float, ...]]) -> tuple[float, ...]:
        return tuple(np.sum(values, axis=0).tolist())

    def column_max(values: list[tuple[float, ...]]) -> tuple[float, ...]:
        return tuple(np.max(values, axis=0).tolist())

    return LoadSummary(
        positive_work=column_sum([load.positive_work for load in loads]),
        net_work=column_sum([load.net_work for load in loads]),
        peak_power=column_max([load.peak_power for load in loads]),
        peak_current=column_max([load.peak_current for load in loads]),
        peak_base_force=max(load.peak_base_force for load in loads),
        peak_base_moment=max(load.peak_base_moment for load in loads),
        payload_mass=max(load.payload_mass for load in loads))
