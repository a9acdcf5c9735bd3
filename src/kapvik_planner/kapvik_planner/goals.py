"""Goals given as joint positions, as a tool pose or as a sample site, resolved to rest
configurations the planner can move to, or refused with the reason.

- Joint goals: finite, one value per joint, within the joint limits, clear of the scene at
  rest (the clearance checker on the one configuration).
- Tool-pose goals: the tool point in arm_base (m) and the tool pitch (rad, kinematics'
  theta_2 + theta_3 + theta_4), or a free pitch. The closed-form IK gives every branch within
  the joint limits; the one nearest (joint-space distance) to the current configuration
  that is clear of the scene wins. A free pitch is the reachable pitch whose clear solution
  is nearest to the current configuration (a scan of the pitch, then a golden-section
  refinement on the winning branch). A target no configuration within the limits reaches
  is refused with OutOfReach: the distance to the nearest reachable tool point and that
  pose.
- Sample sites: a point (x, y) of the ground. The retrieval pose puts the tool point on the
  ground at the site with the pitch of the described sample_retrieval; the scoop pose turns
  the joints from there as the described scoop configuration is turned from
  sample_retrieval (the wrist alone). A site on the rover (the deck or the container, grown
  by the scoop radius) or out of reach is refused. The site of the described
  sample_retrieval (its tool point, within the contact tolerance the report's poses keep
  to their targets) resolves to the described configurations themselves, so that the
  described routes stay the routes of the report's sortie.

Pure Python and numpy; SI units and radians.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
import math

import numpy as np
import numpy.typing as npt

from kapvik_description import RobotDescription
from kapvik_dynamics.kinematics import (
    IkSolution,
    UnreachableError,
)
from kapvik_planner.clearance import CONTACT_TOLERANCE, ClearanceChecker

FloatArray = npt.NDArray[np.float64]

# GoalError.reason
NOT_NUMERIC = 'not_numeric'
NOT_FINITE = 'not_finite'
WRONG_LENGTH = 'wrong_length'
BEYOND_LIMITS = 'beyond_limits'
IN_COLLISION = 'in_collision'
OUT_OF_REACH = 'out_of_reach'
ON_THE_ROVER = 'on_the_rover'

RETRIEVAL, SCOOP = 'sample_retrieval', 'scoop'   # the described poses a site's are modelled on
SITE_RETRIEVAL, SITE_SCOOP = 'site_retrieval', 'site_scoop'   # a site's poses, by name
LIMIT_TOLERANCE = 1e-9            # rad, as RobotDescription.within_limits
PITCH_SCAN_STEP = math.radians(0.5)
PITCH_TOLERANCE = 1e-10           # rad, the golden-section refinement of a free pitch
SEED_GRID = 9                     # per joint: seeds of the nearest-reachable-point search
SEEDS_REFINED = 6
REFINE_ITERATIONS = 60
GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


class GoalError(ValueError):
    """A goal that cannot be moved to; reason is one of the names above."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class ToolPose:
    """The tool point in arm_base (m) and the tool pitch (rad)."""

    position: tuple[float, float, float]
    pitch: float


class OutOfReach(GoalError):
    """No configuration within the joint limits reaches the target pose."""

    def __init__(self, message: str, distance: float, nearest: ToolPose,
                 nearest_positions: FloatArray) -> None:
        super().__init__(OUT_OF_REACH, message)
        self.distance = distance                     # m, target to the nearest reachable point
        self.nearest = nearest                       # the nearest reachable pose
        self.nearest_positions = nearest_positions   # rad, a configuration reaching it


@dataclass(frozen=True)
class PoseSolution:
    """The configuration chosen for a tool-pose goal."""

    positions: FloatArray   # rad
    branch: str             # kinematics' IK branch name
    pose: ToolPose          # the pose reached (the chosen pitch, for a free one)
    distance: float         # rad, joint-space distance from the current configuration
    rejected: tuple[str, ...] = ()   # branches within the limits that hit the scene, and why


@dataclass(frozen=True)
class SiteGoal:
    """The scoop configurations of a sample site on the ground."""

    site: tuple[float, float]   # m, x, y in arm_base
    retrieval: FloatArray       # rad, the tool point on the ground at the site
    scoop: FloatArray           # rad, the wrist turned to scoop
    branch: str
    retrieval_name: str = SITE_RETRIEVAL   # the described names when the site is theirs
    scoop_name: str = SITE_SCOOP
    described: bool = False
    rejected: tuple[str, ...] = field(default=())


