"""How a planned path is timed: the report's LSPB, or time-optimal (toppra) along the same
via points, then checked as every plan is.

A plan (kapvik_planner.planning.Plan) is the route and its LSPB trajectory. With
time-optimal timing the reference the controller follows is instead the fastest timing of
the straight segments between the route's via points within the joint speed limits and
(1 - torque_margin) of the motor torques, with the payload the arm carries and the slope's
gravity (kapvik_planner.time_optimal). That path is the polyline of the via points, not the
LSPB's (each joint of an LSPB segment has its own blends), so it is checked again: joint,
speed and torque limits (check_feasibility, the torque by the torque model given, which
carries the payload and the attitude) and the clearance at the control rate.

Pure Python and numpy; SI units and radians.
"""

from __future__ import annotations

from dataclasses import dataclass

from kapvik_description import RobotDescription
from kapvik_description.attitude import Attitude
from kapvik_description.model import Payload
from kapvik_planner.clearance import ClearanceChecker
from kapvik_planner.planning import Plan, TorqueModel, check_feasibility
from kapvik_planner.time_optimal import DEFAULT_TORQUE_MARGIN, time_optimal_trajectory
from kapvik_planner.trajectory import SegmentedTrajectory, sample_at_rate

LSPB, TIME_OPTIMAL = 'lspb', 'time_optimal'
TIMINGS = (LSPB, TIME_OPTIMAL)

__all__ = ['LSPB', 'TIMINGS', 'TIME_OPTIMAL', 'Timing', 'timed_reference']


@dataclass(frozen=True)
class Timing:
    """LSPB (the route's own times) or time-optimal with a torque margin."""

    kind: str = LSPB
    torque_margin: float = DEFAULT_TORQUE_MARGIN

    def __post_init__(self) -> None:
        if self.kind not in TIMINGS:
            raise ValueError(f'timing must be one of {TIMINGS}, got {self.kind!r}')
        if not 0.0 <= self.torque_margin < 1.0:
            raise ValueError(f'torque margin must be in [0, 1), got {self.torque_margin}')


def timed_reference(robot: RobotDescription, plan: Plan, timing: Timing, *,
                    torque_model: TorqueModel, payload: Payload | None = None,
                    attitude: Attitude | None = None, checker: ClearanceChecker | None = None,
                    scoop_may_touch_ground: bool = False) -> SegmentedTrajectory:
    """The trajectory the controller follows for the plan: its LSPB, or the time-optimal
    timing of its via points, checked (InfeasibleTrajectory, ClearanceError: ValueErrors)."""
    if timing.kind == LSPB:
        return plan.trajectory
    trajectory = time_optimal_trajectory(robot, plan.trajectory.via_points,
                                         torque_margin=timing.torque_margin, payload=payload,
                                         attitude=attitude)
    violations, _ = check_feasibility(robot, trajectory, torque_model)
    if violations:
        raise violations[0]
    if checker is not None:
        times, (q, _, _) = sample_at_rate(trajectory, robot.control.rate)
        checker.require_clear(times, q, scoop_may_touch_ground=scoop_may_touch_ground,
                              what=f'{plan.route.name}, time-optimal')
    return trajectory
