"""The map of ground sites the scoop can reach, and the sortie's predicted time and energy.

A grid of sites (x, y) over the scene from above. Per site: on the rover (the deck or the
container footprint grown by the scoop radius), out of the arm's reach, or without an IK
solution within the joint limits at the described scoop pitch, with the reason; else the
site's scoop configurations (goals.GoalResolver.site_goal) and the sortie from there,
every leg planned and checked by path_planning.PathPlanner:

    stowage -> retrieval -> scoop (sample in) -> retrieval -> sample_transfer
            -> dump (sample out) -> sample_transfer -> stowage

The sortie's predicted time is the sum of the legs' planned durations; its predicted energy
the positive work of the drives (kapvik_dynamics.power's convention: a braking joint's work
is not recovered) by inverse dynamics along each leg at the control rate, with the sample in
the scoop from the scoop leg's end to the dump leg's end. A site whose sortie has a leg that
cannot be planned is unreachable, with that leg's reason.

Pure Python and numpy; SI units.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
import math

import numpy as np
import numpy.typing as npt

from kapvik_description import RobotDescription
from kapvik_dynamics.dynamics import ArmDynamics
from kapvik_dynamics.kinematics import UnreachableError
from kapvik_planner.goals import RETRIEVAL, GoalError, GoalResolver, SiteGoal
from kapvik_planner.path_planning import PathPlan, PathPlanner, PathPlanningError
from kapvik_planner.trajectory import InfeasibleTrajectory

FloatArray = npt.NDArray[np.float64]

STOWAGE, TRANSFER, DUMP = 'stowage', 'sample_transfer', 'dump'
DEFAULT_SPACING = 0.05     # m between grid sites
CSV_COLUMNS = ('x', 'y', 'reachable', 'reason', 'time_s', 'energy_j')


@dataclass(frozen=True)
class SiteRecord:
    """One site of the map; time and energy are NaN where it is not reachable."""

    x: float            # m
    y: float            # m
    reachable: bool
    reason: str         # '' where reachable
    time_s: float = math.nan
    energy_j: float = math.nan


@dataclass(frozen=True)
class Leg:
    start: str
    goal: str
    start_q: FloatArray
    goal_q: FloatArray
    payload: bool          # the sample is in the scoop along the leg
    scoop_on_ground: bool  # an end is one of the site's poses


def grid_extent(robot: RobotDescription) -> tuple[float, float, float, float]:
    """(x_min, x_max, y_min, y_max) m: the square about the azimuth axis that holds every
    site within the arm's reach on the ground."""
    reach = ground_reach(robot)
    axis_x = robot.joints[0].mdh.a
    return axis_x - reach, axis_x + reach, -reach, reach


def ground_reach(robot: RobotDescription) -> float:
    """m: the farthest the tool point gets from the azimuth axis at ground height."""
    lengths = math.fsum(abs(joint.mdh.a) for joint in robot.joints[1:]) \
        + math.hypot(*robot.tool.offset)
    drop = (robot.scene.ground.height if robot.scene else 0.0) - robot.joints[0].mdh.d
    return math.sqrt(max(lengths ** 2 - drop ** 2, 0.0))


def grid_sites(robot: RobotDescription, spacing: float = DEFAULT_SPACING
               ) -> list[tuple[float, float]]:
    """Sites every spacing m over grid_extent, on multiples of spacing."""
    if not (math.isfinite(spacing) and spacing > 0.0):
        raise ValueError(f'grid spacing must be a positive finite number, got {spacing!r}')
    x_min, x_max, y_min, y_max = grid_extent(robot)

    def axis(low: float, high: float) -> list[float]:
        first, last = math.ceil(low / spacing - 1e-9), math.floor(high / spacing + 1e-9)
        return [round(index * spacing, 9) for index in range(first, last + 1)]

    return [(x, y) for y in axis(y_min, y_max) for x in axis(x_min, x_max)]


