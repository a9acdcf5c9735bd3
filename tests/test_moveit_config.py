"""The MoveIt 2 configuration generated from the description: up to date, and every joint
and link it names is one of the URDF's."""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree

import numpy as np
import pytest
import yaml

from kapvik_description import RobotDescription, moveit_config, urdf
from kapvik_description.moveit_config import (
    CONTROLLERS_FILE,
    JOINT_LIMITS_FILE,
    SRDF_FILE,
    config_path,
)
from kapvik_dynamics.kinematics import Kinematics


@pytest.fixture(scope='module')
def urdf_tree() -> ElementTree.Element:
    return ElementTree.parse(urdf.urdf_path()).getroot()


@pytest.fixture(scope='module')
def srdf() -> ElementTree.Element:
    return ElementTree.parse(config_path(SRDF_FILE)).getroot()


def urdf_joints(tree: ElementTree.Element) -> dict[str, tuple[str, str, str]]:
    """name -> (type, parent link, child link)."""
    return {joint.get('name'): (joint.get('type'), joint.find('parent').get('link'),
                                joint.find('child').get('link'))
            for joint in tree.iter('joint')}


def test_committed_files_are_up_to_date(robot: RobotDescription) -> None:
    assert robot.name == 'kapvik_arm'
    assert moveit_config.main(['--check']) == 0


def test_check_fails_on_a_stale_copy(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setattr(moveit_config, 'config_path', lambda name: tmp_path / name)
    (tmp_path / SRDF_FILE).write_text('<robot name="old"/>\n')
    assert moveit_config.main(['--check']) == 1
    error = capsys.readouterr().err
    assert f'{SRDF_FILE} is stale' in error and 'make moveit' in error
    assert moveit_config.main(['--write']) == 0
    assert sorted(path.name for path in tmp_path.iterdir()) == sorted(
        [SRDF_FILE, CONTROLLERS_FILE, JOINT_LIMITS_FILE])
    assert moveit_config.main(['--check']) == 0


def test_srdf_group_is_the_urdf_chain_of_the_four_joints(robot, urdf_tree, srdf) -> None:
    assert srdf.get('name') == urdf_tree.get('name') == robot.name
    (group,) = srdf.findall('group')
    (chain,) = group.findall('chain')
    assert group.get('name') == 'arm'
    # walk the URDF from the tip link up to the base link
    by_child = {child: (name, kind, parent)
                for name, (kind, parent, child) in urdf_joints(urdf_tree).items()}
    link, moving = chain.get('tip_link'), []
    while link != chain.get('base_link'):
        name, kind, link = by_child[link]
        if kind != 'fixed':
            moving.insert(0, name)
    assert moving == list(robot.joint_names) and len(moving) == 4
    assert chain.get('tip_link') == robot.tool_frame


def test_group_states_are_the_named_configurations(robot, urdf_tree, srdf) -> None:
    limits = {joint.get('name'): joint.find('limit') for joint in urdf_tree.iter('joint')
              if joint.find('limit') is not None}
    states = srdf.findall('group_state')
    assert [state.get('name') for state in states] == list(robot.configuration_names)
    for state in states:
        assert state.get('group') == 'arm'
        values = {joint.get('name'): float(joint.get('value')) for joint in state}
        assert list(values) == list(robot.joint_names)   # each joint once, in chain order
        assert tuple(values.values()) == robot.configuration(state.get('name')).positions
        for name, value in values.items():
            assert float(limits[name].get('lower')) <= value <= float(limits[name].get('upper'))


def test_disabled_collisions_are_the_adjacent_links(urdf_tree, srdf) -> None:
    links = {link.get('name') for link in urdf_tree.iter('link')}
    pairs = {(pair.get('link1'), pair.get('link2')): pair.get('reason')
             for pair in srdf.findall('disable_collisions')}
    assert set(pairs) == {(parent, child) for _, parent, child in urdf_joints(urdf_tree).values()}
    assert set(pairs.values()) == {'Adjacent'}
    assert {link for pair in pairs for link in pair} <= links


def test_no_pair_of_links_is_apart_in_every_pose(robot) -> None:
    """Why the SRDF lists no "Never" pair: in stowage the folded forearm brings the wrist
    within a tube radius of the arm base, so the scoop and the forearm tube reach into the
    azimuth and shoulder housings there."""
    wrist = Kinematics(robot).tool_position(robot.configuration('stowage').positions)
    tube_radius = robot.joints[2].tube.outer_radius
    assert np.linalg.norm(wrist) < tube_radius + urdf.HOUSING_RADIUS
    assert np.linalg.norm(wrist) < urdf.TOOL_VISUAL_RADIUS + urdf.HOUSING_RADIUS


def test_controllers_point_at_the_arm_controller_action(robot, urdf_tree) -> None:
    config = yaml.safe_load(config_path(CONTROLLERS_FILE).read_text())
    assert config['moveit_controller_manager'] == \
        'moveit_simple_controller_manager/MoveItSimpleControllerManager'
    manager = config['moveit_simple_controller_manager']
    assert manager['controller_names'] == ['arm_controller']
    controller = manager['arm_controller']
    assert (controller['type'], controller['action_ns'], controller['default']) == \
        ('FollowJointTrajectory', 'follow_joint_trajectory', True)
    moving = [name for name, (kind, _, _) in urdf_joints(urdf_tree).items() if kind != 'fixed']
    assert controller['joints'] == moving == list(robot.joint_names)


def test_joint_limits_are_the_descriptions(robot, urdf_tree) -> None:
    config = yaml.safe_load(config_path(JOINT_LIMITS_FILE).read_text())
    assert config['default_velocity_scaling_factor'] == 1.0
    assert config['default_acceleration_scaling_factor'] == \
        robot.planning.default_acceleration_scale
    limits = config['joint_limits']
    assert list(limits) == list(robot.joint_names)
    urdf_limits = {joint.get('name'): joint.find('limit') for joint in urdf_tree.iter('joint')}
    for index, name in enumerate(robot.joint_names):
        entry = limits[name]
        assert entry['has_velocity_limits'] is True and entry['has_acceleration_limits'] is True
        # exact: the same doubles as the URDF and the model
        assert entry['max_velocity'] == float(urdf_limits[name].get('velocity'))
        assert entry['max_velocity'] == robot.velocity_limits[index]
        assert entry['max_acceleration'] == robot.max_accelerations[index]


def testyaml_numbers_read_back_as_floats() -> None:
    for value in (1e-05, 5e-3, 0.0, 2.0, 0.12840636639672565, 1.5e+20):
        text = moveit_config.yaml_number(value)
        assert yaml.safe_load(f'x: {text}')['x'] == value and '.' in text, text
