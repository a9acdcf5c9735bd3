"""Missions planned before anything moves, with the model's loads along every leg.

plan_mission is what the planner node checks before it runs a mission and what
`kapvik plan --mission` prints. Every leg is first resolved to joint positions (LegGoal:
where it starts and ends, and the names of both), then planned: the described route of
the pair when there is one, else the default route between the positions
(kapvik_planner.planning), checked for clearance against the scene and warned about where
the moving arm comes near a singularity (planning.check_surroundings). Each leg carries
the payload in the scoop while it moves: the described sample from the end of the leg
that attaches it to the end of the leg that releases it. Its torque limits are checked with
that payload (planning.torque_model_with_payload), and with the gravity of the robot's
attitude: a leg that would saturate a motor on the slope with the sample in the scoop is
refused, naming the joint, the time and the margin.

On request it also predicts each leg's loads, by inverse dynamics of the sampled plan with
the payload carried: work, peak power and peak motor current per joint, integrated as the
plant's meter integrates them (kapvik_dynamics.power.EnergyMeter, each sample's torque
held to the next), the base force and moment at 10 Hz, the least clearance and the least
manipulability.

Pure Python and numpy (no rclpy); SI units and radians.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
import numpy.typing as npt

from kapvik_description import RobotDescription
from kapvik_description.attitude import Attitude
from kapvik_description.model import Mission, Payload
from kapvik_dynamics.dynamics import ArmDynamics
from kapvik_dynamics.power import EnergyMeter
from kapvik_planner.clearance import ClearanceChecker
from kapvik_planner.goals import RETRIEVAL, SCOOP, SITE_RETRIEVAL, SITE_SCOOP, SiteGoal
from kapvik_planner.path_planning import PathPlanner
from kapvik_planner.planning import (
    InfeasibleTrajectory,
    Plan,
    TorqueModel,
    check_surroundings,
    default_route,
    dynamics_torque_model,
    plan_route,
    torque_model_with_payload,
)
from kapvik_planner.timing import LSPB, Timing, timed_reference
from kapvik_planner.trajectory import Trajectory, sample_at_rate

FloatArray = npt.NDArray[np.float64]

WRENCH_RATE = 10.0    # Hz at which the base wrench is predicted
LSPB_TIMING = Timing()
SITE_POSES = (SITE_RETRIEVAL, SITE_SCOOP)   # a site's poses rest the scoop on the ground

__all__ = ['LegGoal', 'LegLoads', 'MissionPlan', 'PlannedLeg', 'carried_sample', 'plan_leg',
           'plan_mission', 'predict_loads', 'resolve_legs']


@dataclass(frozen=True, eq=False)
class LegGoal:
    """A leg resolved to joint positions: where it starts and ends, and their names."""

    start: str                    # the names of both ends: named configurations here
    goal: str
    start_positions: FloatArray   # rad, in description order
    goal_positions: FloatArray
    payload_event: str | None     # 'attach' or 'release' when the leg has ended, else None

    @property
    def name(self) -> str:
        return f'{self.start}_to_{self.goal}'

    @property
    def label(self) -> str:
        return f'{self.start} -> {self.goal}'


@dataclass(frozen=True, eq=False)
class LegLoads:
    """The model's prediction of what a leg asks of the drives and the deck."""

    positive_work: FloatArray     # J per joint, of max(P, 0)
    net_work: FloatArray          # J per joint
    peak_power: FloatArray        # W per joint, largest |tau qd|
    peak_current: FloatArray      # A per joint
    peak_torque: FloatArray       # N m per joint, largest |tau| (friction, motor inertia in)
    peak_base_force: float        # N, largest |force| on the deck
    peak_base_moment: float       # N m, largest |moment| about the base origin
    min_clearance: float | None   # m, least distance to the scene (None: no checker)
    min_manipulability: float | None   # m^3, least |det J| (None: no checker)


