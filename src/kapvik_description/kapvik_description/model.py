"""Typed, validated view of the robot description (config/kapvik.yaml).

Pure Python (no rclpy). Angles are radians and every other quantity SI once loaded; the
YAML keeps degrees because that is how people read and edit joint values.

Typical use::

    from kapvik_description import load_description
    robot = load_description()
    robot.joint_names                 # ('azimuth_joint', ...)
    robot.configuration('navigation').positions
    robot.torque_limits               # tau_m * G * efficiency, N m
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import dataclasses
from dataclasses import dataclass
import functools
import math
import os
import pathlib
from typing import Any

import numpy as np
import numpy.typing as npt
import yaml

from kapvik_description import yaml_io
from kapvik_description.arrays import read_only_array
from kapvik_description.attitude import LEVEL, Attitude, gravity_vector

FloatArray = npt.NDArray[np.float64]

PACKAGE_NAME = 'kapvik_description'
DESCRIPTION_FILE = 'kapvik.yaml'
DESCRIPTION_PATH_ENV = 'KAPVIK_DESCRIPTION'
SUPPORTED_SCHEMA_VERSION = 1
RPM_TO_RAD_PER_S = 2.0 * math.pi / 60.0


class DescriptionError(ValueError):
    """The description file is malformed or inconsistent; the message names the field."""


@dataclass(frozen=True)
class MdhRow:
    """One row of the modified Denavit-Hartenberg table (report eq. 2)."""

    alpha: float    # rad, twist about x_{i-1}
    a: float        # m, length along x_{i-1}
    d: float        # m, offset along z_i
    offset: float   # rad, theta_i = q_i + offset


@dataclass(frozen=True)
class Tube:
    """A hollow structural tube along the x axis of its link."""

    outer_radius: float   # m
    inner_radius: float   # m
    density: float        # kg/m^3

    def mass(self, length: float) -> float:
        """Mass in kg of a tube of the given length in m."""
        return self.density * math.pi * (self.outer_radius ** 2 - self.inner_radius ** 2) * length


@dataclass(frozen=True)
class Joint:
    """Everything about one revolute joint and the link it moves."""

    name: str
    child_link: str
    mdh: MdhRow
    lower: float                 # rad
    upper: float                 # rad
    actuator_mass: float         # kg
    gear_ratio: float            # motor turns per joint turn
    friction_positive: float     # N m at the motor while qd > 0
    friction_negative: float     # N m at the motor while qd < 0 (a negative number)
    tube: Tube | None
    source: str


@dataclass(frozen=True)
class Motor:
    rated_torque: float      # N m
    rated_current: float     # A
    rotor_inertia: float     # kg m^2
    max_speed: float         # rad/s at the motor
    efficiency: float        # 0 < efficiency <= 1
    source: str

    @property
    def torque_constant(self) -> float:
        """k_t = rated torque / rated current, N m/A (brief sec. 8)."""
        return self.rated_torque / self.rated_current


@dataclass(frozen=True)
class Tool:
    mass: float                          # kg, point mass at the tool point
    offset: tuple[float, float, float]   # m, tool point in the last joint's frame
    source: str


@dataclass(frozen=True)
class NamedConfiguration:
    name: str
    description: str
    positions: tuple[float, ...]                          # rad
    cartesian_target: tuple[float, float, float] | None   # m, report's tool point (a check)
    source: str


@dataclass(frozen=True)
class Route:
    """Via points between two named configurations (report sec. 6.1)."""

    name: str
    start: str
    goal: str
    via_points: tuple[tuple[float, ...], ...]   # rad, first = start, last = goal
    segment_times: tuple[float, ...]            # s, one per segment
    acceleration_scale: float                   # fraction of the motor-limited acceleration
    source: str

    def reversed(self) -> Route:
        """The same path run backwards (via points and segment times reversed)."""
        return dataclasses.replace(
            self, name=f'{self.goal}_to_{self.start}', start=self.goal, goal=self.start,
            via_points=self.via_points[::-1], segment_times=self.segment_times[::-1],
            source=f'reverse of {self.name}')


@dataclass(frozen=True)
class PlanningDefaults:
    default_acceleration_scale: float
    transit_configuration: tuple[float | None, ...]   # rad; None keeps the joint where it is
    segment_time_margin: float
    manipulability_warning: float = 0.0   # m^3, |det J_reduced| below this is warned about


@dataclass(frozen=True)
class ControlDefaults:
    rate: float   # Hz
    kp: float     # 1/s^2
    kv: float     # 1/s


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in the arm base frame."""

    lower: tuple[float, float, float]   # m, the corner of smallest x, y, z
    upper: tuple[float, float, float]   # m, the corner of largest x, y, z
    source: str

    @property
    def size(self) -> tuple[float, float, float]:
        """m, extent along x, y, z."""
        return (self.upper[0] - self.lower[0], self.upper[1] - self.lower[1],
                self.upper[2] - self.lower[2])

    def contains(self, point: Sequence[float], margin: float = 0.0) -> bool:
        """True when the point (m) is inside the box grown by margin (m) on every side."""
        return all(low - margin <= value <= high + margin
                   for low, value, high in zip(self.lower, point, self.upper, strict=True))


