"""`kapvik fk`, `kapvik ik`, `kapvik jacobian`: the arm's kinematics from the command line.

Positions are in m, joint angles and the tool pitch in rad (or deg with --deg); Jacobians
are always SI (m/rad and rad/rad), whatever unit the joint angles were given in.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np
import numpy.typing as npt

from kapvik_bringup.cli_support import (
    CliError,
    add_common_flags,
    angle_out,
    format_vector,
    parse_vector,
    print_json,
    robot_from_args,
)
from kapvik_dynamics.kinematics import Kinematics, UnreachableError, rpy_from_rotation

FloatArray = npt.NDArray[np.float64]
JOINT_METAVAR = ('Q1', 'Q2', 'Q3', 'Q4')


def register(subparsers: argparse._SubParsersAction) -> None:
    fk = subparsers.add_parser(
        'fk', help='forward kinematics: tool pose and every frame for joint values',
        description='Tool position (m), roll-pitch-yaw, in-plane tool pitch and the pose of '
                    'every MDH frame for the joint values Q1..Q4.')
    _add_joints(fk)
    add_common_flags(fk)
    fk.set_defaults(handler=run_fk)

    ik = subparsers.add_parser(
        'ik', help='closed-form inverse kinematics for a tool position and pitch',
        description='Every branch reaching tool position X Y Z (m) with in-plane tool pitch '
                    'PITCH (theta2 + theta3 + theta4), nearest to the seed first.')
    for name in ('X', 'Y', 'Z'):
        ik.add_argument(name.lower(), metavar=name, help=f'tool {name.lower()} in m')
    ik.add_argument('pitch', metavar='PITCH', help='tool pitch theta2 + theta3 + theta4')
    ik.add_argument('--seed', nargs=4, metavar=JOINT_METAVAR, default=None,
                    help='sort solutions by distance to this configuration (default q = 0)')
    ik.add_argument('--all', action='store_true',
                    help='also list the solutions outside the joint limits')
    add_common_flags(ik)
    ik.set_defaults(handler=run_ik)

    jacobian = subparsers.add_parser(
        'jacobian', help='geometric Jacobian, reduced Jacobian and manipulability',
        description='6x4 geometric Jacobian [v; w] of the tool point, the 4x4 reduced '
                    'Jacobian (vx, vy, vz, pitch rate), its determinant, manipulability and '
                    'the singularities at Q1..Q4.')
    _add_joints(jacobian)
    jacobian.add_argument('--frame', choices=('base', 'tool'), default='base',
                          help='axes in which J is expressed (default base; J_reduced is '
                               'always in base axes)')
    add_common_flags(jacobian)
    jacobian.set_defaults(handler=run_jacobian)


def _add_joints(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('q', nargs='*', metavar='Q', help='joint values Q1 Q2 Q3 Q4')


def _kinematics(args: argparse.Namespace) -> Kinematics:
    try:
        return Kinematics(robot_from_args(args))
    except ValueError as error:
        raise CliError(str(error)) from None


def _joints(args: argparse.Namespace) -> FloatArray:
    return parse_vector(args.q, 4, 'q', degrees=args.deg)


def _vector(values: Any, precision: int = 6) -> str:
    """format_vector without negative zeros (-0 + 0.0 is +0)."""
    return format_vector(np.asarray(values, dtype=float) + 0.0, precision)


def _pose(name: str, pose: FloatArray, degrees: bool) -> dict[str, Any]:
    return {'name': name, 'position': pose[:3, 3], 'rpy': angle_out(rpy_from_rotation(pose),
                                                                    degrees),
            'matrix': pose}


def forward(kinematics: Kinematics, q: FloatArray, degrees: bool) -> dict[str, Any]:
    poses = kinematics.frame_poses(q)
    frames = [_pose(name, pose, degrees)
              for name, pose in zip(kinematics.frame_names, poses, strict=True)]
    return {
        'angle_unit': 'deg' if degrees else 'rad',
        'q': angle_out(q, degrees),
        'position': frames[-1]['position'],
        'rpy': frames[-1]['rpy'],
        'pitch': float(angle_out(kinematics.tool_pitch(q), degrees)),
        'frames': frames,
        'singularities': list(kinematics.singularities(q)),
    }


def run_fk(args: argparse.Namespace) -> int:
    kinematics = _kinematics(args)
    result = forward(kinematics, _joints(args), args.deg)
    if args.json:
        print_json(result)
        return 0
    unit = result['angle_unit']
    print(f'{kinematics.frame_names[-1]} position (m): {_vector(result["position"])}')
    print(f'rpy ({unit}): {_vector(result["rpy"])}   pitch theta2+theta3+theta4 '
          f'({unit}): {result["pitch"]:.6g}')
    if result['singularities']:
        print(f'singular: {", ".join(result["singularities"])}')
    print(f'{"frame":<16}{"x (m)":>10}{"y (m)":>10}{"z (m)":>10}   rpy ({unit})')
    for frame in result['frames']:
        x, y, z = frame['position']
        print(f'{frame["name"]:<16}{x + 0.0:>10.4f}{y + 0.0:>10.4f}{z + 0.0:>10.4f}   '
              f'{_vector(frame["rpy"], 5)}')
    return 0


def inverse(kinematics: Kinematics, position: FloatArray, pitch: float,
            seed: FloatArray | None, include_invalid: bool, degrees: bool) -> dict[str, Any]:
    try:
        solutions = kinematics.inverse(position, pitch, seed, include_invalid=include_invalid)
    except UnreachableError as error:
        raise CliError(str(error)) from None
    return {
        'angle_unit': 'deg' if degrees else 'rad',
        'position': position,
        'pitch': float(angle_out(pitch, degrees)),
        'seed': None if seed is None else angle_out(seed, degrees),
        'solutions': [{'q': angle_out(solution.q, degrees), 'branch': solution.branch,
                       'within_limits': solution.within_limits,
                       'distance': float(angle_out(solution.distance, degrees))}
                      for solution in solutions],
    }


def run_ik(args: argparse.Namespace) -> int:
    kinematics = _kinematics(args)
    position = parse_vector([args.x, args.y, args.z], 3, 'position')
    pitch = float(parse_vector([args.pitch], 1, 'pitch', degrees=args.deg)[0])
    seed = None if args.seed is None else parse_vector(args.seed, 4, 'seed', degrees=args.deg)
    result = inverse(kinematics, position, pitch, seed, args.all, args.deg)
    if args.json:
        print_json(result)
        return 0
    unit = result['angle_unit']
    print(f'{len(result["solutions"])} solution(s) for position {_vector(position)} m, '
          f'pitch {result["pitch"]:.6g} {unit}, nearest to '
          f'{"q = 0" if seed is None else "the seed"} first:')
    for solution in result['solutions']:
        validity = 'within limits' if solution['within_limits'] else 'OUTSIDE the limits'
        print(f'  {solution["branch"]:<32}q ({unit}) = {_vector(solution["q"]):<44}'
              f'{validity}')
    return 0


def jacobians(kinematics: Kinematics, q: FloatArray, frame: str, degrees: bool
              ) -> dict[str, Any]:
    reduced = kinematics.reduced_jacobian(q)
    return {
        'angle_unit': 'deg' if degrees else 'rad',
        'q': angle_out(q, degrees),
        'frame': frame,
        'J': kinematics.jacobian(q, frame),
        'J_reduced': reduced,
        'det': float(np.linalg.det(reduced)),
        'manipulability': float(kinematics.manipulability(q)),
        'singularities': list(kinematics.singularities(q)),
    }


def run_jacobian(args: argparse.Namespace) -> int:
    kinematics = _kinematics(args)
    result = jacobians(kinematics, _joints(args), args.frame, args.deg)
    if args.json:
        print_json(result)
        return 0
    print(f'J (6x4, rows vx vy vz wx wy wz in {result["frame"]} axes; m/rad, rad/rad):')
    for row in result['J']:
        print('  ' + ''.join(f'{value:>11.5f}' for value in row))
    print('J_reduced (rows vx vy vz in base axes, pitch rate):')
    for row in result['J_reduced']:
        print('  ' + ''.join(f'{value:>11.5f}' for value in row))
    singular = ', '.join(result['singularities']) or 'none'
    print(f'det J_reduced = {result["det"]:.6g} m^3, manipulability = '
          f'{result["manipulability"]:.6g} m^3, singular: {singular}')
    return 0
