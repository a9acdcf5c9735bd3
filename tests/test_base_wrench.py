"""Loads on the rover deck (the base wrench) and the payload in the scoop, against Pinocchio."""

from __future__ import annotations

import numpy as np
import pinocchio
import pytest

from kapvik_description import RobotDescription
from kapvik_description.model import Payload
from kapvik_dynamics.dynamics import ArmDynamics
from kapvik_dynamics.pinocchio_model import build_pinocchio_model, tool_frame_id

RELATIVE = 1e-9


def sample_payload(robot: RobotDescription) -> Payload:
    assert robot.sample is not None
    return robot.sample.payload()


def pinocchio_with_payload(robot: RobotDescription, payload: Payload | None
                           ) -> tuple[pinocchio.Model, pinocchio.Data]:
    """The URDF model of the empty arm, the payload appended as a body of the last joint."""
    model = build_pinocchio_model(robot)
    if payload is not None:
        tool = model.frames[tool_frame_id(model, robot.tool_frame)]
        body = pinocchio.Inertia(payload.mass, np.array(payload.center_of_mass),
                                 np.diag(payload.inertia_diagonal))
        model.appendBodyToJoint(tool.parentJoint, body, tool.placement)
    return model, model.createData()


def random_states(robot: RobotDescription, count: int, seed: int
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = rng.uniform(robot.lower_limits, robot.upper_limits, (count, robot.dof))
    qd = rng.uniform(-3.0, 3.0, (count, robot.dof)) * robot.velocity_limits
    qdd = rng.uniform(-10.0, 10.0, (count, robot.dof)) * robot.max_accelerations
    return q, qd, qdd


@pytest.mark.parametrize('backend', ['numpy', 'pinocchio'])
@pytest.mark.parametrize('with_payload', [False, True])
def test_base_wrench_at_rest_is_the_moving_arms_weight_and_its_moment(
        robot: RobotDescription, with_payload: bool, backend: str) -> None:
    payload = sample_payload(robot) if with_payload else None
    dynamics = ArmDynamics(robot.with_payload(payload), backend=backend)
    model, data = pinocchio_with_payload(robot, payload)
    moving_mass = pinocchio.computeTotalMass(model)
    # the moving arm: every link's tube and actuator but the azimuth actuator on the deck
    expected_mass = sum(joint.tube.mass(robot.joints[index + 1].mdh.a)
                        for index, joint in enumerate(robot.joints) if joint.tube is not None) \
        + sum(joint.actuator_mass for joint in robot.joints[1:]) + robot.tool.mass \
        + (payload.mass if payload else 0.0)
    assert moving_mass == pytest.approx(expected_mass, rel=1e-12)
    weight = moving_mass * robot.gravity
    zeros = np.zeros(robot.dof)
    for q in [*(config.positions for config in robot.configurations),
              *random_states(robot, 20, seed=3)[0]]:
        wrench = dynamics.base_wrench(q, zeros, zeros)
        com = pinocchio.centerOfMass(model, data, np.asarray(q, dtype=float))
        np.testing.assert_allclose(wrench[:3], [0.0, 0.0, -weight], atol=1e-12 * weight)
        np.testing.assert_allclose(wrench[3:], np.cross(com, [0.0, 0.0, -weight]),
                                   atol=1e-12 * weight)


@pytest.mark.parametrize('backend', ['numpy', 'pinocchio'])
@pytest.mark.parametrize('with_payload', [False, True])
def test_base_wrench_in_motion_matches_pinocchios_joint_1_force(
        robot: RobotDescription, with_payload: bool, backend: str) -> None:
    payload = sample_payload(robot) if with_payload else None
    dynamics = ArmDynamics(robot.with_payload(payload), backend=backend)
    model, data = pinocchio_with_payload(robot, payload)
    for q, qd, qdd in zip(*random_states(robot, 200, seed=5), strict=True):
        pinocchio.rnea(model, data, q, qd, qdd)
        # base on link 1, in world axes about the origin (joint 1's parent is the world;
        # rnea updates liMi, not oMi)
        on_link_1 = data.liMi[1].act(data.f[1])
        reference = -np.concatenate((on_link_1.linear, on_link_1.angular))
        ours = dynamics.base_wrench(q, qd, qdd)
        assert np.linalg.norm(ours - reference) <= RELATIVE * np.linalg.norm(reference)
        # the moment about the azimuth axis is the reaction of the azimuth drive's torque
        assert ours[5] == pytest.approx(-dynamics.rnea(q, qd, qdd)[0], rel=1e-9, abs=1e-12)


def test_base_wrench_rejects_bad_input(robot: RobotDescription) -> None:
    dynamics = ArmDynamics(robot)
    with pytest.raises(ValueError, match='qd'):
        dynamics.base_wrench(np.zeros(4), [0.0, np.nan, 0.0, 0.0], np.zeros(4))
    with pytest.raises(ValueError, match='q must have shape'):
        dynamics.base_wrench(np.zeros(3), np.zeros(4), np.zeros(4))


@pytest.mark.parametrize('backend', ['numpy', 'pinocchio'])
def test_payload_gravity_torque_matches_pinocchio_with_the_body_appended(
        robot: RobotDescription, backend: str) -> None:
    payload = sample_payload(robot)
    loaded = ArmDynamics(robot.with_payload(payload), backend=backend)
    empty = ArmDynamics(robot, backend=backend)
    model, data = pinocchio_with_payload(robot, payload)
    increase = []
    for q in random_states(robot, 200, seed=7)[0]:
        reference = pinocchio.computeGeneralizedGravity(model, data, q)
        ours = loaded.gravity_torque(q)
        assert np.linalg.norm(ours - reference) <= RELATIVE * np.linalg.norm(reference)
        increase.append(np.abs(ours - empty.gravity_torque(q)).max())
    # the sample is felt: its weight 0.14 kg x 3.71 m/s^2 at up to 0.9 m is up to 0.47 N m
    assert 0.1 < max(increase) < payload.mass * robot.gravity * 0.92


def test_payload_mass_is_density_volume_and_fill(robot: RobotDescription) -> None:
    sample = robot.sample
    assert sample is not None
    assert sample.mass == pytest.approx(
        sample.bulk_density * sample.scoop_volume * sample.fill_fraction)
    # a regolith bulk density, not Mars' mean density 3,934 kg/m^3 (brief sec. 8)
    assert 1000.0 <= sample.bulk_density <= 2000.0
    assert sample.mass == pytest.approx(0.139, abs=1e-3)


def test_a_sample_of_another_mass_keeps_its_shape(robot: RobotDescription) -> None:
    sample = robot.sample
    assert sample is not None
    assert sample.payload().mass == sample.mass
    heavier = sample.payload(2.0 * sample.mass)
    assert heavier.mass == pytest.approx(2.0 * sample.mass)
    assert heavier.center_of_mass == sample.center_of_mass
    np.testing.assert_allclose(heavier.inertia_diagonal, 2.0 * np.array(sample.inertia_diagonal))


def test_bad_payload_is_refused_with_its_name(robot: RobotDescription) -> None:
    bad = Payload(name='rock', mass=-1.0, center_of_mass=(0.0, 0.0, 0.0),
                  inertia_diagonal=(0.0, 0.0, 0.0), source='test')
    with pytest.raises(ValueError, match="payload 'rock'"):
        robot.with_payload(bad)