class GoalResolver:
    """Resolves goals for one robot against its scene (see the module docstring)."""

    def __init__(self, robot: RobotDescription, checker: ClearanceChecker | None = None
                 ) -> None:
        self.robot = robot
        self.checker = ClearanceChecker(robot) if checker is None else checker
        self.kinematics = self.checker.kinematics
        self._seeds: tuple[FloatArray, FloatArray] | None = None

    # -- joint goals ---------------------------------------------------------------------------

    def joint_goal(self, positions: Sequence[float] | FloatArray, *, name: str = 'goal',
                   scoop_may_touch_ground: bool = False) -> FloatArray:
        """positions (rad) validated as a rest configuration; GoalError with the reason."""
        robot = self.robot
        try:
            q = np.array(positions, dtype=float)
        except (TypeError, ValueError):
            raise GoalError(NOT_NUMERIC, f'{name}: joint positions must be numbers, got '
                                         f'{positions!r}') from None
        if q.shape != (robot.dof,):
            raise GoalError(WRONG_LENGTH, f'{name}: {robot.dof} joint positions needed '
                                          f'({", ".join(robot.joint_names)}), got shape '
                                          f'{q.shape}')
        if not np.all(np.isfinite(q)):
            raise GoalError(NOT_FINITE, f'{name}: joint positions must be finite, got '
                                        f'{q.tolist()}')
        for joint, value, lower, upper in zip(robot.joint_names, q, robot.lower_limits,
                                              robot.upper_limits, strict=True):
            if not lower - LIMIT_TOLERANCE <= value <= upper + LIMIT_TOLERANCE:
                raise GoalError(BEYOND_LIMITS, f'{name}: {joint} at {math.degrees(value):.6g} '
                                               f'deg is outside its limits '
                                               f'[{math.degrees(lower):.6g}, '
                                               f'{math.degrees(upper):.6g}] deg')
        reason = self.collision(q, scoop_may_touch_ground)
        if reason:
            raise GoalError(IN_COLLISION, f'{name}: {reason}')
        return q

    def collision(self, q: FloatArray, scoop_may_touch_ground: bool = False) -> str:
        """'' when q at rest is clear of the scene, else what hits what."""
        report = self.checker.check([0.0], np.asarray(q, dtype=float)[None, :],
                                    scoop_may_touch_ground=scoop_may_touch_ground)
        if not report.collisions:
            return ''
        hit = report.collisions[0]
        return f'{hit.body} reaches {1000.0 * hit.depth:.1f} mm into the {hit.obstacle}'

    # -- tool-pose goals -----------------------------------------------------------------------

    def pose_goal(self, position: Sequence[float] | FloatArray, pitch: float | None = None, *,
                  current: Sequence[float] | FloatArray | None = None,
                  scoop_may_touch_ground: bool = False) -> PoseSolution:
        """The clear IK branch nearest to current (default q = 0) reaching the pose."""
        target = _finite_vector(position, 3, 'tool point')
        seed = np.zeros(self.robot.dof) if current is None \
            else _finite_vector(current, self.robot.dof, 'current configuration')
        if pitch is not None and not math.isfinite(pitch):
            raise GoalError(NOT_FINITE, f'tool pitch must be finite, got {pitch!r}')
        candidates = self._candidates(target, pitch, seed)
        if not candidates:
            raise self._out_of_reach(target, pitch)
        rejected: list[str] = []
        for chosen_pitch, solution in candidates:
            reason = self.collision(solution.q, scoop_may_touch_ground)
            if not reason:
                if pitch is None:
                    chosen_pitch, solution = self._refine_pitch(target, chosen_pitch,
                                                                solution, seed,
                                                                scoop_may_touch_ground)
                return PoseSolution(
                    positions=np.array(solution.q), branch=solution.branch,
                    pose=ToolPose(_triple(target), chosen_pitch),
                    distance=solution.distance, rejected=tuple(rejected))
            if len(rejected) < 4:
                rejected.append(f'{solution.branch} at pitch {math.degrees(chosen_pitch):.2f} '
                                f'deg: {reason}')
        raise GoalError(IN_COLLISION, f'every configuration reaching {_format(target)} m '
                                      f'within the joint limits hits the scene: '
                                      f'{"; ".join(rejected)}')

    def _candidates(self, target: FloatArray, pitch: float | None, seed: FloatArray
                    ) -> list[tuple[float, IkSolution]]:
        """(pitch, branch within the limits), nearest to seed first."""
        pitches = [pitch] if pitch is not None else _pitch_scan()
        found: list[tuple[float, IkSolution]] = []
        for value in pitches:
            try:
                solutions = self.kinematics.inverse(target, value, seed)
            except UnreachableError:
                continue
            found.extend((value, solution) for solution in solutions)
        found.sort(key=lambda item: item[1].distance)
        return found

    def _refine_pitch(self, target: FloatArray, pitch: float, solution: IkSolution,
                      seed: FloatArray, touch: bool) -> tuple[float, IkSolution]:
        """Golden-section search for the pitch nearest to seed on solution's branch, within
        a scan step of pitch; the scanned solution if the refined one is not clear."""

        def on_branch(value: float) -> IkSolution | None:
            try:
                solutions = self.kinematics.inverse(target, value, seed)
            except UnreachableError:
                return None
            return next((item for item in solutions if item.branch == solution.branch), None)

        def cost(value: float) -> float:
            found = on_branch(value)
            return math.inf if found is None else found.distance

        low, high = pitch - PITCH_SCAN_STEP, pitch + PITCH_SCAN_STEP
        while high - low > PITCH_TOLERANCE:
            left, right = high - GOLDEN * (high - low), low + GOLDEN * (high - low)
            if cost(left) <= cost(right):
                high = right
            else:
                low = left
        # the search ends where distances differ by less than their rounding; the pitch that
        # keeps the current wrist angle is the exact optimum when the wrist alone turns the
        # pitch (no tool offset in the arm plane)
        wrist_kept = pitch + float(seed[-1] - solution.q[-1])
        found = [(value, on_branch(value)) for value in (wrist_kept, 0.5 * (low + high))]
        refined = [(value, item) for value, item in found
                   if item is not None and item.distance <= solution.distance]
        for value, item in sorted(refined, key=lambda pair: pair[1].distance):
            if not self.collision(item.q, touch):
                return value, item
        return pitch, solution

    def _out_of_reach(self, target: FloatArray, pitch: float | None) -> OutOfReach:
        """The error for a target no configuration reaches: the nearest reachable pose."""
        reachable = self._candidates(target, None, np.zeros(self.robot.dof)) \
            if pitch is not None else []
        if reachable and pitch is not None:   # the point, at another pitch
            nearest_pitch, solution = min(
                reachable, key=lambda item: abs(_wrap(item[0] - pitch)))
            pose = ToolPose(_triple(target), nearest_pitch)
            return OutOfReach(
                f'the tool point {_format(target)} m is reachable within the joint limits, '
                f'but not at pitch {math.degrees(pitch):.2f} deg: the nearest reachable pitch '
                f'there is {math.degrees(nearest_pitch):.2f} deg', 0.0, pose,
                np.array(solution.q))
        q = self._nearest_reachable(target, pitch)
        point = self.kinematics.tool_position(q)
        distance = float(np.linalg.norm(point - target))
        pose = ToolPose(_triple(point), float(self.kinematics.tool_pitch(q)))
        return OutOfReach(
            f'{_format(target)} m is out of reach within the joint limits: the nearest '
            f'reachable tool point is {1000.0 * distance:.1f} mm away, at {_format(point)} m '
            f'(pitch {math.degrees(pose.pitch):.2f} deg)', distance, pose, q)

    def _nearest_reachable(self, target: FloatArray, pitch: float | None) -> FloatArray:
        """q within the limits whose tool point is nearest to target (projected
        Gauss-Newton from the nearest seeds of a grid), the wrist turned towards pitch."""
        robot, kinematics = self.robot, self.kinematics
        if self._seeds is None:
            axes = [np.linspace(low, high, SEED_GRID)
                    for low, high in zip(robot.lower_limits, robot.upper_limits, strict=True)]
            grid = np.stack(np.meshgrid(*axes, indexing='ij'), axis=-1).reshape(-1, robot.dof)
            self._seeds = grid, kinematics.tool_position(grid)
        grid, points = self._seeds
        order = np.argsort(np.linalg.norm(points - target, axis=1))[:SEEDS_REFINED]
        best, best_error = grid[order[0]], math.inf
        for start in grid[order]:
            q, value = self._descend(start, target)
            if value < best_error:
                best, best_error = q, value
        if pitch is not None:   # the wrist alone: the nearest pitch it allows there
            wrist = robot.dof - 1
            turned = best.copy()
            turned[wrist] += _wrap(pitch - float(kinematics.tool_pitch(best)))
            turned[wrist] = np.clip(turned[wrist], robot.lower_limits[wrist],
                                    robot.upper_limits[wrist])
            if np.linalg.norm(kinematics.tool_position(turned) - target) <= best_error + 1e-12:
                best = turned
        result: FloatArray = best
        return result

    def _descend(self, start: FloatArray, target: FloatArray) -> tuple[FloatArray, float]:
        """Levenberg-Marquardt on |tool point - target| from start, each step projected
        into the joint limits and kept only when it brings the tool point nearer."""
        robot, kinematics = self.robot, self.kinematics
        q = start.copy()
        error = kinematics.tool_position(q) - target
        cost, damping = float(error @ error), 1e-3
        for _ in range(REFINE_ITERATIONS):
            jacobian = kinematics.jacobian(q)[:3]
            gradient = jacobian.T @ error
            step = np.linalg.solve(jacobian.T @ jacobian + damping * np.eye(robot.dof),
                                   -gradient)
            candidate = np.clip(q + step, robot.lower_limits, robot.upper_limits)
            candidate_error = kinematics.tool_position(candidate) - target
            candidate_cost = float(candidate_error @ candidate_error)
            if candidate_cost < cost:
                q, error, cost = candidate, candidate_error, candidate_cost
                damping = max(damping / 10.0, 1e-12)
            else:
                damping *= 10.0
                if damping > 1e6:   # no step within the limits brings it nearer
                    break
        return q, math.sqrt(cost)

    # -- sample sites --------------------------------------------------------------------------

    def site_goal(self, x: float, y: float, *,
                  current: Sequence[float] | FloatArray | None = None) -> SiteGoal:
        """The retrieval and scoop configurations of the site (x, y) m on the ground;
        current: the branch nearest to it wins (default: the described sample_retrieval)."""
        robot = self.robot
        site = _finite_vector([x, y], 2, 'sample site')
        retrieval = np.array(robot.configuration(RETRIEVAL).positions)
        scoop = np.array(robot.configuration(SCOOP).positions)
        if robot.scene is None:
            raise GoalError(OUT_OF_REACH, 'the description has no scene: no ground to sample')
        self.require_off_the_rover(site)
        described_site = self.kinematics.tool_position(retrieval)[:2]
        if np.linalg.norm(described_site - site) <= CONTACT_TOLERANCE:
            return SiteGoal(site=(float(x), float(y)), retrieval=retrieval, scoop=scoop,
                            branch='described', retrieval_name=RETRIEVAL, scoop_name=SCOOP,
                            described=True)
        target = np.array([site[0], site[1], robot.scene.ground.height])
        pitch = float(self.kinematics.tool_pitch(retrieval))
        solution = self.pose_goal(target, pitch, current=retrieval if current is None
                                  else current, scoop_may_touch_ground=True)
        scoop_q = solution.positions + (scoop - retrieval)
        name = f'site ({x:.3f}, {y:.3f}) m'
        try:
            scoop_q = self.joint_goal(scoop_q, name=f'{name}, scoop pose',
                                      scoop_may_touch_ground=True)
        except GoalError as error:
            raise GoalError(error.reason, f'{error} (the scoop pose turns the retrieval pose '
                                          f'as {SCOOP} turns {RETRIEVAL})') from None
        return SiteGoal(site=(float(x), float(y)), retrieval=solution.positions, scoop=scoop_q,
                        branch=solution.branch, rejected=solution.rejected)

    def require_off_the_rover(self, site: FloatArray) -> None:
        scene = self.robot.scene
        assert scene is not None
        radius = self.robot.clearance.scoop_radius if self.robot.clearance else 0.0
        for name, box in (('deck', scene.deck), ('sample container', scene.container)):
            inside = all(low - radius <= value <= high + radius
                         for low, value, high in zip(box.lower[:2], site, box.upper[:2],
                                                     strict=True))
            if inside:
                raise GoalError(ON_THE_ROVER, f'site ({site[0]:.3f}, {site[1]:.3f}) m is on '
                                              f'the rover: within the scoop radius '
                                              f'{radius:.3f} m of the {name} footprint, x '
                                              f'[{box.lower[0]:.3f}, {box.upper[0]:.3f}] m, y '
                                              f'[{box.lower[1]:.3f}, {box.upper[1]:.3f}] m')


