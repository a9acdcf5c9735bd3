"""Plans between named configurations: routes, segment times, validation before motion.

A plan follows the described route of an ordered pair of configurations (or the reverse of
the pair's route, robot.route); for a pair without one it builds the default route:

    fold    the joints that have a transit value (planning.transit_configuration: shoulder
            and elbow, q2 = q3 = 0, the arm upright and folded, clear of the deck) move to it
            one at a time, from the base outwards: shoulder, then elbow;
    turn    the joints without one (azimuth, wrist) move together to their goal values
            while the arm is folded;
    unfold  the transit joints move to their goal values one at a time, from the tip
            inwards: elbow, then shoulder.

Segments in which nothing would move are dropped. This is the report's own route 5a
(stowage -> navigation) generalised: applied to that pair it gives the report's via points.
Each default segment takes planning.segment_time_margin times the shortest time that both
eq. 18 and the joint speed limit allow, rounded up to whole seconds.

Validation before anything moves, on the trajectory sampled at the control rate (plus
every via point): eq. 18 for every joint and segment (when the trajectory is built), the
joint limits along the whole path, the joint speed limits (exact cruise speeds) and the
joint torque the path needs by inverse dynamics against tau_m G. A failure raises
InfeasibleTrajectory naming the joint, the segment, the quantity, needed and available.

Pure Python and numpy; SI units and radians.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
import math
from typing import Any, cast

import numpy as np
import numpy.typing as npt

from kapvik_description import RobotDescription, Route
from kapvik_description.model import Payload
from kapvik_planner.lspb import duration_for_peak_velocity
from kapvik_planner.trajectory import (
    InfeasibleTrajectory,
    LspbTrajectory,
    SegmentedTrajectory,
    sample_at_rate,
    sample_times,
)

FloatArray = npt.NDArray[np.float64]
# (q, qd, qdd) of one state -> tau, N m. A model that also has rows(q, qd, qdd) for (n, dof)
# arrays is checked in one call for a whole sampled trajectory (dynamics_torque_model does).
TorqueModel = Callable[[FloatArray, FloatArray, FloatArray], npt.ArrayLike]

__all__ = [
    'InfeasibleTrajectory', 'Plan', 'TorqueModel', 'check_feasibility', 'check_surroundings',
    'default_route',
    'dynamics_torque_model', 'plan_between', 'plan_route', 'plan_to_configuration',
    'torque_model_with_payload',
]

LIMIT_TOLERANCE = 1e-9        # rad, rad/s, N m: rounding slack on every limit
QUANTITY_ORDER = ('acceleration', 'position', 'velocity', 'torque')
DEFAULT_ROUTE_SOURCE = ('default route: fold shoulder then elbow to the transit pose, turn '
                        'azimuth and wrist, unfold elbow then shoulder '
                        '(planning.transit_configuration)')


@dataclass(frozen=True, eq=False)
class Plan:
    """A validated motion: the route, its LSPB trajectory and what it needs of the arm."""

    route: Route
    trajectory: LspbTrajectory
    acceleration_scale: float       # fraction of robot.max_accelerations used in the blends
    duration_scale: float           # the route's segment times were multiplied by this
    peak_torques: FloatArray        # N m, largest |tau| per joint along the sampled path
    violations: tuple[InfeasibleTrajectory, ...] = ()

    @property
    def feasible(self) -> bool:
        """True when no limit is exceeded (plan_route raises unless asked to keep them)."""
        return not self.violations

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.trajectory.joint_names

    @property
    def duration(self) -> float:
        """s."""
        return self.trajectory.duration

    @property
    def segment_times(self) -> FloatArray:
        """s, one per segment, after duration_scale."""
        return self.trajectory.segment_times

    @property
    def blend_times(self) -> FloatArray:
        """tc per segment and joint, s, (n_segments, dof)."""
        return self.trajectory.blend_times

    @property
    def accelerations(self) -> FloatArray:
        """Blend acceleration magnitude per joint, rad/s^2."""
        first_segment: FloatArray = self.trajectory.accelerations[0]
        return first_segment

    @property
    def peak_velocities(self) -> FloatArray:
        return self.trajectory.peak_velocities

    @property
    def peak_accelerations(self) -> FloatArray:
        return self.trajectory.peak_accelerations

    def sample_at_rate(self, rate: float
                       ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(times, q, qd, qdd) at 0, 1/rate, ... up to and including the end."""
        times, (q, qd, qdd) = sample_at_rate(self.trajectory, rate)
        return times, q, qd, qdd


