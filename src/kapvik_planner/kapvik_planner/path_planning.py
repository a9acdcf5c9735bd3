"""Collision-free motions between any two rest configurations, timed as LSPB segments.

For a start and a goal at rest, within the joint limits and clear of the scene:

    described  a pair of named configurations with a described route (robot.route, the
               report's scenarios and the sortie's wrist legs) keeps that route;
    direct     otherwise one joint-space segment, when its timed trajectory is clear;
    planned    otherwise a path found by OMPL's RRTConnect in the box of the joint limits,
               with the clearance checker as its state validity checker and a motion
               validator that checks every straight edge at the validator step; the path is
               shortcut (OMPL's simplifier, then the farthest clear via point from each one)
               and timed through its via points.

Timing: each segment takes planning.segment_time_margin times the shortest time that eq.
18 and the joint speed limits allow, rounded up to whole seconds, as default_route times its
segments. The joints of a segment share one normalised LSPB profile (each joint's blend
acceleration in proportion to its distance, the largest within the scaled motor limits), so
the timed segment runs along the straight joint-space edge the validator checked, and no
blend cuts a corner. A joint whose cruise would exceed its speed limit lengthens the segment
by whole seconds.

Margin: between two validator samples (the step apart on every joint at most) a point of
the arm moves at most half a step times the sum of the joints' lever arms; a planned state
keeps that much clearance, so the edge between two samples stays clear. An obstacle that the
start or the goal rests on (stowage's scoop on the deck) keeps only the contact tolerance.

Every plan is validated as every plan is: check_feasibility (joint, speed and torque limits)
and check_surroundings (the clearance check at the control rate). A planned path whose timed
trajectory fails the clearance check is planned again with the next seed, up to `attempts`
times; then the request is refused with the reason (PathPlanningError).

Deterministic for a given seed: OMPL's random number generator is seeded before each run and
the planner and simplifier stop after a number of iterations, not a time.

Pure Python, numpy and OMPL; SI units and radians.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
import contextlib
from dataclasses import dataclass
import math
import time
from typing import Any

import numpy as np
import numpy.typing as npt

from kapvik_description import RobotDescription, Route
from kapvik_planner.clearance import CONTACT_TOLERANCE, ClearanceChecker, ClearanceError
from kapvik_planner.goals import GoalResolver
from kapvik_planner.lspb import blend_time, duration_for_peak_velocity
from kapvik_planner.planning import (
    InfeasibleTrajectory,
    Plan,
    TorqueModel,
    check_feasibility,
    check_surroundings,
    dynamics_torque_model,
    plan_route,
)
from kapvik_planner.trajectory import LspbTrajectory

FloatArray = npt.NDArray[np.float64]

DESCRIBED, DIRECT, PLANNED = 'described', 'direct', 'planned'
ROUTE_SOURCES = {
    DIRECT: 'direct: one joint-space segment, clear of the scene',
    PLANNED: 'planned: OMPL RRTConnect around the scene, shortcut, LSPB through its via points',
}
LIMIT_TOLERANCE = 1e-9          # rad/s: rounding slack on the speed limits
DEFAULT_SEED = 1
DEFAULT_ATTEMPTS = 3            # OMPL runs (seed, seed + 1, ...) before a refusal
DEFAULT_MAX_ITERATIONS = 4000   # RRTConnect iterations per run
SIMPLIFY_ROUNDS = 3             # OMPL reduceVertices + partialShortcutPath rounds


class PathPlanningError(ValueError):
    """No plan that passes every check: the message says why."""


@dataclass(frozen=True, eq=False)
class PathPlan:
    """A validated motion, how it was found and what finding it took."""

    plan: Plan
    kind: str                    # DESCRIBED, DIRECT or PLANNED
    planning_time: float         # s of wall time, validation included
    warnings: tuple[str, ...]    # check_surroundings' manipulability warnings
    attempts: int = 0            # OMPL runs (0: none was needed)
    seed: int = DEFAULT_SEED     # OMPL's seed of the run that gave the path

    @property
    def route(self) -> Route:
        return self.plan.route

    @property
    def via_points(self) -> FloatArray:
        """rad, (n_points, dof)."""
        return self.plan.trajectory.via_points

    @property
    def duration(self) -> float:
        """s."""
        return self.plan.duration


def validator_step(robot: RobotDescription) -> float:
    """rad: the motion validator's step on every joint, one control period at the fastest
    joint speed limit (no timed path moves a joint further between two control-rate samples)."""
    return float(np.max(robot.velocity_limits)) / robot.control.rate


def lever_arm_sum(robot: RobotDescription) -> float:
    """m: the sum over the joints of the farthest any checked body reaches from the joint's
    axis (the links beyond it, the scoop radius and the tool offset)."""
    lengths = [abs(joint.mdh.a) + abs(joint.mdh.d) for joint in robot.joints]
    scoop = robot.clearance.scoop_radius if robot.clearance is not None else 0.0
    tool = math.hypot(*robot.tool.offset)
    return math.fsum(math.fsum(lengths[index + 1:]) + scoop + tool
                     for index in range(robot.dof))


def synchronized_trajectory(robot: RobotDescription, via_points: FloatArray, *,
                            acceleration_scale: float, duration_scale: float = 1.0
                            ) -> LspbTrajectory:
    """LSPB segments through the via points, each joint of a segment on one normalised
    profile (a straight joint-space edge), timed as the module docstring says."""
    points = np.asarray(via_points, dtype=float)
    limits = robot.max_accelerations * acceleration_scale
    times, accelerations = [], []
    for before, after in zip(points[:-1], points[1:], strict=True):
        distance = np.abs(after - before)
        duration, acceleration = _segment_timing(robot, distance, limits, duration_scale)
        times.append(duration)
        accelerations.append(acceleration)
    return LspbTrajectory(via_points=points, segment_times=np.array(times),
                          accelerations=np.array(accelerations),
                          joint_names=robot.joint_names)


def _segment_timing(robot: RobotDescription, distance: FloatArray, limits: FloatArray,
                    duration_scale: float) -> tuple[float, FloatArray]:
    """(tf, per-joint blend acceleration) of one synchronised segment over |distance|."""
    moving = distance > 0.0
    if not np.any(moving):
        raise ValueError('two consecutive via points are the same joint positions')
    shortest = max(duration_for_peak_velocity(float(d), float(a), float(v))
                   for d, a, v in zip(distance, limits, robot.velocity_limits, strict=True))
    duration = float(max(1, math.ceil(robot.planning.segment_time_margin * shortest - 1e-9)))
    # the normalised profile's acceleration: the largest that keeps every joint in its limit
    rate = float(np.min(limits[moving] / distance[moving]))
    acceleration = np.where(moving, rate * distance, limits)
    while True:
        tf = duration * duration_scale
        cruise = rate * blend_time(1.0, tf, rate) * distance   # rad/s per joint
        if np.all(cruise <= robot.velocity_limits + LIMIT_TOLERANCE):
            return tf, acceleration
        duration += 1.0


class _Scene:
    """The clearance checker as OMPL's state validity checker and motion validator."""

    def __init__(self, checker: ClearanceChecker, step: float, margin: float,
                 scoop_may_touch_ground: bool, start: FloatArray, goal: FloatArray) -> None:
        self.checker = checker
        self.step = step
        self.scoop_may_touch_ground = scoop_may_touch_ground
        ends = checker.check([0.0, 1.0], np.stack([start, goal]),
                             scoop_may_touch_ground=scoop_may_touch_ground)
        # an obstacle the start or the goal rests on keeps the contact tolerance only
        self.required = {pair: (margin if clearance >= margin else -CONTACT_TOLERANCE)
                         for pair, clearance in ends.clearances.items()}
        self.checked_states = 0

    def clear(self, positions: FloatArray) -> bool:
        """True when every state of positions (n, dof) keeps its required clearance."""
        self.checked_states += positions.shape[0]
        report = self.checker.check(np.zeros(positions.shape[0]), positions,
                                    scoop_may_touch_ground=self.scoop_may_touch_ground)
        if report.collisions:
            return False
        return all(clearance >= self.required.get(pair, -CONTACT_TOLERANCE)
                   for pair, clearance in report.clearances.items())

    def edge_clear(self, start: FloatArray, end: FloatArray) -> bool:
        """The straight edge sampled at the validator step, ends included."""
        count = max(2, math.ceil(float(np.max(np.abs(end - start))) / self.step) + 1)
        fractions = np.linspace(0.0, 1.0, count)[:, None]
        return self.clear(start + fractions * (end - start))


