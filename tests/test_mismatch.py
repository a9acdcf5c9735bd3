"""ModelMismatch: per-joint factors applied to the description give the plant's true model."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from kapvik_description import RobotDescription
from kapvik_description.mass_model import link_inertias
from kapvik_dynamics.dynamics import ArmDynamics
from kapvik_dynamics.mismatch import JointMismatch, ModelMismatch
from kapvik_dynamics.plant import ArmPlant

Q = np.radians([10.0, 30.0, -40.0, -20.0])


def test_nominal_mismatch_leaves_the_model_as_described(robot: RobotDescription) -> None:
    nominal = ModelMismatch.nominal(robot.dof)
    assert nominal.is_nominal
    true = nominal.apply(robot)
    assert true.joints == robot.joints and true.tool == robot.tool and true.motor == robot.motor
    np.testing.assert_array_equal(ArmDynamics(true).mass_matrix(Q),
                                  ArmDynamics(robot).mass_matrix(Q))


def test_link_mass_scales_the_link_the_joint_moves(robot: RobotDescription) -> None:
    shoulder = robot.joint_names.index('shoulder_joint')
    joints = [JointMismatch() for _ in range(robot.dof)]
    joints[shoulder] = JointMismatch(link_mass=1.2)
    true = ModelMismatch(joints=tuple(joints)).apply(robot)
    nominal_links, true_links = link_inertias(robot), link_inertias(true)
    for index, (nominal_link, true_link) in enumerate(zip(nominal_links, true_links,
                                                          strict=True)):
        factor = 1.2 if index == shoulder else 1.0   # tube and the elbow actuator it carries
        assert true_link.mass == pytest.approx(factor * nominal_link.mass, rel=1e-12)
        np.testing.assert_allclose(true_link.com, nominal_link.com, atol=1e-15)
        np.testing.assert_allclose(true_link.inertia, factor * nominal_link.inertia,
                                   rtol=1e-12, atol=1e-18)
    assert not np.allclose(ArmDynamics(true).gravity_torque(Q),
                           ArmDynamics(robot).gravity_torque(Q))


def test_friction_rotor_and_tool_factors(robot: RobotDescription) -> None:
    joints = tuple(JointMismatch(friction_positive=1.0 + 0.01 * index,
                                 friction_negative=0.9 - 0.01 * index)
                   for index in range(robot.dof))
    mismatch = ModelMismatch(joints=joints, tool_mass=1.3, rotor_inertia=0.8)
    true = mismatch.apply(robot)
    dynamics = ArmDynamics(true)
    np.testing.assert_allclose(dynamics.friction_positive,
                               [1.0 + 0.01 * index for index in range(robot.dof)]
                               * np.asarray(robot.friction_positive), rtol=1e-15)
    np.testing.assert_allclose(dynamics.friction_negative,
                               [0.9 - 0.01 * index for index in range(robot.dof)]
                               * np.asarray(robot.friction_negative), rtol=1e-15)
    np.testing.assert_allclose(true.reflected_inertia, 0.8 * np.asarray(robot.reflected_inertia),
                               rtol=1e-15)
    assert link_inertias(true)[-1].mass == pytest.approx(1.3 * robot.tool.mass)
    # what the controller plans with stays the described robot
    np.testing.assert_array_equal(true.torque_limits, robot.torque_limits)
    np.testing.assert_array_equal(true.lower_limits, robot.lower_limits)


def test_uniform_draws_are_reproducible_and_within_the_spread(robot: RobotDescription) -> None:
    first = ModelMismatch.uniform(robot.dof, 0.1, seed=7)
    assert first == ModelMismatch.uniform(robot.dof, 0.1, seed=7)
    assert first != ModelMismatch.uniform(robot.dof, 0.1, seed=8)
    factors = [value for joint in first.joints for value in dataclasses.astuple(joint)]
    factors += [first.tool_mass, first.rotor_inertia]
    assert len(set(factors)) == len(factors) == 4 * robot.dof + 2
    assert all(0.9 <= value <= 1.1 for value in factors)
    assert ModelMismatch.uniform(robot.dof, 0.0, seed=7).is_nominal
    with pytest.raises(ValueError, match='spread'):
        ModelMismatch.uniform(robot.dof, 1.5, seed=7)


def test_mapping_and_parameters_round_trip(robot: RobotDescription) -> None:
    mismatch = ModelMismatch.uniform(robot.dof, 0.1, seed=3)
    document = mismatch.as_dict(robot.joint_names)
    assert ModelMismatch.from_mapping(document, robot.joint_names) == mismatch
    assert ModelMismatch.from_parameters(robot.dof, mismatch.parameters()) == mismatch
    assert ModelMismatch.from_parameters(robot.dof, {}).is_nominal
    partial = ModelMismatch.from_mapping({'tool_mass': 1.1,
                                          'joints': {'elbow_joint': {'efficiency': 0.9}}},
                                         robot.joint_names)
    assert partial.tool_mass == 1.1 and partial.rotor_inertia == 1.0
    assert partial.torque_gains == (1.0, 1.0, 0.9, 1.0)


@pytest.mark.parametrize('document, problem', [
    ({'masses': 1.0}, 'unknown mismatch keys'),
    ({'joints': {'knee_joint': {'link_mass': 1.0}}}, 'unknown joints'),
    ({'joints': {'elbow_joint': {'gear': 1.0}}}, 'must map some of'),
    ({'tool_mass': -1.0}, 'tool_mass'),
    ({'joints': {'elbow_joint': {'efficiency': float('nan')}}}, 'efficiency'),
])
def test_bad_mismatch_documents_are_refused(robot: RobotDescription, document: dict,
                                            problem: str) -> None:
    with pytest.raises(ValueError, match=problem):
        ModelMismatch.from_mapping(document, robot.joint_names)


def test_plant_delivers_the_torque_scaled_by_the_efficiency(robot: RobotDescription) -> None:
    gains = (1.0, 0.9, 1.1, 1.0)
    plant = ArmPlant(robot, torque_gains=gains)
    command = np.array([1.0, 2.0, -3.0, 1e6])   # the last beyond the motor's limit
    saturated = plant.set_command(command)
    assert saturated.tolist() == [False, False, False, True]
    expected = np.clip(command, -robot.torque_limits, robot.torque_limits) * gains
    np.testing.assert_array_equal(plant.applied_torque, expected)
    plain = ArmPlant(robot)
    plain.set_command(command[:3].tolist() + [1.0])
    np.testing.assert_array_equal(plain.applied_torque, command[:3].tolist() + [1.0])
    with pytest.raises(ValueError, match='torque_gains'):
        ArmPlant(robot, torque_gains=(1.0, 0.0, 1.0, 1.0))