class _DynamicsTorqueModel:
    """kapvik_dynamics' inverse dynamics of the arm, for one state or for rows of states."""

    def __init__(self, robot: RobotDescription) -> None:
        from kapvik_dynamics.dynamics import ArmDynamics

        self.robot = robot
        dynamics = ArmDynamics(robot)
        self._one, self.rows = dynamics.inverse_dynamics, dynamics.inverse_dynamics_rows

    def __call__(self, q: FloatArray, qd: FloatArray, qdd: FloatArray) -> FloatArray:
        return self._one(q, qd, qdd)

    def with_payload(self, payload: Payload | None) -> _DynamicsTorqueModel:
        """The same arm (and attitude) with payload in the scoop instead."""
        return _DynamicsTorqueModel(self.robot.with_payload(payload))


def dynamics_torque_model(robot: RobotDescription) -> TorqueModel:
    """The joint torque a state needs: kapvik_dynamics' inverse dynamics of the arm (the
    robot's payload and attitude); its with_payload(payload) is that of another load."""
    return _DynamicsTorqueModel(robot)


def torque_model_with_payload(torque_model: TorqueModel, payload: Payload | None
                              ) -> TorqueModel:
    """torque_model carrying payload: its with_payload where it has one (dynamics_torque_model
    does), else the model itself (a model of its own knows what it carries)."""
    with_payload = getattr(torque_model, 'with_payload', None)
    return torque_model if with_payload is None else cast(TorqueModel, with_payload(payload))


def plan_route(robot: RobotDescription, route: Route, *,
               acceleration_scale: float | None = None, duration_scale: float = 1.0,
               torque_model: TorqueModel | None = None,
               start_positions: Sequence[float] | FloatArray | None = None,
               require_feasible: bool = True) -> Plan:
    """Plan and validate a route.

    acceleration_scale: fraction of robot.max_accelerations (default: the route's own).
    duration_scale: multiplies every segment time (> 0).
    torque_model: (q, qd, qdd) -> tau in N m (default: dynamics_torque_model(robot)).
    start_positions: start here instead of the route's first via point (the measured arm).
    require_feasible: raise InfeasibleTrajectory on the first limit exceeded; with False,
        return the plan with its violations (eq. 18 still raises: no LSPB exists then).
    """
    scale = route.acceleration_scale if acceleration_scale is None else acceleration_scale
    _require_positive(scale, 'acceleration scale')
    _require_positive(duration_scale, 'duration scale')
    via_points = np.array(route.via_points, dtype=float)
    if via_points.ndim != 2 or via_points.shape[1] != robot.dof:
        raise ValueError(f'route {route.name!r}: via points must have {robot.dof} joint values '
                         f'each, got shape {via_points.shape}')
    if start_positions is not None:
        via_points[0] = _joint_vector(robot, start_positions, 'start positions')
    trajectory = LspbTrajectory(
        via_points=via_points,
        segment_times=np.asarray(route.segment_times, dtype=float) * duration_scale,
        accelerations=robot.max_accelerations * scale,
        joint_names=robot.joint_names)
    model = dynamics_torque_model(robot) if torque_model is None else torque_model
    violations, peak_torques = check_feasibility(robot, trajectory, model)
    if violations and require_feasible:
        raise violations[0]
    return Plan(route=route, trajectory=trajectory, acceleration_scale=scale,
                duration_scale=duration_scale, peak_torques=peak_torques,
                violations=tuple(violations))


def plan_between(robot: RobotDescription, start: str, goal: str, *,
                 acceleration_scale: float | None = None, duration_scale: float = 1.0,
                 torque_model: TorqueModel | None = None,
                 start_positions: Sequence[float] | FloatArray | None = None,
                 require_feasible: bool = True) -> Plan:
    """Plan from one named configuration to another (described route, else the default)."""
    start_config = robot.configuration(start)
    goal_config = robot.configuration(goal)
    if start == goal:
        raise ValueError(f'start and goal are both {start!r}: there is nothing to plan')
    route = robot.route(start, goal)
    if route is None:
        route = default_route(robot, start_config.positions, goal_config.positions,
                              start=start, goal=goal, acceleration_scale=acceleration_scale)
    return plan_route(robot, route, acceleration_scale=acceleration_scale,
                      duration_scale=duration_scale, torque_model=torque_model,
                      start_positions=start_positions, require_feasible=require_feasible)


def plan_to_configuration(robot: RobotDescription, start_positions: Sequence[float] | FloatArray,
                          goal: str, *, acceleration_scale: float | None = None,
                          duration_scale: float = 1.0, torque_model: TorqueModel | None = None,
                          start_name: str = '') -> Plan:
    """Plan from any joint positions (e.g. a via point) to a named configuration.

    A start that is a named configuration (exactly, as a via point of a route is) uses
    plan_between; any other start uses the default route.
    """
    start = _joint_vector(robot, start_positions, 'start positions')
    goal_config = robot.configuration(goal)
    for config in robot.configurations:
        if config.name != goal and np.allclose(start, config.positions, rtol=0.0, atol=1e-12):
            return plan_between(robot, config.name, goal, acceleration_scale=acceleration_scale,
                                duration_scale=duration_scale, torque_model=torque_model)
    route = default_route(robot, start, goal_config.positions, start=start_name or 'via_point',
                          goal=goal, acceleration_scale=acceleration_scale)
    return plan_route(robot, route, duration_scale=duration_scale, torque_model=torque_model)