@dataclass(frozen=True)
class GroundPlane:
    height: float   # m, z of the terrain in the arm base frame
    source: str


@dataclass(frozen=True)
class Scene:
    """The arm's surroundings (brief sec. 8), one record per obstacle."""

    deck: Box             # the rover's top plate; the arm base sits above its top
    ground: GroundPlane
    container: Box        # the sample container, open at its top (upper z: the rim)


@dataclass(frozen=True)
class Payload:
    """A rigid body carried by the tool (the sample in the scoop), in the tool frame."""

    name: str
    mass: float                                   # kg
    center_of_mass: tuple[float, float, float]    # m, in the tool frame
    inertia_diagonal: tuple[float, float, float]  # kg m^2, about the CoM, tool-frame axes
    source: str


@dataclass(frozen=True)
class SamplePayload:
    """The described sample: its mass is bulk density x scoop volume x fill fraction."""

    name: str
    bulk_density: float                           # kg/m^3
    scoop_volume: float                           # m^3
    fill_fraction: float                          # 0 < fill <= 1
    center_of_mass: tuple[float, float, float]    # m, in the tool frame
    inertia_diagonal: tuple[float, float, float]  # kg m^2
    source: str

    @property
    def mass(self) -> float:
        """kg."""
        return self.bulk_density * self.scoop_volume * self.fill_fraction

    def payload(self, mass: float | None = None) -> Payload:
        """The sample as a payload; with mass, a denser or sparser fill of the same shape
        (same centre of mass, inertia in proportion to the mass)."""
        if mass is None:
            return Payload(name=self.name, mass=self.mass, center_of_mass=self.center_of_mass,
                           inertia_diagonal=self.inertia_diagonal, source=self.source)
        ratio = mass / self.mass
        inertia = tuple(value * ratio for value in self.inertia_diagonal)
        return Payload(name=self.name, mass=mass, center_of_mass=self.center_of_mass,
                       inertia_diagonal=(inertia[0], inertia[1], inertia[2]),
                       source=f'{self.source}; mass set to {mass:g} kg')


PAYLOAD_EVENTS = ('attach', 'release')


@dataclass(frozen=True)
class MissionLeg:
    """One motion of a mission: to `goal` from where the previous leg ended."""

    start: str
    goal: str
    payload_event: str | None   # 'attach' or 'release' when the leg ends, else None

    @property
    def name(self) -> str:
        return f'{self.start}_to_{self.goal}'


@dataclass(frozen=True)
class Mission:
    name: str
    description: str
    start: str
    legs: tuple[MissionLeg, ...]
    source: str


@dataclass(frozen=True)
class ClearanceSettings:
    scoop_radius: float     # m, the scoop as a ball about the tool point
    sample_spacing: float   # m, between checked points along a tube
    scoop_on_ground: tuple[str, ...]   # configurations with the scoop resting on the ground
    source: str


@dataclass(frozen=True)
class ImuSpec:
    """The rover's IMU: its frame and noise (white noise densities, a constant bias per run)."""

    frame: str                            # the rover's base frame, axes as the arm base's
    accelerometer_noise_density: float    # m/s^2/sqrt(Hz)
    accelerometer_bias: float             # m/s^2, standard deviation of a run's bias per axis
    gyro_noise_density: float             # rad/s/sqrt(Hz)
    gyro_bias: float                      # rad/s, standard deviation of a run's bias per axis
    source: str


