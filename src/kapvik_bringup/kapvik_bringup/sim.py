"""The jobs behind `kapvik sim`: a scenario or a mission, each on a fresh graph driven
through the commander (kapvik_bringup.commander), and the figures it is judged by.

A scenario is one motion between named configurations (the report's tasks 6 and 7): the
arm starts at the scenario's start, the planner's move_to_configuration takes it to the
goal, and the tracking of every tick counts. A mission (the sample-return sortie) runs the
planner's run_mission with the plant's loads on; each leg counts from its trajectory's
start to the next leg's (the last: to the end of the run), its tracking from 1 s after
its start. Lockstep missions are reproducible to the planner's 0.1 s monitor tick (a leg
starts when the planner sees the last one settled), not bit for bit as scenarios are.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import dataclasses
from dataclasses import dataclass
import math
import pathlib
from typing import Any

import numpy as np

from kapvik_bringup.commander import ArmCommander, CommanderError
from kapvik_bringup.graph import GraphOptions
from kapvik_bringup.loop_timing import LoopTiming
from kapvik_bringup.tick_log import LegResult, LegSpec, LoadSummary, total_loads, total_metrics
from kapvik_bringup.tracking_metrics import RunMetrics
from kapvik_bringup.trajectory_files import TrajectoryFile
from kapvik_description import RobotDescription, Route
from kapvik_description.model import Mission
from kapvik_dynamics.mismatch import ModelMismatch

SimError = CommanderError
# with a sample site, the described poses its legs are modelled on stand for the site's
SITE_POSES = {'sample_retrieval': 'site_retrieval', 'scoop': 'site_scoop'}


@dataclass(frozen=True)
class SimOptions:
    """What `kapvik sim` runs a scenario or mission with (GraphOptions' fields, flat)."""

    seed: int = 1
    mode: str = 'lockstep'
    processes: bool = False              # one process per node instead of one in total
    intra_process: bool = True           # one process: loop messages skip DDS (the bus)
    bag: pathlib.Path | None = None      # record the run to this MCAP bag
    mass_scale: float = 1.0              # plant vs the controller's model (robustness runs)
    friction_scale: float = 1.0
    mismatch: ModelMismatch | None = None   # per-joint plant factors (None: as described)
    kp: float | None = None                 # controller gains (None: the description's)
    kv: float | None = None
    encoder_noise_deg: float | None = None  # sigma of one reading (None: the description's)
    # kg of the described sample at another fill: a scenario carries it in the scoop from
    # the start, a mission's attach puts it there (None: a scenario runs empty, a mission
    # attaches the described mass)
    sample_mass: float | None = None
    lean_bag: bool = False               # leave derivable topics out of the bag
    realtime_priority: int = 0           # realtime: SCHED_FIFO priority of the loop nodes
    # ROS 2 params files for the nodes; the run's own parameters win over them
    params_files: tuple[pathlib.Path, ...] = ()
    foxglove_port: int | None = None     # serve the graph to Foxglove on this port (0: any)
    foxglove_commands: bool = False      # ... and let its clients command the arm
    # the plant's /plant/power and /arm/base_wrench every period (always for missions)
    publish_loads: bool = False
    # the rover on a slope: roll and pitch, rad (kapvik_description.attitude)
    rover_roll: float = 0.0
    rover_pitch: float = 0.0
    gravity_source: str | None = None    # the controller's and planner's (None: 'imu')
    timing: str | None = None            # the planner's (None: 'lspb')
    torque_margin: float | None = None   # the planner's time_optimal reserve (None: its own)
    timeout: float = 900.0               # wall s for one scenario
    progress: Callable[[str], None] | None = None
    site: tuple[float, float] | None = None   # a mission's sample site (x, y) m on the ground

    def __post_init__(self) -> None:
        GraphOptions(mode=self.mode)   # the same check of the mode

    def graph(self, robot: RobotDescription, start: str | tuple[float, ...], *,
              mission: bool) -> GraphOptions:
        """The graph of a scenario (mission False) or of a mission starting at start."""
        return GraphOptions(
            mode=self.mode, seed=self.seed, start=start, processes=self.processes,
            intra_process=self.intra_process, bag=self.bag, lean_bag=self.lean_bag,
            foxglove_port=self.foxglove_port, foxglove_commands=self.foxglove_commands,
            mass_scale=self.mass_scale,
            friction_scale=self.friction_scale, mismatch=self.mismatch, kp=self.kp,
            kv=self.kv, encoder_noise_deg=self.encoder_noise_deg,
            payload_mass=None if mission else self.sample_mass,
            sample_mass=self.sample_mass if mission else None,
            publish_loads=self.publish_loads or mission,
            rover_roll=self.rover_roll, rover_pitch=self.rover_pitch,
            gravity_source=self.gravity_source, timing=self.timing,
            torque_margin=self.torque_margin,
            realtime_priority=self.realtime_priority, params_files=self.params_files,
            run_parameters=None if self.bag is None
            else run_parameters(robot, self, mission=mission))


@dataclass(frozen=True)
class ScenarioResult:
    scenario: str
    success: bool
    message: str
    metrics: RunMetrics
    bag: pathlib.Path | None
    loop: LoopTiming | None = None      # realtime: the loop's timing as the commander saw it
    parameters: dict[str, Any] = dataclasses.field(default_factory=dict)

    def as_dict(self) -> dict[str, object]:
        return {'scenario': self.scenario, 'success': self.success, 'message': self.message,
                **self.metrics.as_dict(), 'bag': None if self.bag is None else str(self.bag),
                **({} if self.loop is None else {'loop': self.loop.as_dict()})}


@dataclass(frozen=True)
class GoalResult(ScenarioResult):
    goal_positions: tuple[float, ...] = ()   # rad, the goal in the description's order
    pose: PoseReached | None = None          # a pose goal: how near the tool ended

    def as_dict(self) -> dict[str, object]:
        result = super().as_dict()
        result['goal_positions'] = list(self.goal_positions)
        if self.pose is not None:
            result['pose'] = self.pose.as_dict()
        return result


@dataclass(frozen=True)
class MissionResult(ScenarioResult):
    legs: tuple[LegResult, ...] = ()
    loads: LoadSummary | None = None
    joint_names: tuple[str, ...] = ()

    def as_dict(self) -> dict[str, object]:
        result = super().as_dict()
        result['legs'] = [leg.as_dict(self.joint_names) for leg in self.legs]
        if self.loads is not None:
            result['loads'] = self.loads.as_dict(self.joint_names)
        return result


def run_parameters(robot: RobotDescription, options: SimOptions, *, mission: bool
                   ) -> dict[str, Any]:
    """What a run was made with (`kapvik sim --json`, the bag's /sim/run_parameters):
    the described values where the options leave them."""
    from kapvik_planner.planner_parameters import PLANNER_PARAMETERS

    def planner(name: str, value: Any) -> Any:
        return PLANNER_PARAMETERS[name].default if value is None else value

    mismatch = options.mismatch or ModelMismatch.nominal(robot.dof)
    return {'mode': options.mode, 'seed': options.seed, 'mass_scale': options.mass_scale,
            'friction_scale': options.friction_scale,
            'kp': robot.control.kp if options.kp is None else options.kp,
            'kv': robot.control.kv if options.kv is None else options.kv,
            'encoder_noise_deg': math.degrees(robot.encoder_noise_stddev)
            if options.encoder_noise_deg is None else options.encoder_noise_deg,
            'sample_mass': sample_mass(robot, options, mission=mission),
            'mismatch': mismatch.as_dict(robot.joint_names),
            'rover_roll': options.rover_roll, 'rover_pitch': options.rover_pitch,
            'gravity_source': planner('gravity_source', options.gravity_source),
            'timing': planner('timing', options.timing),
            'torque_margin': planner('torque_margin', options.torque_margin)}


def sample_mass(robot: RobotDescription, options: SimOptions, *, mission: bool) -> float:
    """kg of sample a run carries: from the start (a scenario) or once scooped (a mission)."""
    if options.sample_mass is not None:
        return options.sample_mass
    if mission and robot.sample is not None:
        return robot.sample.mass
    return 0.0


@dataclass(frozen=True)
class GoalRun:
    """A goal of `kapvik sim` without a scenario: where the arm starts, and where to."""

    start: str | tuple[float, ...]     # a named configuration, or joint positions (rad)
    kind: str                          # 'configuration', 'joints', 'pose' or 'follow'
    target: str | tuple[float, ...]    # the configuration, joint positions (rad), tool point
    # (m), or the trajectory file's name (follow)
    pitch: float | None = None         # pose: the tool pitch (rad); None: free
    trajectory: TrajectoryFile | None = None   # follow: the FollowJointTrajectory goal

    @property
    def name(self) -> str:
        start = self.start if isinstance(self.start, str) else 'joints'
        goal = self.kind if self.kind != 'configuration' else str(self.target)
        return f'{start}_to_{goal}'

    def send(self, arm: ArmCommander) -> None:
        if self.kind == 'configuration':
            assert isinstance(self.target, str)
            arm.move_to_configuration(self.target)
        elif self.kind == 'follow':
            assert self.trajectory is not None
            arm.follow_trajectory(self.trajectory)
        elif self.kind == 'joints':
            arm.move_to_joints([float(value) for value in self.target])
        else:
            arm.move_to_pose([float(value) for value in self.target], self.pitch)


@dataclass(frozen=True)
class PoseReached:
    """Where a pose goal's tool ended, from the plant's true state through the FK."""

    position_error: float    # m, |tool point - target|
    pitch_error: float       # rad, |tool pitch - target pitch| (0 for a free pitch)

    def as_dict(self) -> dict[str, float]:
        return {'tool_position_error_mm': 1000.0 * self.position_error,
                'tool_pitch_error_deg': math.degrees(self.pitch_error)}


def run_goal(robot: RobotDescription, goal: GoalRun, options: SimOptions) -> ScenarioResult:
    """Run the arm from goal.start to the goal (configuration, joints or pose) on a fresh
    graph; the tracking metrics against the goal's joint positions (a pose's: the IK's)."""
    graph = options.graph(robot, goal.start, mission=False)
    with ArmCommander(robot, graph, progress=options.progress) as arm:
        arm.say(f'{goal.name}: waiting for the graph')
        arm.wait_until_ready()
        result = arm.run(lambda: goal.send(arm), options.timeout)
        final = arm.log.true_by_stamp[max(arm.log.true_by_stamp)][0]
        positions = _goal_positions(robot, goal, result.result, final)
        metrics = arm.tracking_metrics(positions)
        loop = None if graph.lockstep else arm.log.loop_timing()
    reached = _pose_reached(robot, goal, final) if goal.kind == 'pose' and result.success \
        else None
    return GoalResult(scenario=goal.name, success=result.success, message=result.message,
                      metrics=metrics, bag=options.bag, loop=loop,
                      parameters=run_parameters(robot, options, mission=False),
                      goal_positions=tuple(positions), pose=reached)


def _goal_positions(robot: RobotDescription, goal: GoalRun, result: Any,
                    final: Sequence[float]) -> list[float]:
    """rad: the configuration's, the planner's (joints, a pose's IK), else where the arm
    ended (a refused goal leaves it where it was)."""
    if goal.kind == 'configuration':
        assert isinstance(goal.target, str)
        return list(robot.configuration(goal.target).positions)
    if goal.trajectory is not None:
        return goal.trajectory.goal_in(robot.joint_names).tolist()
    given = list(getattr(result, 'goal_positions', []))
    return given if given else list(final)


def _pose_reached(robot: RobotDescription, goal: GoalRun, final: Sequence[float]
                  ) -> PoseReached:
    from kapvik_dynamics.kinematics import Kinematics

    kinematics = Kinematics(robot)
    q = np.array(final, dtype=float)
    position_error = float(np.linalg.norm(kinematics.tool_position(q) - np.array(goal.target)))
    pitch_error = 0.0 if goal.pitch is None \
        else abs(math.remainder(float(kinematics.tool_pitch(q)) - goal.pitch, 2.0 * math.pi))
    return PoseReached(position_error=position_error, pitch_error=pitch_error)


def run_scenario(robot: RobotDescription, scenario: Route, options: SimOptions
                 ) -> ScenarioResult:
    """Run one scenario from its start configuration to its goal; metrics of the run."""
    graph = options.graph(robot, scenario.start, mission=False)
    with ArmCommander(robot, graph, progress=options.progress) as arm:
        arm.say(f'{scenario.name}: waiting for the graph')
        arm.wait_until_ready()
        result = arm.run(lambda: arm.move_to_configuration(scenario.goal), options.timeout)
        metrics = arm.tracking_metrics(robot.configuration(scenario.goal).positions)
        loop = None if graph.lockstep else arm.log.loop_timing()
    return ScenarioResult(scenario=scenario.name, success=result.success,
                          message=result.message, metrics=metrics, bag=options.bag, loop=loop,
                          parameters=run_parameters(robot, options, mission=False))


def run_mission(robot: RobotDescription, mission: Mission, options: SimOptions
                ) -> MissionResult:
    """Run the mission on a fresh graph; per-leg and total metrics and loads."""
    graph = options.graph(robot, mission.start, mission=True)
    with ArmCommander(robot, graph, progress=options.progress) as arm:
        arm.say(f'{mission.name}: waiting for the graph')
        arm.wait_until_ready()
        result = arm.run(lambda: arm.run_mission(mission.name, site=options.site),
                         options.timeout)
        wall = arm.task_wall_time()
        legs = _leg_specs(robot, mission, arm.log.trajectory_ends[arm.first_trajectory:],
                          options.site)
        try:
            leg_results = arm.log.leg_results(legs, wall, arm.first_trajectory)
        except ValueError as error:
            raise SimError(f'{mission.name}: {error}') from None
        if not leg_results:   # refused before it moved: the figures of the arm at rest
            metrics = arm.tracking_metrics(robot.configuration(mission.start).positions)
    if not leg_results:
        return MissionResult(scenario=mission.name, success=False, message=result.message,
                             metrics=metrics, bag=options.bag, joint_names=robot.joint_names,
                             parameters=run_parameters(robot, options, mission=True))
    return MissionResult(scenario=mission.name, success=result.success,
                         message=result.message, metrics=total_metrics(leg_results),
                         bag=options.bag, legs=tuple(leg_results),
                         loads=total_loads(leg_results), joint_names=robot.joint_names,
                         parameters=run_parameters(robot, options, mission=True))


def _leg_specs(robot: RobotDescription, mission: Mission,
               trajectory_ends: Sequence[tuple[float, ...]],
               site: tuple[float, float] | None) -> list[LegSpec]:
    """The legs as run: a named goal's positions from the description; with a site, the
    sample legs' goals are the site's poses, the ends of their trajectories."""
    specs = []
    for index, leg in enumerate(mission.legs):
        sited = site is not None and leg.goal in SITE_POSES
        start = SITE_POSES.get(leg.start, leg.start) if site is not None else leg.start
        goal = SITE_POSES[leg.goal] if sited else leg.goal
        if sited and index < len(trajectory_ends):
            positions = trajectory_ends[index]
        else:
            positions = tuple(robot.configuration(leg.goal).positions)
        specs.append(LegSpec(name=f'{start}_to_{goal}', goal=goal, goal_positions=positions,
                             payload_event=leg.payload_event))
    return specs


def default_bag_path(out_dir: pathlib.Path, scenario: str) -> pathlib.Path:
    return out_dir / 'bags' / scenario


def run_scenarios(robot: RobotDescription, names: Sequence[str], options: SimOptions,
                  out_dir: pathlib.Path | None = None) -> list[ScenarioResult]:
    """Each name a scenario or a mission; in order, each on a fresh graph."""
    results: list[ScenarioResult] = []
    for name in names:
        run_options = options
        if out_dir is not None and options.bag is None:
            bag = default_bag_path(out_dir, name)
            bag.parent.mkdir(parents=True, exist_ok=True)
            run_options = dataclasses.replace(options, bag=bag)
        if name in robot.mission_names:
            results.append(run_mission(robot, robot.mission(name), run_options))
        else:
            results.append(run_scenario(robot, robot.scenario(name), run_options))
    return results