class PathPlanner:
    """Plans validated motions for one robot (see the module docstring)."""

    def __init__(self, robot: RobotDescription, *, checker: ClearanceChecker | None = None,
                 torque_model: TorqueModel | None = None, seed: int = DEFAULT_SEED,
                 attempts: int = DEFAULT_ATTEMPTS,
                 max_iterations: int = DEFAULT_MAX_ITERATIONS,
                 acceleration_scale: float | None = None) -> None:
        if robot.scene is None or robot.clearance is None:
            raise ValueError("planning around the scene needs the description's `scene` and "
                             '`clearance` records')
        if attempts < 1 or max_iterations < 1:
            raise ValueError(f'attempts and max_iterations must be >= 1, got {attempts} and '
                             f'{max_iterations}')
        self.robot = robot
        self.checker = ClearanceChecker(robot) if checker is None else checker
        self.goals = GoalResolver(robot, self.checker)
        self.torque_model = dynamics_torque_model(robot) if torque_model is None \
            else torque_model
        self.seed = seed
        self.attempts = attempts
        self.max_iterations = max_iterations
        self.acceleration_scale = robot.planning.default_acceleration_scale \
            if acceleration_scale is None else acceleration_scale
        if not (math.isfinite(self.acceleration_scale) and self.acceleration_scale > 0.0):
            raise ValueError(f'acceleration scale must be a positive finite number, got '
                             f'{self.acceleration_scale!r}')
        self.step = validator_step(robot)
        self.margin = 0.5 * self.step * lever_arm_sum(robot) + CONTACT_TOLERANCE

    # -- requests ------------------------------------------------------------------------------

    def plan_named(self, start: str, goal: str, *, duration_scale: float = 1.0) -> PathPlan:
        """From one named configuration to another: the described route if the pair has one,
        else plan()."""
        if start == goal:
            raise ValueError(f'start and goal are both {start!r}: there is nothing to plan')
        start_q = np.array(self.robot.configuration(start).positions)
        goal_q = np.array(self.robot.configuration(goal).positions)
        route = self.robot.route(start, goal)
        if route is None:
            return self.plan(start_q, goal_q, start=start, goal=goal,
                             duration_scale=duration_scale)
        began = time.perf_counter()
        plan = plan_route(self.robot, route, duration_scale=duration_scale,
                          torque_model=self.torque_model)
        warnings = check_surroundings(self.robot, plan, start, goal, self.checker)
        return PathPlan(plan=plan, kind=DESCRIBED, planning_time=time.perf_counter() - began,
                        warnings=tuple(warnings))

    def plan(self, start_positions: Sequence[float] | FloatArray,
             goal_positions: Sequence[float] | FloatArray, *, start: str = 'start',
             goal: str = 'goal', scoop_may_touch_ground: bool | None = None,
             duration_scale: float = 1.0) -> PathPlan:
        """From rest at start_positions to rest at goal_positions: direct, else planned.

        scoop_may_touch_ground: default from the names (clearance.scoop_on_ground).
        Raises goals.GoalError (a ValueError) for a bad or colliding start or goal (as
        GoalResolver.joint_goal), PathPlanningError when no
        plan passes the checks, InfeasibleTrajectory for a limit no timing can meet.
        """
        began = time.perf_counter()
        touch = self.checker.scoop_may_touch_ground(start, goal) \
            if scoop_may_touch_ground is None else scoop_may_touch_ground
        start_q, goal_q = (
            np.clip(self.goals.joint_goal(positions, name=name, scoop_may_touch_ground=touch),
                    self.robot.lower_limits, self.robot.upper_limits)
            for positions, name in ((start_positions, start), (goal_positions, goal)))
        if np.array_equal(start_q, goal_q):
            raise ValueError(f'{start} and {goal} are the same joint positions: nothing to plan')
        if not (math.isfinite(duration_scale) and duration_scale > 0.0):
            raise ValueError(f'duration scale must be a positive finite number, got '
                             f'{duration_scale!r}')
        direct = self._validated(np.stack([start_q, goal_q]), DIRECT, start, goal, touch,
                                 duration_scale)
        if isinstance(direct, tuple):
            plan, warnings = direct
            return PathPlan(plan=plan, kind=DIRECT, planning_time=time.perf_counter() - began,
                            warnings=warnings)
        reason = direct
        scene = _Scene(self.checker, self.step, self.margin, touch, start_q, goal_q)
        for attempt in range(self.attempts):
            seed = self.seed + attempt
            path = self._ompl_path(scene, start_q, goal_q, seed)
            if path is None:
                reason = (f'OMPL RRTConnect found no path in {self.max_iterations} iterations '
                          f'(seed {seed})')
                continue
            result = self._validated(path, PLANNED, start, goal, touch, duration_scale)
            if isinstance(result, tuple):
                plan, warnings = result
                return PathPlan(plan=plan, kind=PLANNED, attempts=attempt + 1, seed=seed,
                                planning_time=time.perf_counter() - began, warnings=warnings)
            reason = result
        raise PathPlanningError(f'{start} -> {goal}: no clear plan after {self.attempts} '
                                f'OMPL runs (last: {reason})')

    # -- timing and validation -----------------------------------------------------------------

    def _validated(self, via_points: FloatArray, kind: str, start: str, goal: str,
                   touch: bool, duration_scale: float) -> tuple[Plan, tuple[str, ...]] | str:
        """The timed plan and its warnings, or why its timed trajectory is not clear."""
        robot = self.robot
        trajectory = synchronized_trajectory(robot, via_points,
                                             acceleration_scale=self.acceleration_scale,
                                             duration_scale=duration_scale)
        violations, peak_torques = check_feasibility(robot, trajectory, self.torque_model)
        if violations:
            raise violations[0]
        route = Route(
            name=f'{start}_to_{goal}', start=start, goal=goal,
            via_points=tuple(tuple(float(value) for value in point) for point in via_points),
            segment_times=tuple(float(value) for value in trajectory.segment_times),
            acceleration_scale=self.acceleration_scale, source=ROUTE_SOURCES[kind])
        plan = Plan(route=route, trajectory=trajectory,
                    acceleration_scale=self.acceleration_scale, duration_scale=duration_scale,
                    peak_torques=peak_torques)
        try:
            warnings = check_surroundings(robot, plan, start, goal, self.checker,
                                          scoop_may_touch_ground=touch)
        except ClearanceError as error:
            return str(error)
        return plan, tuple(warnings)

    # -- OMPL ----------------------------------------------------------------------------------

    def _ompl_path(self, scene: _Scene, start: FloatArray, goal: FloatArray, seed: int
                   ) -> FloatArray | None:
        """Via points (n, dof) of a clear, shortcut path from start to goal, or None."""
        from ompl import base, geometric

        with _ompl_quiet():
            _seed_ompl(seed)
            space = base.RealVectorStateSpace(self.robot.dof)
            bounds = base.RealVectorBounds(self.robot.dof)
            for index, (lower, upper) in enumerate(zip(self.robot.lower_limits,
                                                       self.robot.upper_limits, strict=True)):
                bounds.setLow(index, float(lower))
                bounds.setHigh(index, float(upper))
            space.setBounds(bounds)
            information = base.SpaceInformation(space)
            dof = self.robot.dof

            def vector(state: Any) -> FloatArray:
                return np.array([state[index] for index in range(dof)], dtype=float)

            information.setStateValidityChecker(
                lambda state: scene.clear(vector(state)[None, :]))
            validator = _motion_validator(information, scene, vector)
            information.setMotionValidator(validator)
            information.setup()
            problem = base.ProblemDefinition(information)
            problem.setStartAndGoalStates(_state(information, start), _state(information, goal))
            planner = geometric.RRTConnect(information)
            planner.setProblemDefinition(problem)
            planner.setup()
            status = planner.solve(_iteration_limit(self.max_iterations))
            if not problem.hasExactSolution():
                return None
            path = problem.getSolutionPath()
            simplifier = geometric.PathSimplifier(information)
            for _ in range(SIMPLIFY_ROUNDS):
                simplifier.reduceVertices(path)
                simplifier.partialShortcutPath(path)
            points = np.array([vector(state) for state in path.getStates()])
            del status, planner, problem, simplifier, path, validator, information
        return _farthest_shortcut(np.vstack([start, points[1:-1], goal]), scene)