class SortiePredictor:
    """Plans the sortie from a site and predicts its time and energy."""

    def __init__(self, robot: RobotDescription, planner: PathPlanner | None = None) -> None:
        self.robot = robot
        self.planner = PathPlanner(robot) if planner is None else planner
        self.resolver = GoalResolver(robot, self.planner.checker)
        sample = robot.sample.payload() if robot.sample is not None else None
        self._dynamics = {False: ArmDynamics(robot.with_payload(None)),
                          True: ArmDynamics(robot.with_payload(sample))}
        self._fixed: dict[tuple[str, str], tuple[float, float]] = {}

    def legs(self, site: SiteGoal) -> list[Leg]:
        """The sortie's legs from stowage through the site's poses and back."""
        robot = self.robot

        def named(name: str) -> FloatArray:
            return np.array(robot.configuration(name).positions)

        poses = [(STOWAGE, named(STOWAGE)), (site.retrieval_name, site.retrieval),
                 (site.scoop_name, site.scoop), (site.retrieval_name, site.retrieval),
                 (TRANSFER, named(TRANSFER)), (DUMP, named(DUMP)),
                 (TRANSFER, named(TRANSFER)), (STOWAGE, named(STOWAGE))]
        on_ground = {site.retrieval_name, site.scoop_name}
        legs, carrying = [], False
        for (start, start_q), (goal, goal_q) in zip(poses[:-1], poses[1:], strict=True):
            legs.append(Leg(start, goal, start_q, goal_q, carrying,
                            start in on_ground or goal in on_ground))
            if goal == site.scoop_name:
                carrying = True
            elif goal == DUMP:
                carrying = False
        return legs

    def plan_leg(self, leg: Leg, site: SiteGoal) -> PathPlan:
        """The leg's plan: by name where both ends are named configurations."""
        named = site.described or not leg.scoop_on_ground
        if named:
            return self.planner.plan_named(leg.start, leg.goal)
        return self.planner.plan(leg.start_q, leg.goal_q, start=leg.start, goal=leg.goal,
                                 scoop_may_touch_ground=True)

    def predict(self, site: SiteGoal) -> tuple[float, float]:
        """(time s, positive work J) of the sortie from the site; raises PathPlanningError,
        ValueError or InfeasibleTrajectory naming the leg that cannot be planned."""
        total_time, total_energy = 0.0, 0.0
        for leg in self.legs(site):
            key = (leg.start, leg.goal)
            cached = None if leg.scoop_on_ground else self._fixed.get(key)
            if cached is None:
                try:
                    plan = self.plan_leg(leg, site)
                except (PathPlanningError, InfeasibleTrajectory, ValueError) as error:
                    raise PathPlanningError(f'leg {leg.start} -> {leg.goal}: {error}') from None
                cached = plan.duration, self.positive_work(plan, leg.payload)
                if not leg.scoop_on_ground:
                    self._fixed[key] = cached
            total_time += cached[0]
            total_energy += cached[1]
        return total_time, total_energy

    def positive_work(self, plan: PathPlan, payload: bool) -> float:
        """J: the sum over the joints and control periods of max(tau dq, 0)."""
        _, q, qd, qdd = plan.plan.sample_at_rate(self.robot.control.rate)
        torque = self._dynamics[payload].inverse_dynamics_rows(q, qd, qdd)
        held = 0.5 * (torque[1:] + torque[:-1])   # the torque over each period
        return float(np.maximum(held * np.diff(q, axis=0), 0.0).sum())

    def site_record(self, x: float, y: float) -> SiteRecord:
        """The map's record of one site."""
        robot = self.robot
        try:
            self.resolver.require_off_the_rover(np.array([x, y]))
            reach = ground_reach(robot)
            radius = math.hypot(x - robot.joints[0].mdh.a, y)
            if radius > reach:
                return SiteRecord(x, y, False, f"beyond the arm's reach: {radius:.3f} m from "
                                               f'the azimuth axis, the arm reaches {reach:.3f} m '
                                               f'at the ground')
            self._require_ik(x, y)
            site = self.resolver.site_goal(x, y)
            time_s, energy = self.predict(site)
        except (GoalError, PathPlanningError) as error:
            return SiteRecord(x, y, False, str(error))
        return SiteRecord(x, y, True, '', time_s, energy)

    def _require_ik(self, x: float, y: float) -> None:
        """A cheap first refusal: no IK branch within the limits at the scoop pitch."""
        robot, kinematics = self.robot, self.resolver.kinematics
        assert robot.scene is not None
        retrieval = np.array(robot.configuration(RETRIEVAL).positions)
        pitch = float(kinematics.tool_pitch(retrieval))
        try:
            kinematics.inverse([x, y, robot.scene.ground.height], pitch, retrieval)
        except UnreachableError as error:
            raise GoalError(error.reason, f'no retrieval pose at the {RETRIEVAL} pitch '
                                          f'{math.degrees(pitch):.2f} deg: {error}') from None


def workspace_map(robot: RobotDescription, spacing: float = DEFAULT_SPACING, *,
                  predictor: SortiePredictor | None = None,
                  progress: Callable[[int, int], None] | None = None) -> list[SiteRecord]:
    """Every grid site's record, row by row (y, then x); progress(done, total) after each."""
    predictor = SortiePredictor(robot) if predictor is None else predictor
    sites = grid_sites(robot, spacing)
    records = []
    for index, (x, y) in enumerate(sites):
        records.append(predictor.site_record(x, y))
        if progress is not None:
            progress(index + 1, len(sites))
    return records


def csv_rows(records: list[SiteRecord]) -> Iterator[list[str]]:
    """The header, then one row per site (CSV_COLUMNS; empty time and energy where not
    reachable)."""
    yield list(CSV_COLUMNS)
    for record in records:
        yield [f'{record.x:.6g}', f'{record.y:.6g}', str(record.reachable).lower(),
               record.reason,
               f'{record.time_s:.6g}' if record.reachable else '',
               f'{record.energy_j:.6g}' if record.reachable else '']


__all__ = [
    'CSV_COLUMNS', 'DEFAULT_SPACING', 'SiteRecord', 'SortiePredictor', 'csv_rows',
    'grid_extent', 'grid_sites', 'ground_reach', 'workspace_map',
]
