"""MoveIt 2 configuration of the Kapvik arm, generated from the description like the URDF.

Three files in the package's config/ folder (docs/moveit.md shows how to use them):

- `kapvik.srdf`: the planning group `arm`, the chain of the four joints from the arm base
  to the tool frame; each named configuration as a group state; the link pairs that MoveIt
  need not check against each other.
- `moveit_controllers.yaml`: moveit_simple_controller_manager pointed at the arm's
  trajectory controller, `/arm_controller/follow_joint_trajectory`.
- `joint_limits.yaml`: the speed and acceleration limits in MoveIt's form.

The collision pairs: the links joined by a joint ("Adjacent"). No pair is listed as "Never"
in collision: the description's geometry is planar (every tube on the arm's plane, the
housings on the joint axes), and with the elbow at 0 the forearm folds back along the
upper arm, which puts the wrist 0.02 m from the shoulder axis (upper arm 0.44 m, forearm
0.46 m), so in stowage the scoop touches the azimuth and shoulder housings and the forearm
lies along the upper arm: every pair of links with geometry meets somewhere in the joint
ranges. The scoop is the last link of the chain with no joint of its own, so there is no
end effector group: MoveIt puts its goal marker on the group's tip, the tool frame.

Command line (`make moveit` runs the first)::

    python -m kapvik_description.moveit_config --write   # regenerate the committed files
    python -m kapvik_description.moveit_config --check   # exit 1 if one of them is stale
    python -m kapvik_description.moveit_config           # print them
"""

from __future__ import annotations

from collections.abc import Sequence
import math
import pathlib
import sys
import xml.etree.ElementTree as ElementTree

import yaml

from kapvik_description import generated
from kapvik_description.model import RobotDescription, load_description, share_directory
from kapvik_description.urdf import number

SRDF_FILE = 'kapvik.srdf'
CONTROLLERS_FILE = 'moveit_controllers.yaml'
JOINT_LIMITS_FILE = 'joint_limits.yaml'
GROUP = 'arm'
# The trajectory controller's name and action namespace as ros2_controllers' JTC has them:
# its action is /<controller>/<action_ns>.
CONTROLLER = 'arm_controller'
ACTION_NS = 'follow_joint_trajectory'
GENERATED_BY = ('Generated from config/kapvik.yaml by `make moveit`. Do not edit by hand: '
                'edit the YAML and run `make moveit` again; tests/test_moveit_config.py fails '
                'when this copy is stale.')   # (no double hyphen: XML comments may not hold one)


def config_path(name: str) -> pathlib.Path:
    """A committed file of config/: the installed share folder, or the source tree."""
    return share_directory() / 'config' / name


def adjacent_links(robot: RobotDescription) -> list[tuple[str, str]]:
    """(parent, child) of every joint of the URDF, the tool frame's fixed joint last."""
    links = [robot.base_frame, *(joint.child_link for joint in robot.joints), robot.tool_frame]
    return list(zip(links[:-1], links[1:], strict=True))


def generate_srdf(robot: RobotDescription) -> str:
    """The SRDF text (deterministic: same description, same bytes)."""
    root = ElementTree.Element('robot', name=robot.name)
    root.append(ElementTree.Comment(f' {GENERATED_BY} '))
    group = ElementTree.SubElement(root, 'group', name=GROUP)
    ElementTree.SubElement(group, 'chain', base_link=robot.base_frame,
                           tip_link=robot.tool_frame)
    for configuration in robot.configurations:
        state = ElementTree.SubElement(root, 'group_state', name=configuration.name,
                                       group=GROUP)
        for name, value in zip(robot.joint_names, configuration.positions, strict=True):
            ElementTree.SubElement(state, 'joint', name=name, value=number(value))
    for parent, child in adjacent_links(robot):
        ElementTree.SubElement(root, 'disable_collisions', link1=parent, link2=child,
                               reason='Adjacent')
    ElementTree.indent(root, space='  ')
    return '<?xml version="1.0"?>\n' + ElementTree.tostring(root, encoding='unicode') + '\n'