def default_route(robot: RobotDescription, start_positions: Sequence[float] | FloatArray,
                  goal_positions: Sequence[float] | FloatArray, *, start: str = 'start',
                  goal: str = 'goal', acceleration_scale: float | None = None) -> Route:
    """The fold-turn-unfold route of the module docstring, with feasible whole-second times."""
    start_q = _joint_vector(robot, start_positions, 'start positions')
    goal_q = _joint_vector(robot, goal_positions, 'goal positions')
    scale = robot.planning.default_acceleration_scale if acceleration_scale is None \
        else acceleration_scale
    _require_positive(scale, 'acceleration scale')
    transit = robot.planning.transit_configuration
    transit_joints = [index for index, value in enumerate(transit) if value is not None]
    points = [start_q]
    current = start_q.copy()
    for joint in transit_joints:                      # fold, from the base outwards
        current[joint] = transit[joint]
        points.append(current.copy())
    for joint, value in enumerate(transit):           # turn the others while folded
        if value is None:
            current[joint] = goal_q[joint]
    points.append(current.copy())
    for joint in reversed(transit_joints):            # unfold, from the tip inwards
        current[joint] = goal_q[joint]
        points.append(current.copy())
    via_points = [points[0]]
    for point in points[1:]:
        if np.any(point != via_points[-1]):
            via_points.append(point)
    if len(via_points) < 2:
        raise ValueError(f'{start} and {goal} are the same joint positions: nothing to plan')
    accelerations = robot.max_accelerations * scale
    margin = robot.planning.segment_time_margin
    times = []
    for before, after in zip(via_points[:-1], via_points[1:], strict=True):
        shortest = max(duration_for_peak_velocity(distance, acceleration, limit)
                       for distance, acceleration, limit
                       in zip(after - before, accelerations, robot.velocity_limits,
                              strict=True))
        times.append(float(max(1, math.ceil(margin * shortest - 1e-9))))
    return Route(name=f'{start}_to_{goal}', start=start, goal=goal,
                 via_points=tuple(tuple(float(value) for value in point) for point in via_points),
                 segment_times=tuple(times), acceleration_scale=scale,
                 source=DEFAULT_ROUTE_SOURCE)


def check_feasibility(robot: RobotDescription, trajectory: SegmentedTrajectory,
                      torque_model: TorqueModel, rate: float | None = None
                      ) -> tuple[list[InfeasibleTrajectory], FloatArray]:
    """Every limit the trajectory exceeds (earliest segment first) and the peak |tau| per joint.

    Positions and torques are checked on the trajectory sampled at rate (default: the
    control rate) plus every via point; speeds exactly (the cruise speed of each segment).
    One entry per joint and quantity: the first segment that exceeds it, with the worst
    value needed in that segment.
    """
    if trajectory.dof != robot.dof:
        raise ValueError(f'the trajectory has {trajectory.dof} joints, the robot {robot.dof}')
    times = np.union1d(sample_times(trajectory.duration, robot.control.rate if rate is None
                                    else rate), trajectory.segment_boundaries)
    q, qd, qdd = trajectory.sample(times)
    segments = trajectory.segment_index(times)
    names = robot.joint_names
    violations: list[InfeasibleTrajectory] = []
    for joint in range(robot.dof):
        path = q[:, joint]
        lower, upper = robot.lower_limits[joint], robot.upper_limits[joint]
        for side, limit, excess in (('lower', lower, lower - path),
                                    ('upper', upper, path - upper)):
            bad = np.flatnonzero(excess > LIMIT_TOLERANCE)
            if bad.size:
                segment = int(segments[bad[0]])
                in_segment = path[segments == segment]
                reached = in_segment.min() if side == 'lower' else in_segment.max()
                violations.append(InfeasibleTrajectory(
                    names[joint], segment, 'position', float(reached), float(limit),
                    f'the path crosses the {side} joint limit'))
        speeds = trajectory.segment_peak_velocities[:, joint]
        too_fast = np.flatnonzero(speeds > robot.velocity_limits[joint] + LIMIT_TOLERANCE)
        if too_fast.size:
            segment = int(too_fast[0])
            violations.append(InfeasibleTrajectory(
                names[joint], segment, 'velocity', float(speeds[segment]),
                float(robot.velocity_limits[joint]), 'cruise speed above the joint speed limit'))

    torques = _torques(torque_model, times, q, qd, qdd)
    magnitudes = np.abs(torques)
    for joint in range(robot.dof):
        limit = robot.torque_limits[joint]
        bad = np.flatnonzero(magnitudes[:, joint] > limit + LIMIT_TOLERANCE)
        if bad.size:
            segment = int(segments[bad[0]])
            in_segment = segments == segment
            worst = int(np.argmax(np.where(in_segment, magnitudes[:, joint], -np.inf)))
            needed = float(magnitudes[worst, joint])
            violations.append(InfeasibleTrajectory(
                names[joint], segment, 'torque', needed, float(limit),
                f'inverse dynamics at t = {times[worst]:.6g} s exceeds tau_m G: margin '
                f'limit - needed = {limit - needed:.4g} N m'))
    violations.sort(key=lambda error: (error.segment, QUANTITY_ORDER.index(error.quantity),
                                       names.index(error.joint)))
    peak_torques = magnitudes.max(axis=0)
    peak_torques.flags.writeable = False
    return violations, peak_torques