@dataclass(frozen=True)
class RobotDescription:
    """The whole robot, immutable. Derived arrays are read-only and cached."""

    name: str
    base_frame: str
    tool_frame: str
    gravity: float                     # m/s^2, magnitude (along -z of the base on the level)
    motor: Motor
    joints: tuple[Joint, ...]
    tool: Tool
    arm_length_variants: Mapping[str, tuple[float, float]]   # name -> (upper arm, forearm) m
    configurations: tuple[NamedConfiguration, ...]
    scenarios: tuple[Route, ...]
    planning: PlanningDefaults
    control: ControlDefaults
    encoder_noise_stddev: float        # rad
    plant_rate: float                  # Hz
    source_path: str
    scene: Scene | None = None         # None when the file has no `scene` record
    sample: SamplePayload | None = None   # None when the file has no `payload` record
    missions: tuple[Mission, ...] = ()
    routes: tuple[Route, ...] = ()     # described routes that are not report scenarios
    payload: Payload | None = None     # carried by the tool now (mass_model adds it); None: empty
    clearance: ClearanceSettings | None = None
    attitude: Attitude = LEVEL         # the rover's roll and pitch: turns gravity in the base
    imu: ImuSpec | None = None         # None when the file has no `imu` record

    # -- lookups -------------------------------------------------------------------------
    @property
    def dof(self) -> int:
        return len(self.joints)

    @functools.cached_property
    def joint_names(self) -> tuple[str, ...]:
        # cached: every node looks the names up for each message it reads or builds
        return tuple(joint.name for joint in self.joints)

    @property
    def configuration_names(self) -> tuple[str, ...]:
        return tuple(config.name for config in self.configurations)

    @property
    def scenario_names(self) -> tuple[str, ...]:
        return tuple(scenario.name for scenario in self.scenarios)

    @property
    def mission_names(self) -> tuple[str, ...]:
        return tuple(mission.name for mission in self.missions)

    def mission(self, name: str) -> Mission:
        for mission in self.missions:
            if mission.name == name:
                return mission
        known = ', '.join(self.mission_names) or 'none'
        raise KeyError(f'unknown mission {name!r}; known: {known}')

    def configuration(self, name: str) -> NamedConfiguration:
        for config in self.configurations:
            if config.name == name:
                return config
        raise KeyError(f'unknown configuration {name!r}; known: '
                       f'{", ".join(self.configuration_names)}')

    def scenario(self, name: str) -> Route:
        for scenario in self.scenarios:
            if scenario.name == name:
                return scenario
        raise KeyError(f'unknown scenario {name!r}; known: {", ".join(self.scenario_names)}')

    def route(self, start: str, goal: str) -> Route | None:
        """The described route from start to goal (or the reverse of goal to start), if any:
        a scenario's, else one of `routes`."""
        described = self.scenarios + self.routes
        for scenario in described:
            if (scenario.start, scenario.goal) == (start, goal):
                return scenario
        for scenario in described:
            if (scenario.start, scenario.goal) == (goal, start):
                return scenario.reversed()
        return None

    def with_payload(self, payload: Payload | None) -> RobotDescription:
        """A copy whose tool carries the payload (None: empty scoop); its mass model, URDF and
        dynamics include it as part of the last link."""
        if payload is not None:
            values = (payload.mass, *payload.center_of_mass, *payload.inertia_diagonal)
            if not all(math.isfinite(value) for value in values) or payload.mass < 0.0 \
                    or min(payload.inertia_diagonal) < 0.0:
                raise ValueError(f'payload {payload.name!r}: mass and inertia must be finite '
                                 f'and >= 0, the centre of mass finite, got {payload}')
        return dataclasses.replace(self, payload=payload)

    def with_attitude(self, attitude: Attitude) -> RobotDescription:
        """A copy on a rover at the given roll and pitch: its dynamics see gravity_vector."""
        if not isinstance(attitude, Attitude):
            raise TypeError(f'attitude must be an Attitude, got {attitude!r}')
        return dataclasses.replace(self, attitude=attitude)

    @functools.cached_property
    def gravity_vector(self) -> FloatArray:
        """Gravity in the base frame, m/s^2 (3,): (0, 0, -gravity) on the level deck."""
        return gravity_vector(self.gravity, self.attitude)

    def with_arm_lengths(self, variant: str) -> RobotDescription:
        """A copy with the upper arm and forearm lengths of a named variant."""
        try:
            upper_arm, forearm = self.arm_length_variants[variant]
        except KeyError:
            raise KeyError(f'unknown arm length variant {variant!r}; known: '
                           f'{", ".join(self.arm_length_variants)}') from None
        joints = list(self.joints)
        joints[2] = dataclasses.replace(
            joints[2], mdh=dataclasses.replace(joints[2].mdh, a=upper_arm))
        joints[3] = dataclasses.replace(
            joints[3], mdh=dataclasses.replace(joints[3].mdh, a=forearm))
        return dataclasses.replace(self, joints=tuple(joints))

    # -- derived joint arrays (read-only numpy, shape (dof,)) ------------------------------
    @functools.cached_property
    def lower_limits(self) -> FloatArray:
        return read_only_array([joint.lower for joint in self.joints])

    @functools.cached_property
    def upper_limits(self) -> FloatArray:
        return read_only_array([joint.upper for joint in self.joints])

    @functools.cached_property
    def gear_ratios(self) -> FloatArray:
        return read_only_array([joint.gear_ratio for joint in self.joints])

    @functools.cached_property
    def torque_limits(self) -> FloatArray:
        """Joint-side torque limit tau_m * G * efficiency, N m."""
        return read_only_array(self.motor.rated_torque * self.motor.efficiency * self.gear_ratios)

    @functools.cached_property
    def velocity_limits(self) -> FloatArray:
        """Joint speed limit: motor max speed / G, rad/s."""
        return read_only_array(self.motor.max_speed / self.gear_ratios)

    @functools.cached_property
    def max_accelerations(self) -> FloatArray:
        """Motor-limited joint acceleration tau_m / (Jm G), rad/s^2 (the report's values)."""
        return read_only_array(
            self.motor.rated_torque / (self.motor.rotor_inertia * self.gear_ratios))

    @functools.cached_property
    def reflected_inertia(self) -> FloatArray:
        """Rotor inertia seen at the joint, G^2 Jm, kg m^2 (Pinocchio's armature)."""
        return read_only_array(self.gear_ratios ** 2 * self.motor.rotor_inertia)

    @functools.cached_property
    def friction_positive(self) -> FloatArray:
        """Coulomb friction at the joint output while qd > 0: G Tc+, N m."""
        return read_only_array(
            [joint.gear_ratio * joint.friction_positive for joint in self.joints])

    @functools.cached_property
    def friction_negative(self) -> FloatArray:
        """Coulomb friction at the joint output while qd < 0: G Tc-, N m (negative)."""
        return read_only_array(
            [joint.gear_ratio * joint.friction_negative for joint in self.joints])

    def within_limits(self, q: Sequence[float] | FloatArray, tolerance: float = 1e-9) -> bool:
        q_array = np.asarray(q, dtype=float)
        return bool(np.all(q_array >= self.lower_limits - tolerance)
                    and np.all(q_array <= self.upper_limits + tolerance))