@dataclass(frozen=True, eq=False)
class PlannedLeg:
    """A leg planned and checked: its plan, warnings, the payload it carries, its loads."""

    goal: LegGoal
    plan: Plan
    warnings: tuple[str, ...]     # near-singularity warnings (empty: none)
    payload: Payload | None       # carried while the leg moves (None: an empty scoop)
    loads: LegLoads | None        # None unless plan_mission was asked to predict them
    reference: Trajectory | None = None   # the time-optimal timing (None: the plan's LSPB)

    @property
    def name(self) -> str:
        return self.goal.name

    @property
    def trajectory(self) -> Trajectory:
        """What the controller follows: the plan's LSPB or its time-optimal timing."""
        return self.plan.trajectory if self.reference is None else self.reference


@dataclass(frozen=True, eq=False)
class MissionPlan:
    """Every leg of a mission, planned and checked before anything moves."""

    mission: Mission
    legs: tuple[PlannedLeg, ...]

    @property
    def durations(self) -> tuple[float, ...]:
        """s, the planned duration of each leg."""
        return tuple(leg.trajectory.duration for leg in self.legs)

    @property
    def duration(self) -> float:
        return math.fsum(self.durations)


def resolve_legs(robot: RobotDescription, mission: Mission, site: SiteGoal | None = None
                 ) -> tuple[LegGoal, ...]:
    """The mission's legs with the joint positions of their named configurations (KeyError
    naming an unknown one); with a sample site, its retrieval and scoop poses stand for the
    described sample_retrieval and scoop."""
    def end(name: str) -> tuple[str, FloatArray]:
        if site is not None and not site.described and name in (RETRIEVAL, SCOOP):
            return (site.retrieval_name, site.retrieval) if name == RETRIEVAL \
                else (site.scoop_name, site.scoop)
        return name, np.array(robot.configuration(name).positions)

    legs = []
    for leg in mission.legs:
        (start, start_q), (goal, goal_q) = end(leg.start), end(leg.goal)
        legs.append(LegGoal(start=start, goal=goal, start_positions=start_q,
                            goal_positions=goal_q, payload_event=leg.payload_event))
    return tuple(legs)


def _scoop_may_touch(checker: ClearanceChecker, leg: LegGoal) -> bool:
    """On a leg from or to a pose with the scoop on the ground: a described one, a site's."""
    return leg.start in SITE_POSES or leg.goal in SITE_POSES \
        or checker.scoop_may_touch_ground(leg.start, leg.goal)


def carried_sample(robot: RobotDescription, sample_mass: float | None = None) -> Payload | None:
    """The described sample as the scoop carries it (None: the description has none);
    sample_mass > 0 in kg sets its mass (None or 0: the described mass)."""
    if robot.sample is None:
        return None
    return robot.sample.payload(sample_mass if sample_mass is not None and sample_mass > 0.0
                                else None)


def plan_leg(robot: RobotDescription, leg: LegGoal, *, duration_scale: float = 1.0,
             torque_model: TorqueModel | None = None, paths: PathPlanner | None = None
             ) -> Plan:
    """The leg's plan: the described route between its two ends, else a path planned by
    paths (direct or around the rover; kapvik_planner.path_planning), else the default
    route between its joint positions; raises InfeasibleTrajectory or ValueError."""
    route = robot.route(leg.start, leg.goal)
    if route is None and paths is not None:
        touch = leg.start in SITE_POSES or leg.goal in SITE_POSES \
            or paths.checker.scoop_may_touch_ground(leg.start, leg.goal)
        return paths.plan(leg.start_positions, leg.goal_positions, start=leg.start,
                          goal=leg.goal, scoop_may_touch_ground=touch,
                          duration_scale=duration_scale).plan
    if route is None:
        route = default_route(robot, leg.start_positions, leg.goal_positions, start=leg.start,
                              goal=leg.goal)
    return plan_route(robot, route, duration_scale=duration_scale, torque_model=torque_model)


