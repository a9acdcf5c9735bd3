"""Per-joint model mismatch: how the true arm (the plant) differs from the description.

Pure Python (no rclpy). A ModelMismatch holds scale factors, 1.0 meaning "as described":

- per joint (one JointMismatch record each, base to tip):
  - `link_mass`: the mass and inertia of the link the joint moves (its child link): its
    structural tube and the next joint's actuator at its distal end. The tool has its own
    factor, so the last link (which carries only the tool) and the first (whose only mass,
    the shoulder actuator, sits on the azimuth axis) barely feel theirs;
  - `friction_positive` / `friction_negative`: the Coulomb level while qd > 0 / qd < 0;
  - `efficiency`: the gearbox efficiency against the described one: the plant delivers
    `efficiency` times the torque the controller asked for (after the motor's limit), a
    torque gain error the controller's model does not know;
- `tool_mass`: the tool's point mass;
- `rotor_inertia`: the rotor inertia Jm (one motor type on every joint), so G^2 Jm.

`apply(robot)` gives the true model as a RobotDescription (dataclasses.replace of the
joint, tool and motor records): the plant's ArmDynamics is built from it, the limits and
everything kinematic stay the described ones. `torque_gains` is what the plant applies
to its command. The plant's older uniform `mass_scale` / `friction_scale` stay as they
are and compose with this (ArmDynamics takes them; the controller's model has its own
`mass_scale`): a uniform scale times a per-joint factor.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import dataclasses
from dataclasses import dataclass
import math
from typing import Any

import numpy as np

from kapvik_description.model import RobotDescription

JOINT_FACTORS = ('link_mass', 'friction_positive', 'friction_negative', 'efficiency')
ARM_FACTORS = ('tool_mass', 'rotor_inertia')
# ROS parameter of the plant per factor: per-joint factors are double arrays, one value
# per joint (the parameter edge has no records), the arm's are doubles.
PARAMETER_NAMES = {
    'link_mass': 'link_mass_factors',
    'friction_positive': 'friction_positive_factors',
    'friction_negative': 'friction_negative_factors',
    'efficiency': 'efficiency_factors',
    'tool_mass': 'tool_mass_factor',
    'rotor_inertia': 'rotor_inertia_factor',
}


def _factor(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
            or not math.isfinite(value) or value <= 0.0:
        raise ValueError(f'{name} must be a finite factor > 0, got {value!r}')
    return float(value)


@dataclass(frozen=True)
class JointMismatch:
    """Scale factors of one joint's true parameters against the description."""

    link_mass: float = 1.0
    friction_positive: float = 1.0
    friction_negative: float = 1.0
    efficiency: float = 1.0

    def __post_init__(self) -> None:
        for name in JOINT_FACTORS:
            object.__setattr__(self, name, _factor(getattr(self, name), name))


