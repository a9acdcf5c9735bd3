"""`kapvik describe`: the robot model, its limits and named configurations."""

from __future__ import annotations

import argparse
import math
from typing import Any

import numpy as np

from kapvik_bringup.cli_support import (
    add_common_flags,
    angle_out,
    format_vector,
    print_json,
    robot_from_args,
)
from kapvik_description import RobotDescription


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser('describe', help='print the robot model')
    add_common_flags(parser)
    parser.set_defaults(handler=run)


def tool_positions(robot: RobotDescription) -> dict[str, list[float]] | None:
    """FK tool position of each named configuration, once the kinematics module exists."""
    try:
        from kapvik_dynamics.kinematics import Kinematics
    except ImportError:
        return None
    kinematics = Kinematics(robot)
    return {config.name: kinematics.tool_position(np.array(config.positions)).tolist()
            for config in robot.configurations}


def describe(robot: RobotDescription, degrees: bool) -> dict[str, Any]:
    positions = tool_positions(robot)
    return {
        'name': robot.name,
        'angle_unit': 'deg' if degrees else 'rad',
        'gravity': robot.gravity,
        'joints': [{
            'name': joint.name,
            'child_link': joint.child_link,
            'mdh': {'alpha': float(angle_out(joint.mdh.alpha, degrees)), 'a': joint.mdh.a,
                    'd': joint.mdh.d, 'offset': float(angle_out(joint.mdh.offset, degrees))},
            'limits': angle_out([joint.lower, joint.upper], degrees),
            'gear_ratio': joint.gear_ratio,
            'actuator_mass': joint.actuator_mass,
            'torque_limit': robot.torque_limits[index],
            'velocity_limit': float(angle_out(robot.velocity_limits[index], degrees)),
            'max_acceleration': float(angle_out(robot.max_accelerations[index], degrees)),
            'source': joint.source,
        } for index, joint in enumerate(robot.joints)],
        'configurations': [{
            'name': config.name,
            'description': config.description,
            'positions': angle_out(config.positions, degrees),
            'tool_position': None if positions is None else positions[config.name],
            'cartesian_target': config.cartesian_target,
        } for config in robot.configurations],
        'scenarios': [{'name': scenario.name, 'start': scenario.start, 'goal': scenario.goal,
                       'duration': math.fsum(scenario.segment_times)}
                      for scenario in robot.scenarios],
    }


def run(args: argparse.Namespace) -> int:
    robot = robot_from_args(args)
    summary = describe(robot, args.deg)
    if args.json:
        print_json(summary)
        return 0
    unit = summary['angle_unit']
    print(f'{robot.name}: {robot.dof} revolute joints, gravity {robot.gravity} m/s^2 '
          f'({robot.source_path})')
    print(f'{"joint":<16}{"alpha":>8}{"a (m)":>8}{"offset":>8}  {"limits (" + unit + ")":<22}'
          f'{"G":>7}{"tau_max":>9}')
    for joint in summary['joints']:
        mdh = joint['mdh']
        print(f'{joint["name"]:<16}{mdh["alpha"]:>8.4g}{mdh["a"]:>8.3g}{mdh["offset"]:>8.4g}  '
              f'{format_vector(joint["limits"], 5):<22}{joint["gear_ratio"]:>7.0f}'
              f'{joint["torque_limit"]:>9.2f}')
    print(f'configurations ({unit}; tool position in m):')
    for config in summary['configurations']:
        where = '' if config['tool_position'] is None else \
            f'  -> tool at {format_vector(config["tool_position"], 4)}'
        print(f'  {config["name"]:<18}{format_vector(config["positions"], 5)}{where}')
    print('scenarios:')
    for scenario in summary['scenarios']:
        print(f'  {scenario["name"]:<38}{scenario["start"]} -> {scenario["goal"]}, '
              f'{scenario["duration"]:g} s')
    return 0