def predict_loads(robot: RobotDescription, leg: LegGoal, plan: Plan | Trajectory,
                  payload: Payload | None, checker: ClearanceChecker | None = None
                  ) -> LegLoads:
    """The loads inverse dynamics predicts along the plan (or a trajectory) sampled at the
    control rate, the payload in the scoop; the base wrench at WRENCH_RATE."""
    dynamics = ArmDynamics(robot.with_payload(payload))
    trajectory = plan.trajectory if isinstance(plan, Plan) else plan
    times, (q, qd, qdd) = sample_at_rate(trajectory, robot.control.rate)
    torque = dynamics.inverse_dynamics_rows(q, qd, qdd)
    meter = EnergyMeter(robot)
    meter.add_periods(torque[:-1], q[:-1], q[1:], qd[1:])
    coarse = slice(None, None, max(1, round(robot.control.rate / WRENCH_RATE)))
    wrenches = np.array([dynamics.base_wrench(*state) for state
                         in zip(q[coarse], qd[coarse], qdd[coarse], strict=True)])
    clearance = manipulability = None
    if checker is not None:
        report = checker.check(times, q, scoop_may_touch_ground=_scoop_may_touch(checker, leg))
        clearance = report.minimum
        manipulability = float(np.min(checker.kinematics.manipulability(q)))
    return LegLoads(
        positive_work=meter.positive_work, net_work=meter.net_work,
        peak_power=meter.peak_power, peak_current=meter.peak_current,
        peak_torque=np.abs(torque).max(axis=0),
        peak_base_force=float(np.linalg.norm(wrenches[:, :3], axis=1).max()),
        peak_base_moment=float(np.linalg.norm(wrenches[:, 3:], axis=1).max()),
        min_clearance=clearance, min_manipulability=manipulability)


def plan_mission(robot: RobotDescription, mission: Mission, *, duration_scale: float = 1.0,
                 torque_model: TorqueModel | None = None,
                 checker: ClearanceChecker | None = None, sample_mass: float | None = None,
                 with_loads: bool = False, site: SiteGoal | None = None,
                 paths: PathPlanner | None = None, timing: Timing = LSPB_TIMING,
                 attitude: Attitude | None = None) -> MissionPlan:
    """Every leg of the mission planned and checked in order.

    torque_model: for the torque limits of the empty arm (default: dynamics_torque_model(robot));
        the legs that carry the sample are checked with its with_payload(sample), where it
        has one (planning.torque_model_with_payload).
    checker: the scene's clearance checker; None checks neither clearance nor manipulability.
    sample_mass: kg of the sample the legs carry (None: the described mass).
    with_loads: also predict each leg's loads (PlannedLeg.loads).
    site: a sample site's poses for the described sample_retrieval and scoop.
    paths: plans the legs without a described route (default: the default route).
    timing: LSPB, or each leg's path timed time-optimally (kapvik_planner.timing) with the
        payload it carries on the rover's attitude (None: the robot's own).
    Raises ValueError 'leg N (start -> goal): why' for the first leg that fails (infeasible,
    or into the scene), KeyError for an unknown configuration.
    """
    empty = dynamics_torque_model(robot) if torque_model is None else torque_model
    sample = carried_sample(robot, sample_mass)
    loaded = torque_model_with_payload(empty, sample)
    carrying = False
    legs = []
    for index, leg in enumerate(resolve_legs(robot, mission, site)):
        payload = sample if carrying else None
        model = loaded if carrying else empty
        try:
            plan = plan_leg(robot, leg, duration_scale=duration_scale, torque_model=model,
                            paths=paths)
            warnings = [] if checker is None else check_surroundings(
                robot, plan, leg.start, leg.goal, checker,
                scoop_may_touch_ground=_scoop_may_touch(checker, leg))
            reference = None if timing.kind == LSPB else timed_reference(
                robot, plan, timing, torque_model=model, payload=payload, attitude=attitude,
                checker=checker, scoop_may_touch_ground=checker is not None
                and _scoop_may_touch(checker, leg))
        except (InfeasibleTrajectory, ValueError) as error:
            raise ValueError(f'leg {index + 1} ({leg.label}): {error}') from None
        legs.append(PlannedLeg(
            goal=leg, plan=plan, warnings=tuple(warnings), payload=payload,
            loads=predict_loads(robot, leg, plan if reference is None else reference,
                                payload, checker) if with_loads else None,
            reference=reference))
        if leg.payload_event is not None:
            carrying = leg.payload_event == 'attach'
    return MissionPlan(mission=mission, legs=tuple(legs))