def _farthest_shortcut(points: FloatArray, scene: _Scene) -> FloatArray:
    """From each kept via point, the farthest later one joined by a clear edge."""
    kept = [0]
    while kept[-1] < len(points) - 1:
        here = kept[-1]
        for target in range(len(points) - 1, here, -1):
            if target == here + 1 or scene.edge_clear(points[here], points[target]):
                kept.append(target)
                break
    return points[kept]


def _motion_validator(information: Any, scene: _Scene,
                      vector: Callable[[Any], FloatArray]) -> Any:
    """An ompl.base.MotionValidator checking straight edges with scene.edge_clear."""
    from ompl import base

    class EdgeValidator(base.MotionValidator):  # type: ignore[misc]
        def checkMotion(self, first: Any, second: Any) -> bool:  # noqa: N802 (OMPL API)
            return scene.edge_clear(vector(first), vector(second))

    return EdgeValidator(information)


def _state(information: Any, values: FloatArray) -> Any:
    state = information.allocState()
    for index, value in enumerate(values.tolist()):
        state[index] = value
    return state


def _iteration_limit(iterations: int) -> Any:
    """A termination condition after a number of planner iterations (not of seconds)."""
    from ompl import base

    count = 0

    def done() -> bool:
        nonlocal count
        count += 1
        return count > iterations

    return base.PlannerTerminationCondition(done)


def _seed_ompl(seed: int) -> None:
    """Seeds OMPL's generator of the seeds that every RNG made from now on takes."""
    from ompl import util

    util.RNG.setSeed(seed)


@contextlib.contextmanager
def _ompl_quiet() -> Iterator[None]:
    """OMPL's log off for the block: re-seeding logs an error that does not apply here (the
    seed generator is reset, and every generator of the run is made after it)."""
    from ompl import util

    level = util.getLogLevel()
    util.setLogLevel(util.LogLevel.LOG_NONE)
    try:
        yield
    finally:
        util.setLogLevel(level)


__all__ = [
    'DESCRIBED', 'DIRECT', 'PLANNED', 'PathPlan', 'PathPlanner', 'PathPlanningError',
    'InfeasibleTrajectory', 'lever_arm_sum', 'synchronized_trajectory', 'validator_step',
]
