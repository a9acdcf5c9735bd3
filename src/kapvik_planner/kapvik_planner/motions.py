"""The planner node's motions from wherever the arm rests: goals resolved to joint positions
(a named configuration, joint positions, a tool pose), then a validated plan to them.

A start that is a named configuration and a goal that is one take the pair's described
route (the report's scenarios, the sortie's legs) when the description has one; every other
pair is planned by kapvik_planner.path_planning: one direct joint-space segment where it is
clear, else a path around the rover found with OMPL, both timed as LSPB segments and
checked for joint, speed and torque limits and for clearance at the control rate. Without a
scene to plan around (or with the clearance check off) a pair without a described route
takes the default fold-turn-unfold route (kapvik_planner.planning.default_route).

The scoop may touch the ground on a motion whose start or goal rests it there: by name
(clearance.scoop_on_ground) or by its pose (the tool point on the ground, the scoop's ball in
it); a tool point below the ground is refused.

Pure Python and numpy; SI units and radians.
"""

from __future__ import annotations

from collections.abc import Sequence
import dataclasses
from dataclasses import dataclass
import math

import numpy as np
import numpy.typing as npt

from kapvik_description import RobotDescription
from kapvik_description.attitude import Attitude
from kapvik_description.model import Payload
from kapvik_planner.clearance import CONTACT_TOLERANCE, ClearanceChecker
from kapvik_planner.goals import IN_COLLISION, GoalError, GoalResolver, PoseSolution
from kapvik_planner.path_planning import DESCRIBED, PathPlan, PathPlanner
from kapvik_planner.planning import (
    Plan,
    TorqueModel,
    check_surroundings,
    default_route,
    plan_route,
    torque_model_with_payload,
)
from kapvik_planner.timing import LSPB, Timing, timed_reference
from kapvik_planner.trajectory import Trajectory

FloatArray = npt.NDArray[np.float64]

SAME_POSITIONS = 1e-9    # rad: a start this close to a named configuration is at it
LSPB_TIMING = Timing()
DEFAULT_ROUTE = 'default'

__all__ = ['DEFAULT_ROUTE', 'Goal', 'MotionPlan', 'MotionPlanner']


@dataclass(frozen=True, eq=False)
class Goal:
    """A goal resolved to joint positions; its name is what logs and results say."""

    name: str                         # 'navigation', 'joints [...] deg', 'pose (...) m'
    positions: FloatArray             # rad, in description order
    configuration: str | None = None  # the named configuration it is, if any
    pose: PoseSolution | None = None  # a tool-pose goal's IK solution


@dataclass(frozen=True, eq=False)
class MotionPlan:
    """A motion's validated plan, how its route was found, its warnings, and the reference
    the controller follows (the plan's LSPB, or its time-optimal timing)."""

    plan: Plan
    kind: str                         # described, direct, planned or default
    start: str                        # the start's name (a configuration, or 'rest')
    warnings: tuple[str, ...]
    reference: Trajectory | None = None   # None: the plan's own trajectory
    timing: str = LSPB

    @property
    def trajectory(self) -> Trajectory:
        return self.plan.trajectory if self.reference is None else self.reference

    @property
    def summary(self) -> str:
        timed = '' if self.timing == LSPB else f', {self.timing.replace("_", "-")}'
        return f'{self.start} -> {self.plan.route.goal} via {self.kind} route ' \
               f'{self.plan.route.name}{timed}'