def _comment(text: str) -> str:
    return f'# {text}\n'


def generate_controllers(robot: RobotDescription) -> str:
    """moveit_controllers.yaml: MoveIt's simple controller manager and the arm controller."""
    config = {
        'moveit_controller_manager':
            'moveit_simple_controller_manager/MoveItSimpleControllerManager',
        'moveit_simple_controller_manager': {
            'controller_names': [CONTROLLER],
            CONTROLLER: {'type': 'FollowJointTrajectory', 'action_ns': ACTION_NS,
                         'default': True, 'joints': list(robot.joint_names)},
        },
    }
    return (_comment(GENERATED_BY)
            + _comment(f'MoveIt sends its trajectories to /{CONTROLLER}/{ACTION_NS} '
                       '(control_msgs/action/FollowJointTrajectory).')
            + yaml.safe_dump(config, sort_keys=False))


def yaml_number(value: float) -> str:
    """`number` as a YAML float: YAML 1.1 (PyYAML) reads 1e-05 as a string, 1.0e-05 not."""
    text = number(value)
    mantissa, _, exponent = text.partition('e')
    if exponent and '.' not in mantissa:
        text = f'{mantissa}.0e{exponent}'
    return text if ('.' in text or 'e' in text) else f'{text}.0'


def generate_joint_limits(robot: RobotDescription) -> str:
    """joint_limits.yaml in MoveIt's form, each number with where it comes from."""
    motor = robot.motor
    rpm = motor.max_speed * 60.0 / (2.0 * math.pi)
    lines = [
        _comment(GENERATED_BY),
        _comment('From kapvik.yaml (the URDF has the same speed limits; MoveIt takes the '
                 'joint ranges from the URDF):'),
        _comment('  max_velocity = motor.max_speed_rpm / gear_ratio, the motor at full speed;'),
        _comment('  max_acceleration = motor.rated_torque / (motor.rotor_inertia x gear_ratio), '
                 'the motor-limited'),
        _comment('  acceleration: all of the torque on the rotor, none left for gravity and '
                 'the links. Hence the'),
        _comment('  default acceleration scaling: planning.default_acceleration_scale, what '
                 'the planner uses.'),
        'default_velocity_scaling_factor: 1.0\n',
        'default_acceleration_scaling_factor: '
        f'{yaml_number(robot.planning.default_acceleration_scale)}\n',
        'joint_limits:\n',
    ]
    for index, joint in enumerate(robot.joints):
        gear = f'{joint.gear_ratio:g}'
        lines += [
            f'  {joint.name}:\n',
            '    has_velocity_limits: true\n',
            f'    max_velocity: {yaml_number(robot.velocity_limits[index])}'
            f'   # rad/s: {rpm:.6g} rpm at the motor / gear ratio {gear}\n',
            '    has_acceleration_limits: true\n',
            f'    max_acceleration: {yaml_number(robot.max_accelerations[index])}'
            f'   # rad/s^2: {motor.rated_torque:g} N m / '
            f'({motor.rotor_inertia:g} kg m^2 x {gear})\n',
        ]
    return ''.join(lines)


def generated_files(robot: RobotDescription) -> dict[pathlib.Path, str]:
    """The committed path -> the text the description gives now, for each file."""
    return {config_path(SRDF_FILE): generate_srdf(robot),
            config_path(CONTROLLERS_FILE): generate_controllers(robot),
            config_path(JOINT_LIMITS_FILE): generate_joint_limits(robot)}


def main(argv: Sequence[str] | None = None) -> int:
    return generated.run(argv, prog='python -m kapvik_description.moveit_config',
                         description='Generate the Kapvik MoveIt 2 configuration from '
                                     'kapvik.yaml.',
                         files=lambda: generated_files(load_description()),
                         target='make moveit')


if __name__ == '__main__':
    sys.exit(main())
