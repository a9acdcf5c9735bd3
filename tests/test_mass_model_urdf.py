"""The mass model and the URDF generated from the description, checked against Pinocchio."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ElementTree

import numpy as np
import pinocchio
import pytest

from kapvik_description import RobotDescription, urdf
from kapvik_description.mass_model import link_inertias, tube_body
from kapvik_description.urdf import generate_urdf, rpy_from_rotation, urdf_path
from kapvik_dynamics.pinocchio_model import build_pinocchio_model, tool_frame_id


def mdh_chain(robot: RobotDescription, q: np.ndarray) -> np.ndarray:
    """Report eq. 2 multiplied out: T = prod Rx(alpha) Dx(a) Rz(q + offset) Dz(d)."""
    transform = np.eye(4)
    for joint, value in zip(robot.joints, q, strict=True):
        step = np.eye(4)
        step[:3, :3] = urdf.rotation_x(joint.mdh.alpha)
        transform = transform @ step
        step = np.eye(4)
        step[0, 3] = joint.mdh.a
        transform = transform @ step
        step = np.eye(4)
        step[:3, :3] = urdf.rotation_z(value + joint.mdh.offset)
        step[2, 3] = joint.mdh.d
        transform = transform @ step
    tool = np.eye(4)
    tool[:3, 3] = robot.tool.offset
    return transform @ tool


def test_tube_masses_are_the_course_values(robot: RobotDescription) -> None:
    upper_arm, forearm = robot.joints[1], robot.joints[2]
    assert tube_body(upper_arm, robot.joints[2].mdh.a).mass == pytest.approx(0.368, abs=5e-4)
    assert tube_body(forearm, robot.joints[3].mdh.a).mass == pytest.approx(0.384, abs=5e-4)


def test_tube_inertia_is_the_thin_walled_formula(robot: RobotDescription) -> None:
    joint = robot.joints[1]
    length = robot.joints[2].mdh.a
    body = tube_body(joint, length)
    radial = joint.tube.outer_radius ** 2 + joint.tube.inner_radius ** 2
    assert body.inertia[0, 0] == pytest.approx(body.mass * radial / 2.0, rel=1e-15)
    transverse = body.mass * radial / 4.0 + body.mass * length ** 2 / 12.0
    assert body.inertia[1, 1] == body.inertia[2, 2] == pytest.approx(transverse, rel=1e-15)
    np.testing.assert_allclose(body.com, [length / 2.0, 0.0, 0.0])


def test_links_carry_the_next_actuator_and_the_tool(robot: RobotDescription) -> None:
    links = link_inertias(robot)
    assert [link.name for link in links] == [joint.child_link for joint in robot.joints]
    azimuth, upper_arm, forearm, scoop = links
    # azimuth link: the shoulder actuator, on the azimuth axis (the J1 actuator is on the deck)
    assert azimuth.mass == pytest.approx(1.28)
    np.testing.assert_allclose(azimuth.com, 0.0)
    # upper arm: tube 0.368 kg centred at 0.22 m, elbow actuator 1.39 kg at 0.44 m
    tube = tube_body(robot.joints[1], 0.44)
    assert upper_arm.mass == pytest.approx(tube.mass + 1.39, rel=1e-15)
    assert upper_arm.com[0] == pytest.approx((tube.mass * 0.22 + 1.39 * 0.44) / upper_arm.mass)
    # parallel axes: I_zz about the CoM of the tube + point mass
    expected_izz = tube.inertia[2, 2] + tube.mass * (0.22 - upper_arm.com[0]) ** 2 \
        + 1.39 * (0.44 - upper_arm.com[0]) ** 2
    assert upper_arm.inertia[2, 2] == pytest.approx(expected_izz, rel=1e-12)
    assert upper_arm.inertia[0, 0] == pytest.approx(tube.inertia[0, 0], rel=1e-12)
    # forearm: tube 0.384 kg, wrist actuator 0.67 kg at 0.46 m; scoop: the 0.5 kg tool
    assert forearm.mass == pytest.approx(tube_body(robot.joints[2], 0.46).mass + 0.67)
    assert scoop.mass == pytest.approx(robot.tool.mass)
    np.testing.assert_allclose(scoop.com, robot.tool.offset)
    for link in links:
        np.testing.assert_array_equal(link.inertia, link.inertia.T)
        assert np.all(np.linalg.eigvalsh(link.inertia) >= 0.0)


def test_committed_urdf_is_up_to_date(robot: RobotDescription) -> None:
    assert urdf_path().read_text() == generate_urdf(robot), 'run `make urdf`'
    assert urdf.main(['--check']) == 0


def test_check_fails_on_a_stale_copy(tmp_path, monkeypatch, capsys) -> None:
    stale = tmp_path / 'kapvik.urdf'
    stale.write_text('<robot name="old"/>\n')
    monkeypatch.setattr(urdf, 'urdf_path', lambda: stale)
    assert urdf.main(['--check']) == 1
    assert 'stale' in capsys.readouterr().err
    assert urdf.main(['--write']) == 0
    assert urdf.main(['--check']) == 0


def test_urdf_is_deterministic_and_marked_generated(robot: RobotDescription) -> None:
    text = generate_urdf(robot)
    assert text == generate_urdf(robot)
    assert 'Generated from config/kapvik.yaml by `make urdf`' in text
    assert 'Do not edit by hand' in text
    root = ElementTree.fromstring(text)
    joints = [element for element in root.iter('joint') if element.get('type') == 'revolute']
    assert [joint.get('name') for joint in joints] == list(robot.joint_names)
    for index, joint in enumerate(joints):
        limit = joint.find('limit')
        assert float(limit.get('lower')) == robot.lower_limits[index]
        assert float(limit.get('upper')) == robot.upper_limits[index]
        assert float(limit.get('effort')) == robot.torque_limits[index]
        assert float(limit.get('velocity')) == robot.velocity_limits[index]
        assert joint.find('axis').get('xyz') == '0 0 1'
    links = {link.get('name') for link in root.iter('link')}
    assert {robot.base_frame, robot.tool_frame} <= links
    assert len([visual for visual in root.iter('visual') if visual.find('geometry/cylinder')
                is not None]) >= 2


def test_pinocchio_parses_the_urdf_with_the_mass_model(robot: RobotDescription) -> None:
    model = build_pinocchio_model(robot)
    assert model.nq == model.nv == robot.dof
    assert tuple(model.names[1:]) == robot.joint_names
    for index, link in enumerate(link_inertias(robot), start=1):
        assert model.inertias[index].mass == pytest.approx(link.mass, rel=1e-15)
        np.testing.assert_allclose(model.inertias[index].lever, link.com, atol=1e-15)
        np.testing.assert_allclose(model.inertias[index].inertia, link.inertia, atol=1e-15)
    np.testing.assert_array_equal(model.armature, robot.reflected_inertia)
    np.testing.assert_array_equal(model.gravity.linear, [0.0, 0.0, -robot.gravity])
    assert model.frames[tool_frame_id(model)].name == robot.tool_frame
    assert tool_frame_id(model, robot.tool_frame) == tool_frame_id(model)
    with pytest.raises(ValueError, match='no frame'):
        tool_frame_id(model, 'no_such_frame')


def test_mass_scale_scales_links_only(robot: RobotDescription) -> None:
    nominal, heavy = build_pinocchio_model(robot), build_pinocchio_model(robot, mass_scale=1.1)
    for index in range(1, nominal.njoints):
        assert heavy.inertias[index].mass == pytest.approx(1.1 * nominal.inertias[index].mass)
        np.testing.assert_allclose(heavy.inertias[index].lever, nominal.inertias[index].lever)
    np.testing.assert_array_equal(heavy.armature, nominal.armature)
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match='mass_scale'):
            build_pinocchio_model(robot, mass_scale=bad)


def test_urdf_reproduces_the_mdh_chain_exactly(robot: RobotDescription) -> None:
    model = build_pinocchio_model(robot)
    data = model.createData()
    frame = tool_frame_id(model)
    rng = np.random.default_rng(4)
    for q in rng.uniform(robot.lower_limits, robot.upper_limits, (200, robot.dof)):
        pinocchio.framesForwardKinematics(model, data, q)
        np.testing.assert_allclose(data.oMf[frame].homogeneous, mdh_chain(robot, q),
                                   atol=1e-14)


def test_named_configurations_reach_their_targets(robot: RobotDescription) -> None:
    model = build_pinocchio_model(robot)
    data = model.createData()
    frame = tool_frame_id(model)
    for config in robot.configurations:
        if config.cartesian_target is None:
            continue
        pinocchio.framesForwardKinematics(model, data, np.array(config.positions))
        np.testing.assert_allclose(data.oMf[frame].translation, config.cartesian_target,
                                   atol=1e-4, err_msg=config.name)


@pytest.mark.parametrize('angles', [(0.3, -0.2, 1.1), (0.0, math.pi / 2, 0.0),
                                    (0.4, -math.pi / 2, -0.7), (math.pi, 0.1, -3.0)])
def test_rpy_round_trip_including_gimbal_lock(angles: tuple[float, float, float]) -> None:
    rotation = pinocchio.rpy.rpyToMatrix(*angles)
    np.testing.assert_allclose(pinocchio.rpy.rpyToMatrix(*rpy_from_rotation(rotation)),
                               rotation, atol=1e-15)
