"""What a Kapvik graph is made of: its nodes, how each starts, and the parameters a run
gives each (pure: no rclpy at import; the commander starts what this describes).

A graph is the description, plant, encoder, controller and planner nodes, and optionally
the recorder and the Foxglove bridge. GraphOptions says how it runs (lockstep or
realtime, one process or one per node, the plant's model mismatch, gains, recording);
node_parameters turns that into each node's ROS parameters, one small function per role.
node_command is the command line `ros2 run` would execute for a node in a process of its
own; node_overrides the parameter_overrides of a node in this process.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
import os
import pathlib
import sys
from typing import Any, NamedTuple

from kapvik_dynamics.mismatch import ModelMismatch

MODES = ('lockstep', 'realtime')
# Reference bags leave out what can be derived (/tf, /clock) or is only diagnostic.
LEAN_BAG_EXCLUDE = ('/parameter_events', '/rosout', '/clock')
# The trajectory must reach the controller before it starts, or the reference jumps;
# simulated time runs at tens of times real time, so the lead is generous in simulated
# seconds (and keeps lockstep runs reproducible).
LOCKSTEP_START_DELAY = 2.0   # s
LOOP_ROLES = ('plant', 'encoder', 'controller')


class NodeEntry(NamedTuple):
    """Where a node of the graph comes from."""

    package: str
    executable: str        # also the node's name
    module: str
    class_name: str


NODES: dict[str, NodeEntry] = {
    'description': NodeEntry('kapvik_description', 'description_node',
                             'kapvik_description.description_node', 'DescriptionNode'),
    'plant': NodeEntry('kapvik_dynamics', 'plant_node', 'kapvik_dynamics.plant_node',
                       'PlantNode'),
    'encoder': NodeEntry('kapvik_encoder_sim', 'encoder_node',
                         'kapvik_encoder_sim.encoder_node', 'EncoderNode'),
    'controller': NodeEntry('kapvik_controller', 'controller_node',
                            'kapvik_controller.controller_node', 'ControllerNode'),
    'planner': NodeEntry('kapvik_planner', 'planner_node', 'kapvik_planner.planner_node',
                         'PlannerNode'),
    'recorder': NodeEntry('kapvik_recording', 'recorder_node',
                          'kapvik_recording.recorder_node', 'RecorderNode'),
    'foxglove_bridge': NodeEntry('kapvik_foxglove_bridge', 'foxglove_bridge',
                                 'kapvik_foxglove_bridge.bridge_node', 'FoxgloveBridgeNode'),
}
CORE_ROLES = ('description', 'plant', 'encoder', 'controller', 'planner')


@dataclass(frozen=True)
class GraphOptions:
    """How a graph runs. None leaves a node's own default (the description's value)."""

    mode: str = 'lockstep'
    seed: int = 1                        # the encoder's noise stream
    # where the plant starts: a named configuration or joint positions (rad)
    start: str | tuple[float, ...] = 'stowage'
    # True: every node its own process; a set of roles: those only (the others here)
    processes: bool | frozenset[str] = False
    intra_process: bool = True           # nodes in this process pass loop messages on a bus
    bag: pathlib.Path | None = None      # record the graph to this MCAP bag
    lean_bag: bool = False               # leave derivable topics out of the bag
    foxglove_port: int | None = None     # serve the graph to Foxglove on this port (0: any)
    # the bridge offers its command capabilities: any client that reaches it moves the arm
    foxglove_commands: bool = False
    mass_scale: float = 1.0              # the plant vs the controller's model
    friction_scale: float = 1.0
    mismatch: ModelMismatch | None = None   # per-joint plant factors
    kp: float | None = None
    kv: float | None = None
    encoder_noise_deg: float | None = None  # sigma of one reading
    payload_mass: float | None = None    # kg the plant's tool carries from the start
    sample_mass: float | None = None     # kg a mission's attach puts in the scoop
    publish_loads: bool = False          # the plant's /plant/power and /arm/base_wrench
    # the rover's attitude on its slope, rad (REP 103 roll about x, then pitch about y)
    rover_roll: float = 0.0
    rover_pitch: float = 0.0
    gravity_source: str | None = None    # the controller's and planner's: 'imu' or 'level'
    timing: str | None = None            # the planner's: 'lspb' or 'time_optimal'
    torque_margin: float | None = None   # the planner's time_optimal torque reserve
    # realtime: SCHED_FIFO priority of the loop nodes (and of the commander); 0: none
    realtime_priority: int = 0
    # ROS 2 params files for the nodes; the run's own parameters win over them
    params_files: tuple[pathlib.Path, ...] = ()
    # role -> parameters that win over everything (tests, tools)
    node_overrides: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    # role -> ROS arguments of the node (remappings: ['-r', 'joint_states:=encoder/raw'])
    node_arguments: Mapping[str, Sequence[str]] = field(default_factory=dict)
    roles: tuple[str, ...] | None = None   # the nodes to start (None: the usual graph)
    # latched on /sim/run_parameters, so that the bag holds what the run was made with
    run_parameters: Mapping[str, Any] | None = None

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f'mode must be one of {MODES}, got {self.mode!r}')
        unknown = sorted(set(self.roles or ()) - set(NODES))
        if unknown:
            raise ValueError(f'unknown roles {unknown}; known: {", ".join(NODES)}')

    @property
    def lockstep(self) -> bool:
        return self.mode == 'lockstep'

    def selected_roles(self) -> tuple[str, ...]:
        if self.roles is not None:
            return self.roles
        extra = (('recorder',) if self.bag is not None else ()) \
            + (('foxglove_bridge',) if self.foxglove_port is not None else ())
        return CORE_ROLES + extra

    def in_own_process(self, role: str) -> bool:
        if isinstance(self.processes, bool):
            return self.processes
        return role in self.processes


def _plant(options: GraphOptions) -> dict[str, Any]:
    parameters: dict[str, Any] = {
        # the runner starts the clock once the graph (and its recorder) is connected
        'mode': options.mode, 'start_on_request': True,
        'mass_scale': options.mass_scale, 'friction_scale': options.friction_scale,
        'publish_loads': options.publish_loads, 'imu_seed': options.seed}
    if options.rover_roll or options.rover_pitch:
        parameters.update(rover_roll=options.rover_roll, rover_pitch=options.rover_pitch)
    if isinstance(options.start, str):
        parameters['initial_configuration'] = options.start
    else:
        parameters['initial_positions'] = [float(value) for value in options.start]
    if options.payload_mass is not None:
        parameters['payload_mass'] = options.payload_mass
    if options.mismatch is not None:
        parameters.update(options.mismatch.parameters())
    return parameters


def _encoder(options: GraphOptions) -> dict[str, Any]:
    return {'mode': options.mode, 'seed': options.seed,
            **_given(noise_stddev_deg=options.encoder_noise_deg)}


def _controller(options: GraphOptions) -> dict[str, Any]:
    return {'mode': options.mode,
            **_given(kp=options.kp, kv=options.kv, gravity_source=options.gravity_source)}


def _planner(options: GraphOptions) -> dict[str, Any]:
    return {**({'start_delay': LOCKSTEP_START_DELAY} if options.lockstep else {}),
            **_given(sample_mass=options.sample_mass, gravity_source=options.gravity_source,
                     timing=options.timing, torque_margin=options.torque_margin)}


def _recorder(options: GraphOptions) -> dict[str, Any]:
    parameters: dict[str, Any] = {'output': str(options.bag)}
    if options.lean_bag:
        parameters.update(derive_tf=False, exclude=list(LEAN_BAG_EXCLUDE))
    return parameters


def _bridge(options: GraphOptions) -> dict[str, Any]:
    return {**_given(port=options.foxglove_port),
            **({'allow_commands': True} if options.foxglove_commands else {})}


def _given(**values: Any) -> dict[str, Any]:
    return {name: value for name, value in values.items() if value is not None}


ROLE_PARAMETERS: dict[str, Callable[[GraphOptions], dict[str, Any]]] = {
    'description': lambda options: {}, 'plant': _plant, 'encoder': _encoder,
    'controller': _controller, 'planner': _planner, 'recorder': _recorder,
    'foxglove_bridge': _bridge}
# Nodes that never read the simulated clock: the plant owns it, the description node
# publishes once, the lockstep encoder stamps each reading with its true state's stamp (so
# no /clock reaches them: between processes, a delivery per tick less). (The bridge reads it
# in lockstep to send Foxglove the simulated time; in this process its clock follows the bus
# like the loop's.)
OWN_CLOCK_ROLES = ('plant', 'description', 'encoder')


# Lockstep nodes whose clock, in a process of their own, follows the loop messages they take
# (no /clock of their own between processes; in this process the bus sets it): the
# controller and the planner read /joint_states every tick, the recorder records /clock
# (unless its parameters leave /clock out, as a lean bag's do).
STAMP_CLOCK_ROLES = ('controller', 'planner', 'recorder')


def _stamp_clock(role: str, options: GraphOptions) -> bool:
    if not (options.lockstep and role in STAMP_CLOCK_ROLES and options.in_own_process(role)):
        return False
    return role != 'recorder' or '/clock' not in _recorder(options).get('exclude', ())


def node_parameters(role: str, options: GraphOptions) -> dict[str, Any]:
    """The parameters the node of role gets in a graph run with options."""
    stamp_clock = _stamp_clock(role, options)
    parameters: dict[str, Any] = {
        'use_sim_time': options.lockstep and role not in OWN_CLOCK_ROLES and not stamp_clock,
        **({'clock_from_stamps': True} if stamp_clock else {}),
        **ROLE_PARAMETERS[role](options)}
    if role in LOOP_ROLES and not options.lockstep and options.realtime_priority > 0:
        parameters['realtime_priority'] = options.realtime_priority
    parameters.update(options.node_overrides.get(role, {}))
    return parameters


def node_command(role: str, parameters: Mapping[str, Any],
                 params_files: Sequence[pathlib.Path] = (),
                 arguments: Sequence[str] = ()) -> list[str]:
    """The command line `ros2 run <pkg> <exe> --ros-args -p ...` would execute for the node
    of role with parameters: its installed executable, else `python -m`. The params files'
    values for the node come first as `-p`s of their own, resolved here as for a node in
    this process (node_overrides): a `--params-file` would not let parameters win, since
    rcl applies a file's `/**` after a node entry that came first."""
    from kapvik_common.parameters import format_value, params_file_values

    entry = NODES[role]
    installed = pathlib.Path(sys.prefix) / 'lib' / entry.package / entry.executable
    command = [str(installed)] if installed.is_file() else [sys.executable, '-m', entry.module]
    command.append('--ros-args')
    values = params_file_values(params_files, entry.executable) | dict(parameters)
    for name, value in values.items():
        command += ['-p', f'{name}:={format_value(value)}']
    return command + list(arguments)


def node_overrides(role: str, parameters: Mapping[str, Any],
                   params_files: Sequence[pathlib.Path] = ()) -> list[Any]:
    """node_command's parameters as parameter_overrides, for a node in this process: the
    params files' values for the node (its executable is its name), then parameters."""
    from rclpy.parameter import Parameter

    from kapvik_common.parameters import params_file_overrides

    overrides = params_file_overrides(params_files, NODES[role].executable)
    return overrides + [Parameter(name, value=value) for name, value in parameters.items()]


# Fast DDS's participant defaults for the graph's processes (the file says why)
FASTDDS_PROFILE = pathlib.Path(__file__).with_name('fastdds_discovery.xml')
FASTDDS_PROFILE_VARIABLE = 'FASTRTPS_DEFAULT_PROFILES_FILE'


def isolate_ros_environment() -> None:
    """Discovery on this host only, announced every second, unless the caller configured
    otherwise. Before this process's first DDS participant: its node processes inherit it."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    os.environ.setdefault(FASTDDS_PROFILE_VARIABLE, str(FASTDDS_PROFILE))