def _pitch_scan() -> list[float]:
    count = round(2.0 * math.pi / PITCH_SCAN_STEP)
    return [-math.pi + index * PITCH_SCAN_STEP for index in range(count)]


def _finite_vector(values: Sequence[float] | FloatArray, length: int, name: str
                   ) -> FloatArray:
    try:
        vector = np.array(values, dtype=float)
    except (TypeError, ValueError):
        raise GoalError(NOT_NUMERIC, f'{name} must be numbers, got {values!r}') from None
    if vector.shape != (length,):
        raise GoalError(WRONG_LENGTH, f'{name} needs {length} values, got shape {vector.shape}')
    if not np.all(np.isfinite(vector)):
        raise GoalError(NOT_FINITE, f'{name} must be finite, got {vector.tolist()}')
    return vector


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _triple(values: FloatArray) -> tuple[float, float, float]:
    return float(values[0]), float(values[1]), float(values[2])


def _format(values: FloatArray) -> str:
    return '(' + ', '.join(f'{float(value):.4g}' for value in values) + ')'


__all__ = [
    'BEYOND_LIMITS', 'GoalError', 'GoalResolver', 'IN_COLLISION', 'NOT_FINITE', 'NOT_NUMERIC',
    'ON_THE_ROVER', 'OUT_OF_REACH', 'OutOfReach', 'PoseSolution',
    'SiteGoal', 'ToolPose', 'WRONG_LENGTH',
]