def _torques(torque_model: TorqueModel, times: FloatArray, q: FloatArray, qd: FloatArray,
             qdd: FloatArray) -> FloatArray:
    """tau (n, dof) of every sampled state; ValueError naming a bad model output."""
    rows = getattr(torque_model, 'rows', None)
    if rows is not None:   # the whole trajectory in one call: 11,001 states in 25 ms
        torques = np.asarray(rows(q, qd, qdd), dtype=float)
        if torques.shape == q.shape and np.all(np.isfinite(torques)):
            return torques
        raise ValueError(f'the torque model must return {q.shape} finite torques, got '
                         f'shape {torques.shape}')
    torques = np.empty_like(q)
    for index in range(times.size):
        tau = np.asarray(torque_model(q[index], qd[index], qdd[index]), dtype=float)
        if tau.shape != (q.shape[1],) or not np.all(np.isfinite(tau)):
            raise ValueError(f'the torque model must return {q.shape[1]} finite torques, '
                             f'got {tau!r} at t = {times[index]:.6g} s')
        torques[index] = tau
    return torques


def check_surroundings(robot: RobotDescription, plan: Plan, start: str, goal: str,
                       checker: Any = None, *,
                       scoop_may_touch_ground: bool | None = None) -> list[str]:
    """Clearance against the scene along the plan sampled at the control rate (raises
    kapvik_planner.clearance.ClearanceError naming body, time and obstacle), then the
    manipulability: the warnings (empty: none) for where the moving arm comes within
    planning.manipulability_warning of a singularity. checker: a ClearanceChecker to reuse.
    scoop_may_touch_ground: default from the names (clearance.scoop_on_ground); given, for
    ends that are not named configurations (a sample site's scoop poses).
    """
    from kapvik_dynamics.kinematics import Kinematics
    from kapvik_planner.clearance import ClearanceChecker

    times, q, qd, _ = plan.sample_at_rate(robot.control.rate)
    warnings = []
    if robot.scene is not None and robot.clearance is not None:
        checker = ClearanceChecker(robot) if checker is None else checker
        touch = checker.scoop_may_touch_ground(start, goal) if scoop_may_touch_ground is None \
            else scoop_may_touch_ground
        checker.require_clear(times, q, scoop_may_touch_ground=touch,
                              what=f'{start} -> {goal} via route {plan.route.name}')
    threshold = robot.planning.manipulability_warning
    if threshold > 0.0:
        kinematics = checker.kinematics if checker is not None else Kinematics(robot)
        measure = np.asarray(kinematics.manipulability(q))
        moving = np.any(qd != 0.0, axis=1)
        low = np.flatnonzero(moving & (measure < threshold))
        if low.size:
            worst = int(low[np.argmin(measure[low])])
            warnings.append(
                f'{start} -> {goal}: manipulability |det J| below {threshold:g} m^3 while '
                f'moving from t = {times[low[0]]:.1f} s to {times[low[-1]]:.1f} s (least '
                f'{measure[worst]:.3g} m^3 at t = {times[worst]:.1f} s): joint-space control '
                'is unaffected, Cartesian motion there is ill-conditioned')
    return warnings


def _joint_vector(robot: RobotDescription, values: Sequence[float] | FloatArray,
                  name: str) -> FloatArray:
    vector = np.array(values, dtype=float)
    if vector.shape != (robot.dof,):
        raise ValueError(f'{name} must have {robot.dof} joint values, got shape {vector.shape}')
    if not np.all(np.isfinite(vector)):
        raise ValueError(f'{name} must be finite, got {vector.tolist()}')
    return vector


def _require_positive(value: float, name: str) -> None:
    if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value)
            and value > 0.0):
        raise ValueError(f'{name} must be a positive finite number, got {value!r}')