# -- locating and loading ------------------------------------------------------------------

def default_description_path() -> pathlib.Path:
    """Where kapvik.yaml is: $KAPVIK_DESCRIPTION, the installed share folder, or the source."""
    override = os.environ.get(DESCRIPTION_PATH_ENV)
    if override:
        return pathlib.Path(override)
    return share_directory() / 'config' / DESCRIPTION_FILE


def share_directory() -> pathlib.Path:
    """The package's share folder: the ament index when installed, else the source tree."""
    source_share = pathlib.Path(__file__).resolve().parent.parent
    if (source_share / 'config' / DESCRIPTION_FILE).is_file():
        return source_share
    try:
        from ament_index_python.packages import get_package_share_directory
        return pathlib.Path(get_package_share_directory(PACKAGE_NAME))
    except (ImportError, LookupError) as error:
        raise DescriptionError(f'cannot find {DESCRIPTION_FILE}: not in the source tree and '
                               f'{PACKAGE_NAME} is not in the ament index ({error})') from None


@functools.lru_cache(maxsize=8)
def _load_cached(path: str) -> RobotDescription:
    return parse_description(pathlib.Path(path).read_text(), source_path=path)


def load_description(path: str | os.PathLike[str] | None = None) -> RobotDescription:
    """Load and validate the description; repeated loads of one file share one object."""
    resolved = pathlib.Path(path) if path is not None else default_description_path()
    if not resolved.is_file():
        raise DescriptionError(f'description file not found: {resolved}')
    return _load_cached(str(resolved.resolve()))


def parse_description(text: str, source_path: str = '<string>') -> RobotDescription:
    """Parse YAML text into a validated RobotDescription, or raise DescriptionError."""
    try:
        document = yaml_io.safe_load(text)
    except yaml.YAMLError as error:
        raise DescriptionError(f'{source_path}: not valid YAML: {error}') from None
    reader = _Reader(document, source_path)
    return reader.robot()