@dataclass(frozen=True)
class ModelMismatch:
    """The true arm against the described one: one JointMismatch per joint, two arm factors."""

    joints: tuple[JointMismatch, ...]
    tool_mass: float = 1.0
    rotor_inertia: float = 1.0

    def __post_init__(self) -> None:
        if not self.joints or not all(isinstance(joint, JointMismatch)
                                      for joint in self.joints):
            raise ValueError('joints must be a non-empty sequence of JointMismatch')
        object.__setattr__(self, 'joints', tuple(self.joints))
        for name in ARM_FACTORS:
            object.__setattr__(self, name, _factor(getattr(self, name), name))

    # -- construction ----------------------------------------------------------------------
    @classmethod
    def nominal(cls, dof: int) -> ModelMismatch:
        return cls(joints=tuple(JointMismatch() for _ in range(dof)))

    @classmethod
    def uniform(cls, dof: int, spread: float, seed: int) -> ModelMismatch:
        """Every factor drawn uniformly in [1 - spread, 1 + spread], reproducibly from seed
        (joint by joint in JOINT_FACTORS order, then the arm's factors)."""
        if not 0.0 <= spread < 1.0:
            raise ValueError(f'spread must be in [0, 1), got {spread!r}')
        generator = np.random.default_rng(seed)
        draws = generator.uniform(1.0 - spread, 1.0 + spread,
                                  size=dof * len(JOINT_FACTORS) + len(ARM_FACTORS)).tolist()
        per_joint = [draws[index * len(JOINT_FACTORS):(index + 1) * len(JOINT_FACTORS)]
                     for index in range(dof)]
        joints = tuple(JointMismatch(**dict(zip(JOINT_FACTORS, values, strict=True)))
                       for values in per_joint)
        tool_mass, rotor_inertia = draws[dof * len(JOINT_FACTORS):]
        return cls(joints=joints, tool_mass=tool_mass, rotor_inertia=rotor_inertia)

    @classmethod
    def from_mapping(cls, document: Any, joint_names: Sequence[str]) -> ModelMismatch:
        """From a YAML mapping: `tool_mass`, `rotor_inertia` and `joints: {name: {factor:
        value}}`; anything left out is 1. Unknown keys and joint names are errors."""
        if document is None:
            document = {}
        if not isinstance(document, Mapping):
            raise ValueError(f'a mismatch must be a mapping, got {document!r}')
        unknown = set(document) - set(ARM_FACTORS) - {'joints'}
        if unknown:
            raise ValueError(f'unknown mismatch keys {sorted(unknown)}; known: joints, '
                             f'{", ".join(ARM_FACTORS)}')
        records = document.get('joints') or {}
        if not isinstance(records, Mapping):
            raise ValueError('mismatch joints must map joint names to factors')
        strangers = set(records) - set(joint_names)
        if strangers:
            raise ValueError(f'unknown joints {sorted(strangers)} in the mismatch; known: '
                             f'{", ".join(joint_names)}')
        joints = []
        for name in joint_names:
            record = records.get(name) or {}
            if not isinstance(record, Mapping) or set(record) - set(JOINT_FACTORS):
                raise ValueError(f'mismatch of {name} must map some of {JOINT_FACTORS} to '
                                 f'factors, got {record!r}')
            joints.append(JointMismatch(**record))
        return cls(joints=tuple(joints), **{name: document[name] for name in ARM_FACTORS
                                            if name in document})

    @classmethod
    def from_parameters(cls, dof: int, values: Mapping[str, Any]) -> ModelMismatch:
        """From the plant's parameters (PARAMETER_NAMES); an empty array means all 1."""
        columns: dict[str, list[float]] = {}
        for name in JOINT_FACTORS:
            column = list(values.get(PARAMETER_NAMES[name]) or [])
            if column and len(column) != dof:
                raise ValueError(f'{PARAMETER_NAMES[name]} needs {dof} factors (or none), '
                                 f'got {column}')
            columns[name] = column or [1.0] * dof
        joints = tuple(JointMismatch(**{name: columns[name][index] for name in JOINT_FACTORS})
                       for index in range(dof))
        return cls(joints=joints, **{name: values.get(PARAMETER_NAMES[name], 1.0)
                                     for name in ARM_FACTORS})

    # -- views -----------------------------------------------------------------------------
    @property
    def dof(self) -> int:
        return len(self.joints)

    @property
    def is_nominal(self) -> bool:
        return self == ModelMismatch.nominal(self.dof)

    @property
    def torque_gains(self) -> tuple[float, ...]:
        """Delivered / commanded joint torque, per joint (the efficiency factors)."""
        return tuple(joint.efficiency for joint in self.joints)

    def as_dict(self, joint_names: Sequence[str]) -> dict[str, Any]:
        """The from_mapping document (for YAML, JSON and bag metadata)."""
        self._check_names(joint_names)
        return {'joints': {name: dataclasses.asdict(joint)
                           for name, joint in zip(joint_names, self.joints, strict=True)},
                'tool_mass': self.tool_mass, 'rotor_inertia': self.rotor_inertia}

    def parameters(self) -> dict[str, Any]:
        """The plant node's parameters for this mismatch (from_parameters inverts it)."""
        values: dict[str, Any] = {
            PARAMETER_NAMES[name]: [getattr(joint, name) for joint in self.joints]
            for name in JOINT_FACTORS}
        values.update({PARAMETER_NAMES[name]: getattr(self, name) for name in ARM_FACTORS})
        return values

    # -- the true model --------------------------------------------------------------------
    def apply(self, robot: RobotDescription) -> RobotDescription:
        """The described robot with the true masses, friction and rotor inertia."""
        self._check_names(robot.joint_names)
        merged = []
        for index, joint in enumerate(robot.joints):
            factors = self.joints[index]
            tube = None if joint.tube is None else dataclasses.replace(
                joint.tube, density=joint.tube.density * factors.link_mass)
            # an actuator rides at the distal end of the previous link: that link's factor
            carrier = self.joints[index - 1].link_mass if index > 0 else 1.0
            merged.append(dataclasses.replace(
                joint, tube=tube, actuator_mass=joint.actuator_mass * carrier,
                friction_positive=joint.friction_positive * factors.friction_positive,
                friction_negative=joint.friction_negative * factors.friction_negative))
        return dataclasses.replace(
            robot, joints=tuple(merged),
            tool=dataclasses.replace(robot.tool, mass=robot.tool.mass * self.tool_mass),
            motor=dataclasses.replace(robot.motor,
                                      rotor_inertia=robot.motor.rotor_inertia
                                      * self.rotor_inertia))

    def _check_names(self, joint_names: Sequence[str]) -> None:
        if len(joint_names) != self.dof:
            raise ValueError(f'the mismatch has {self.dof} joints, the robot {len(joint_names)}')