class MotionPlanner:
    """Resolves goals and plans motions for one robot (see the module docstring)."""

    def __init__(self, robot: RobotDescription, torque_model: TorqueModel,
                 checker: ClearanceChecker | None, attitude: Attitude | None = None) -> None:
        self.robot = robot
        self.torque_model = torque_model
        self.attitude = attitude            # the torque model's (None: the robot's own)
        self.checker = checker
        self.paths = None if checker is None else PathPlanner(
            robot, checker=checker, torque_model=torque_model)
        self.goals = None if checker is None else GoalResolver(robot, checker)

    # -- goals ---------------------------------------------------------------------------
    def configuration_goal(self, name: str) -> Goal:
        names = self.robot.configuration_names
        if not name:
            raise ValueError(f'empty configuration name; known: {", ".join(names)}')
        if name not in names:
            raise ValueError(f'unknown configuration {name!r}; known: {", ".join(names)}')
        return Goal(name=name, positions=np.array(self.robot.configuration(name).positions),
                    configuration=name)

    def joint_goal(self, joint_names: Sequence[str], positions: Sequence[float]) -> Goal:
        """Positions (rad) of the arm's joints, in joint_names' order (empty: the
        description's); GoalError or ValueError with the reason."""
        q = self._in_description_order(joint_names, positions)
        name = f'joints {np.degrees(q).round(3).tolist()} deg'
        if self.goals is not None:
            touch = bool(np.all(np.isfinite(q))) and self._rests_on_ground(q)
            q = self.goals.joint_goal(q, name=name, scoop_may_touch_ground=touch)
        elif not self.robot.within_limits(q):
            raise ValueError(f'{name} is outside the joint limits')
        return Goal(name=name, positions=q, configuration=self.configuration_at(q))

    def pose_goal(self, position: Sequence[float], pitch: float | None,
                  current: FloatArray) -> Goal:
        """The tool point (m, arm_base) at pitch (rad; None: free), nearest to current;
        goals.OutOfReach (distance and nearest pose) or GoalError with the reason."""
        if self.goals is None:
            raise ValueError("tool-pose goals need the description's scene and clearance")
        target = np.array(position, dtype=float)
        touch = self._tool_on_ground(target)
        solution = self.goals.pose_goal(target, pitch, current=current,
                                        scoop_may_touch_ground=touch)
        pose = solution.pose
        name = (f'pose ({", ".join(f"{value:.4f}" for value in pose.position)}) m, pitch '
                f'{math.degrees(pose.pitch):.3f} deg')
        return Goal(name=name, positions=solution.positions,
                    configuration=self.configuration_at(solution.positions), pose=solution)

    def _in_description_order(self, joint_names: Sequence[str], positions: Sequence[float]
                              ) -> FloatArray:
        robot = self.robot
        values = [float(value) for value in positions]
        names = list(joint_names) or list(robot.joint_names)
        if sorted(names) != sorted(robot.joint_names):
            raise GoalError('wrong_joints', f'joint names {names} must name each joint of the '
                                            f'arm once: {", ".join(robot.joint_names)}')
        if len(values) != len(names):
            raise GoalError('wrong_length', f'{len(names)} joint names but {len(values)} '
                                            'positions')
        by_name = dict(zip(names, values, strict=True))
        return np.array([by_name[name] for name in robot.joint_names])

    def configuration_at(self, positions: FloatArray) -> str | None:
        """The named configuration at positions (within SAME_POSITIONS), if any."""
        for config in self.robot.configurations:
            if np.allclose(positions, config.positions, rtol=0.0, atol=SAME_POSITIONS):
                return config.name
        return None

    # -- the scoop on the ground ---------------------------------------------------------
    def _tool_on_ground(self, tool_point: FloatArray) -> bool:
        """The tool point on the ground (its scoop resting there), not below it."""
        scene, clearance = self.robot.scene, self.robot.clearance
        if scene is None or clearance is None:
            return False
        height = float(tool_point[2]) - scene.ground.height
        if height < -CONTACT_TOLERANCE:
            raise GoalError(IN_COLLISION, f'the tool point at z = {tool_point[2]:.4f} m is '
                                          f'{-1000.0 * height:.1f} mm below the ground')
        return height <= clearance.scoop_radius + CONTACT_TOLERANCE

    def _rests_on_ground(self, q: FloatArray) -> bool:
        if self.checker is None:
            return False
        return self._tool_on_ground(self.checker.kinematics.tool_position(q))

    def scoop_may_touch_ground(self, start_q: FloatArray, start: str | None,
                               goal: Goal) -> bool:
        """By name (the description's scoop_on_ground) or by the poses of either end."""
        if self.checker is None:
            return False
        named = self.checker.scoop_may_touch_ground(start or '', goal.configuration or '')
        return named or self._rests_on_ground(start_q) or self._rests_on_ground(goal.positions)

    # -- plans ---------------------------------------------------------------------------
    def plan(self, start_q: FloatArray, goal: Goal, *, duration_scale: float = 1.0,
             check_clearance: bool = True, timing: Timing = LSPB_TIMING,
             payload: Payload | None = None) -> MotionPlan:
        """A validated plan from rest at start_q to rest at the goal (see the module
        docstring), timed as timing says with the payload the arm carries; ValueError
        (GoalError, PathPlanningError, ClearanceError, InfeasibleTrajectory) with the reason
        of a refusal."""
        planned = self._route_plan(start_q, goal, duration_scale, check_clearance)
        if timing.kind == LSPB:
            return planned
        torque_model = torque_model_with_payload(self.torque_model, payload)
        reference = timed_reference(
            self.robot, planned.plan, timing, torque_model=torque_model, payload=payload,
            attitude=self.attitude, checker=self.checker if check_clearance else None,
            scoop_may_touch_ground=self.scoop_may_touch_ground(start_q, planned.start
                                                               if planned.start != 'rest'
                                                               else None, goal))
        return dataclasses.replace(planned, reference=reference, timing=timing.kind)

    def _route_plan(self, start_q: FloatArray, goal: Goal, duration_scale: float,
                    check_clearance: bool) -> MotionPlan:
        if not (math.isfinite(duration_scale) and duration_scale > 0.0):
            raise ValueError(f'duration_scale must be a positive finite number, got '
                             f'{duration_scale}')
        start = self.configuration_at(start_q)
        if np.allclose(start_q, goal.positions, rtol=0.0, atol=SAME_POSITIONS):
            raise ValueError(f'the arm is already at {goal.name!r}')
        route = None if start is None or goal.configuration is None \
            else self.robot.route(start, goal.configuration)
        start_name = start or 'rest'
        if route is not None:
            plan = plan_route(self.robot, route, duration_scale=duration_scale,
                              torque_model=self.torque_model)
            return MotionPlan(plan, DESCRIBED, start_name,
                              self._surroundings(plan, start_name, goal, check_clearance))
        if self.paths is None or not check_clearance:
            default = default_route(self.robot, start_q, goal.positions, start=start_name,
                                    goal=goal.configuration or 'goal')
            plan = plan_route(self.robot, default, duration_scale=duration_scale,
                              torque_model=self.torque_model)
            return MotionPlan(plan, DEFAULT_ROUTE, start_name,
                              self._surroundings(plan, start_name, goal, check_clearance))
        path: PathPlan = self.paths.plan(
            start_q, goal.positions, start=start_name, goal=goal.configuration or 'goal',
            scoop_may_touch_ground=self.scoop_may_touch_ground(start_q, start, goal),
            duration_scale=duration_scale)
        return MotionPlan(path.plan, path.kind, start_name, path.warnings)

    def _surroundings(self, plan: Plan, start: str, goal: Goal, check_clearance: bool
                      ) -> tuple[str, ...]:
        if self.checker is None or not check_clearance:
            return ()
        return tuple(check_surroundings(self.robot, plan, start, goal.configuration or 'goal',
                                        self.checker))