class _Reader:
    """Walks the YAML document, converting and checking each field by its dotted path."""

    def __init__(self, document: Any, source_path: str) -> None:
        if not isinstance(document, dict):
            raise DescriptionError(f'{source_path}: top level must be a mapping')
        self.document = document
        self.source_path = source_path

    def fail(self, field: str, problem: str) -> DescriptionError:
        return DescriptionError(f'{self.source_path}: {field}: {problem}')

    def get(self, mapping: Any, key: str, field: str, default: Any = ...) -> Any:
        if not isinstance(mapping, dict):
            raise self.fail(field.rsplit('.', 1)[0], 'must be a mapping')
        if key not in mapping:
            if default is ...:
                raise self.fail(field, 'missing')
            return default
        return mapping[key]

    def number(self, mapping: Any, key: str, field: str, *, positive: bool = False,
               non_negative: bool = False, default: Any = ...) -> float:
        value = self.get(mapping, key, field, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(field, f'must be a number, got {value!r}')
        value = float(value)
        if not math.isfinite(value):
            raise self.fail(field, f'must be finite, got {value}')
        if positive and value <= 0.0:
            raise self.fail(field, f'must be > 0, got {value}')
        if non_negative and value < 0.0:
            raise self.fail(field, f'must be >= 0, got {value}')
        return value

    def text(self, mapping: Any, key: str, field: str, default: Any = ...) -> str:
        value = self.get(mapping, key, field, default)
        if not isinstance(value, str) or not value.strip():
            raise self.fail(field, f'must be a non-empty string, got {value!r}')
        return value

    def vector(self, value: Any, field: str, length: int, *, allow_none: bool = False
               ) -> tuple[Any, ...]:
        if not isinstance(value, list) or len(value) != length:
            raise self.fail(field, f'must be a list of {length} numbers, got {value!r}')
        result: list[float | None] = []
        for index, item in enumerate(value):
            if item is None and allow_none:
                result.append(None)
                continue
            if isinstance(item, bool) or not isinstance(item, (int, float)) \
                    or not math.isfinite(float(item)):
                raise self.fail(f'{field}[{index}]', f'must be a finite number, got {item!r}')
            result.append(float(item))
        return tuple(result)

    def records(self, key: str) -> list[dict[str, Any]]:
        value = self.get(self.document, key, key)
        if not isinstance(value, list) or not value:
            raise self.fail(key, 'must be a non-empty list')
        for index, item in enumerate(value):
            if not isinstance(item, dict):
                raise self.fail(f'{key}[{index}]', 'must be a mapping')
        return value

    # -- sections --------------------------------------------------------------------------
    def robot(self) -> RobotDescription:
        doc = self.document
        version = self.get(doc, 'schema_version', 'schema_version')
        if version != SUPPORTED_SCHEMA_VERSION:
            raise self.fail('schema_version',
                            f'expected {SUPPORTED_SCHEMA_VERSION}, got {version!r}')
        robot = self.get(doc, 'robot', 'robot')
        gravity = self.get(doc, 'gravity', 'gravity')
        joints = self.joints()
        motor = self.motor()
        dof = len(joints)
        lower = np.array([joint.lower for joint in joints])
        upper = np.array([joint.upper for joint in joints])
        configurations = self.configurations(dof, lower, upper)
        names = {config.name: config for config in configurations}
        scenarios = self.scenarios(dof, lower, upper, names)
        routes = self.scenarios(dof, lower, upper, names, section='routes')
        planning = self.planning_defaults(dof)
        control = self.get(doc, 'control', 'control')
        encoder = self.get(doc, 'encoder', 'encoder')
        plant = self.get(doc, 'plant', 'plant')
        return RobotDescription(
            name=self.text(robot, 'name', 'robot.name'),
            base_frame=self.text(robot, 'base_frame', 'robot.base_frame'),
            tool_frame=self.text(robot, 'tool_frame', 'robot.tool_frame'),
            gravity=self.number(gravity, 'acceleration', 'gravity.acceleration',
                                non_negative=True),
            motor=motor,
            joints=joints,
            tool=self.tool(),
            arm_length_variants=self.arm_length_variants(),
            configurations=configurations,
            scenarios=scenarios,
            planning=planning,
            control=ControlDefaults(
                rate=self.number(control, 'rate', 'control.rate', positive=True),
                kp=self.number(control, 'kp', 'control.kp', positive=True),
                kv=self.number(control, 'kv', 'control.kv', positive=True)),
            encoder_noise_stddev=math.radians(self.number(
                encoder, 'position_noise_stddev_deg', 'encoder.position_noise_stddev_deg',
                non_negative=True)),
            plant_rate=self.number(plant, 'rate', 'plant.rate', positive=True),
            source_path=self.source_path,
            scene=self.scene(),
            sample=self.sample(),
            missions=self.missions(names),
            routes=routes,
            clearance=self.clearance(),
            imu=self.imu(),
        )

    def planning_defaults(self, dof: int) -> PlanningDefaults:
        planning = self.get(self.document, 'planning', 'planning')
        transit = self.vector(self.get(planning, 'transit_configuration_deg',
                                       'planning.transit_configuration_deg'),
                              'planning.transit_configuration_deg', dof, allow_none=True)
        return PlanningDefaults(
            default_acceleration_scale=self.number(
                planning, 'default_acceleration_scale', 'planning.default_acceleration_scale',
                positive=True),
            transit_configuration=tuple(None if value is None else math.radians(value)
                                        for value in transit),
            segment_time_margin=self.number(planning, 'segment_time_margin',
                                            'planning.segment_time_margin', positive=True),
            manipulability_warning=self.number(
                planning, 'manipulability_warning', 'planning.manipulability_warning',
                non_negative=True, default=0.0))

    def joints(self) -> tuple[Joint, ...]:
        records = self.records('joints')
        joints = []
        seen: set[str] = set()
        for index, record in enumerate(records):
            name = self.text(record, 'name', f'joints[{index}].name')
            if name in seen:
                raise self.fail(f'joints[{index}].name', f'duplicate joint name {name!r}')
            seen.add(name)
            joints.append(self.joint(record, name, f'joints[{index}] ({name})'))
        if len(joints) != 4:
            raise self.fail('joints', f'the Kapvik arm has 4 joints, the file lists {len(joints)}')
        for joint in joints:
            if joint.tube is not None and joint is joints[-1]:
                raise self.fail(f'joints ({joint.name}).tube',
                                'the last link has no next joint to end its tube')
        return tuple(joints)

    def joint(self, record: dict[str, Any], name: str, field: str) -> Joint:
        mdh = self.get(record, 'mdh', f'{field}.mdh')
        limits = self.get(record, 'limits_deg', f'{field}.limits_deg')
        lower = self.number(limits, 'lower', f'{field}.limits_deg.lower')
        upper = self.number(limits, 'upper', f'{field}.limits_deg.upper')
        if lower > upper:
            raise self.fail(f'{field}.limits_deg', f'lower {lower} > upper {upper}')
        friction = self.get(record, 'coulomb_friction', f'{field}.coulomb_friction')
        friction_positive = self.number(friction, 'positive',
                                        f'{field}.coulomb_friction.positive', non_negative=True)
        friction_negative = self.number(friction, 'negative',
                                        f'{field}.coulomb_friction.negative')
        if friction_negative > 0.0:
            raise self.fail(f'{field}.coulomb_friction.negative',
                            f'must be <= 0 (it opposes qd < 0), got {friction_negative}')
        tube = None if record.get('tube') is None else self.tube(record['tube'], f'{field}.tube')
        return Joint(
            name=name,
            child_link=self.text(record, 'child_link', f'{field}.child_link'),
            mdh=MdhRow(
                alpha=math.radians(self.number(mdh, 'alpha_deg', f'{field}.mdh.alpha_deg')),
                a=self.number(mdh, 'a', f'{field}.mdh.a', non_negative=True),
                d=self.number(mdh, 'd', f'{field}.mdh.d'),
                offset=math.radians(self.number(mdh, 'offset_deg', f'{field}.mdh.offset_deg'))),
            lower=math.radians(lower),
            upper=math.radians(upper),
            actuator_mass=self.number(record, 'actuator_mass', f'{field}.actuator_mass',
                                      non_negative=True),
            gear_ratio=self.number(record, 'gear_ratio', f'{field}.gear_ratio', positive=True),
            friction_positive=friction_positive,
            friction_negative=friction_negative,
            tube=tube,
            source=self.text(record, 'source', f'{field}.source'),
        )

    def tube(self, record: Any, field: str) -> Tube:
        tube = Tube(
            outer_radius=self.number(record, 'outer_radius', f'{field}.outer_radius',
                                     positive=True),
            inner_radius=self.number(record, 'inner_radius', f'{field}.inner_radius',
                                     non_negative=True),
            density=self.number(record, 'density', f'{field}.density', positive=True))
        if tube.inner_radius >= tube.outer_radius:
            raise self.fail(field, 'inner_radius must be < outer_radius')
        return tube

    def motor(self) -> Motor:
        motor = self.get(self.document, 'motor', 'motor')
        efficiency = self.number(motor, 'efficiency', 'motor.efficiency', positive=True)
        if efficiency > 1.0:
            raise self.fail('motor.efficiency', f'must be <= 1, got {efficiency}')
        return Motor(
            rated_torque=self.number(motor, 'rated_torque', 'motor.rated_torque', positive=True),
            rated_current=self.number(motor, 'rated_current', 'motor.rated_current',
                                      positive=True),
            rotor_inertia=self.number(motor, 'rotor_inertia', 'motor.rotor_inertia',
                                      positive=True),
            max_speed=self.number(motor, 'max_speed_rpm', 'motor.max_speed_rpm', positive=True)
            * RPM_TO_RAD_PER_S,
            efficiency=efficiency,
            source=self.text(motor, 'source', 'motor.source'),
        )

    def tool(self) -> Tool:
        tool = self.get(self.document, 'tool', 'tool')
        offset = self.vector(self.get(tool, 'offset', 'tool.offset'), 'tool.offset', 3)
        return Tool(mass=self.number(tool, 'mass', 'tool.mass', non_negative=True),
                    offset=(offset[0], offset[1], offset[2]),
                    source=self.text(tool, 'source', 'tool.source'))

    def scene(self) -> Scene | None:
        record = self.document.get('scene')
        if record is None:
            return None
        deck = self.get(record, 'deck', 'scene.deck')
        width, depth = self.vector(self.get(deck, 'size', 'scene.deck.size'), 'scene.deck.size',
                                   2)
        deck_x, deck_y = self.vector(self.get(deck, 'center', 'scene.deck.center'),
                                     'scene.deck.center', 2)
        top = self.number(deck, 'top', 'scene.deck.top')
        thickness = self.number(deck, 'thickness', 'scene.deck.thickness', positive=True)
        ground = self.get(record, 'ground', 'scene.ground')
        height = self.number(ground, 'height', 'scene.ground.height')
        container = self.get(record, 'container', 'scene.container')
        box_x, box_y = self.vector(self.get(container, 'center', 'scene.container.center'),
                                   'scene.container.center', 2)
        size = self.vector(self.get(container, 'size', 'scene.container.size'),
                           'scene.container.size', 3)
        rim = self.number(container, 'rim', 'scene.container.rim')
        for field, values in (('scene.deck.size', (width, depth)),
                              ('scene.container.size', size)):
            if min(values) <= 0.0:
                raise self.fail(field, f'must be > 0, got {list(values)}')
        if not height < top - thickness:
            raise self.fail('scene.ground.height', f'{height} m must be below the deck '
                            f'bottom {top - thickness} m')
        return Scene(
            deck=Box(lower=(deck_x - width / 2, deck_y - depth / 2, top - thickness),
                     upper=(deck_x + width / 2, deck_y + depth / 2, top),
                     source=self.text(deck, 'source', 'scene.deck.source')),
            ground=GroundPlane(height=height,
                               source=self.text(ground, 'source', 'scene.ground.source')),
            container=Box(lower=(box_x - size[0] / 2, box_y - size[1] / 2, rim - size[2]),
                          upper=(box_x + size[0] / 2, box_y + size[1] / 2, rim),
                          source=self.text(container, 'source', 'scene.container.source')))

    def sample(self) -> SamplePayload | None:
        record = self.document.get('payload')
        if record is None:
            return None
        fill = self.number(record, 'fill_fraction', 'payload.fill_fraction', positive=True)
        if fill > 1.0:
            raise self.fail('payload.fill_fraction', f'must be <= 1, got {fill}')
        com = self.vector(self.get(record, 'center_of_mass', 'payload.center_of_mass'),
                          'payload.center_of_mass', 3)
        inertia = self.vector(self.get(record, 'inertia_diagonal', 'payload.inertia_diagonal'),
                              'payload.inertia_diagonal', 3)
        if min(inertia) < 0.0:
            raise self.fail('payload.inertia_diagonal', f'must be >= 0, got {list(inertia)}')
        return SamplePayload(
            name=self.text(record, 'name', 'payload.name'),
            bulk_density=self.number(record, 'bulk_density', 'payload.bulk_density',
                                     positive=True),
            scoop_volume=self.number(record, 'scoop_volume', 'payload.scoop_volume',
                                     positive=True),
            fill_fraction=fill,
            center_of_mass=(com[0], com[1], com[2]),
            inertia_diagonal=(inertia[0], inertia[1], inertia[2]),
            source=self.text(record, 'source', 'payload.source'))

    def missions(self, configurations: Mapping[str, NamedConfiguration]
                 ) -> tuple[Mission, ...]:
        if self.document.get('missions') is None:
            return ()
        result: list[Mission] = []
        for index, record in enumerate(self.records('missions')):
            name = self.text(record, 'name', f'missions[{index}].name')
            field = f'missions[{index}] ({name})'
            if any(mission.name == name for mission in result):
                raise self.fail(f'{field}.name', f'duplicate mission name {name!r}')
            start = self.text(record, 'start', f'{field}.start')
            if start not in configurations:
                raise self.fail(f'{field}.start', f'unknown configuration {start!r}')
            raw_legs = self.get(record, 'legs', f'{field}.legs')
            if not isinstance(raw_legs, list) or not raw_legs:
                raise self.fail(f'{field}.legs', 'must be a non-empty list')
            legs = []
            here = start
            for leg_index, leg in enumerate(raw_legs):
                leg_field = f'{field}.legs[{leg_index}]'
                goal = self.text(leg, 'goal', f'{leg_field}.goal')
                if goal not in configurations:
                    raise self.fail(f'{leg_field}.goal', f'unknown configuration {goal!r}')
                if goal == here:
                    raise self.fail(f'{leg_field}.goal', f'the leg starts at {goal!r} already')
                event = leg.get('payload')
                if event is not None and event not in PAYLOAD_EVENTS:
                    raise self.fail(f'{leg_field}.payload',
                                    f'must be one of {PAYLOAD_EVENTS}, got {event!r}')
                legs.append(MissionLeg(start=here, goal=goal, payload_event=event))
                here = goal
            result.append(Mission(
                name=name, description=self.text(record, 'description', f'{field}.description'),
                start=start, legs=tuple(legs), source=self.text(record, 'source',
                                                                f'{field}.source')))
        return tuple(result)

    def imu(self) -> ImuSpec | None:
        record = self.document.get('imu')
        if record is None:
            return None

        def density(key: str) -> float:
            return self.number(record, key, f'imu.{key}', non_negative=True)

        return ImuSpec(
            frame=self.text(record, 'frame', 'imu.frame'),
            accelerometer_noise_density=density('accelerometer_noise_density'),
            accelerometer_bias=density('accelerometer_bias'),
            gyro_noise_density=math.radians(density('gyro_noise_density_deg')),
            gyro_bias=math.radians(density('gyro_bias_deg')),
            source=self.text(record, 'source', 'imu.source'))

    def clearance(self) -> ClearanceSettings | None:
        record = self.document.get('clearance')
        if record is None:
            return None
        on_ground = self.get(record, 'scoop_on_ground', 'clearance.scoop_on_ground', [])
        known = {config.get('name') for config in self.records('configurations')}
        if not isinstance(on_ground, list) or any(name not in known for name in on_ground):
            raise self.fail('clearance.scoop_on_ground',
                            f'must list named configurations, got {on_ground!r}')
        return ClearanceSettings(
            scoop_on_ground=tuple(on_ground),
            scoop_radius=self.number(record, 'scoop_radius', 'clearance.scoop_radius',
                                     non_negative=True),
            sample_spacing=self.number(record, 'sample_spacing', 'clearance.sample_spacing',
                                       positive=True),
            source=self.text(record, 'source', 'clearance.source'))

    def arm_length_variants(self) -> dict[str, tuple[float, float]]:
        variants = self.get(self.document, 'arm_length_variants', 'arm_length_variants')
        result = {}
        for name, record in variants.items():
            if name == 'source':
                continue
            field = f'arm_length_variants.{name}'
            result[name] = (self.number(record, 'upper_arm', f'{field}.upper_arm', positive=True),
                            self.number(record, 'forearm', f'{field}.forearm', positive=True))
        return result

    def configurations(self, dof: int, lower: FloatArray, upper: FloatArray
                       ) -> tuple[NamedConfiguration, ...]:
        result: list[NamedConfiguration] = []
        for index, record in enumerate(self.records('configurations')):
            name = self.text(record, 'name', f'configurations[{index}].name')
            field = f'configurations[{index}] ({name})'
            if any(config.name == name for config in result):
                raise self.fail(f'{field}.name', f'duplicate configuration name {name!r}')
            positions_deg = self.vector(
                self.get(record, 'positions_deg', f'{field}.positions_deg'),
                f'{field}.positions_deg', dof)
            positions = tuple(math.radians(value) for value in positions_deg)
            self.check_within_limits(positions, lower, upper, f'{field}.positions_deg')
            target = record.get('cartesian_target')
            result.append(NamedConfiguration(
                name=name,
                description=self.text(record, 'description', f'{field}.description'),
                positions=positions,
                cartesian_target=None if target is None
                else self.vector(target, f'{field}.cartesian_target', 3),
                source=self.text(record, 'source', f'{field}.source'),
            ))
        return tuple(result)

    def scenarios(self, dof: int, lower: FloatArray, upper: FloatArray,
                  configurations: Mapping[str, NamedConfiguration],
                  section: str = 'scenarios') -> tuple[Route, ...]:
        """The routes listed under section: `scenarios` (the report's) or `routes` (optional)."""
        if section != 'scenarios' and self.document.get(section) is None:
            return ()
        result = []
        for index, record in enumerate(self.records(section)):
            name = self.text(record, 'name', f'{section}[{index}].name')
            field = f'{section}[{index}] ({name})'
            endpoints = {}
            for key in ('start', 'goal'):
                value = self.text(record, key, f'{field}.{key}')
                if value not in configurations:
                    raise self.fail(f'{field}.{key}', f'unknown configuration {value!r}')
                endpoints[key] = value
            raw_points = self.get(record, 'via_points_deg', f'{field}.via_points_deg')
            if not isinstance(raw_points, list) or len(raw_points) < 2:
                raise self.fail(f'{field}.via_points_deg', 'must list at least 2 via points')
            via_points = []
            for point_index, point in enumerate(raw_points):
                point_field = f'{field}.via_points_deg[{point_index}]'
                radians = tuple(math.radians(value)
                                for value in self.vector(point, point_field, dof))
                self.check_within_limits(radians, lower, upper, point_field)
                via_points.append(radians)
            for key, point in (('start', via_points[0]), ('goal', via_points[-1])):
                expected = configurations[endpoints[key]].positions
                if not np.allclose(point, expected, atol=1e-9):
                    which = 'first' if key == 'start' else 'last'
                    raise self.fail(f'{field}.via_points_deg',
                                    f'the {which} via point must equal the {key} configuration '
                                    f'{endpoints[key]!r}')
            times = self.get(record, 'segment_times', f'{field}.segment_times')
            times = self.vector(times, f'{field}.segment_times', len(via_points) - 1) \
                if isinstance(times, list) and len(times) == len(via_points) - 1 else None
            if times is None:
                raise self.fail(f'{field}.segment_times',
                                f'must list {len(via_points) - 1} times, one per segment')
            for time_index, value in enumerate(times):
                if value <= 0.0:
                    raise self.fail(f'{field}.segment_times[{time_index}]',
                                    f'must be > 0, got {value}')
            result.append(Route(
                name=name, start=endpoints['start'], goal=endpoints['goal'],
                via_points=tuple(via_points), segment_times=times,
                acceleration_scale=self.number(record, 'acceleration_scale',
                                               f'{field}.acceleration_scale', positive=True),
                source=self.text(record, 'source', f'{field}.source'),
            ))
        return tuple(result)

    def check_within_limits(self, positions: Sequence[float], lower: FloatArray,
                            upper: FloatArray, field: str) -> None:
        for joint_index, value in enumerate(positions):
            if not lower[joint_index] - 1e-12 <= value <= upper[joint_index] + 1e-12:
                raise self.fail(f'{field}[{joint_index}]',
                                f'{math.degrees(value):.4g} deg is outside the joint limits '
                                f'[{math.degrees(lower[joint_index]):.4g}, '
                                f'{math.degrees(upper[joint_index]):.4g}] deg')
