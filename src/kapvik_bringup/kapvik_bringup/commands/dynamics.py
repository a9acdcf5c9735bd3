"""`kapvik dynamics`: the terms of tau = M qdd + C qd + G + F at one state of the arm.

Joint values in rad, rad/s, rad/s^2 (deg, deg/s, deg/s^2 with --deg); the output is always
SI: M in kg m^2, C in N m s/rad, C qd, G, F and tau in N m. --tilt ROLL,PITCH puts the rover
on a slope (rad, deg with --deg): gravity turns in the arm base (kapvik_description.attitude).
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from kapvik_bringup.cli_support import (
    TILT_HELP,
    CliError,
    add_common_flags,
    angle_out,
    format_vector,
    parse_tilt,
    parse_vector,
    print_json,
    robot_from_args,
)
from kapvik_dynamics.dynamics import ArmDynamics

JOINT_METAVAR = ('Q1', 'Q2', 'Q3', 'Q4')
CONVENTION = 'tau = M qdd + C qd + G + F'


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        'dynamics', help='M, C, C qd, G, F and the inverse-dynamics torque at a state',
        description=f'The dynamics of the arm at joint positions Q, velocities QD and '
                    f'accelerations QDD, with the convention {CONVENTION} (report eq. 14): '
                    f'M includes the reflected rotor inertia G^2 Jm, C is the Christoffel '
                    f'factorisation, F the Coulomb friction of eq. 17 at the sign of QD.')
    parser.add_argument('--q', nargs=4, required=True, metavar=JOINT_METAVAR,
                        help='joint positions')
    parser.add_argument('--qd', nargs=4, metavar=JOINT_METAVAR, default=None,
                        help='joint velocities (default 0)')
    parser.add_argument('--qdd', nargs=4, metavar=JOINT_METAVAR, default=None,
                        help='joint accelerations (default 0)')
    parser.add_argument('--gravity', type=float, default=None, metavar='G',
                        help='gravity in m/s^2 (default: the description, Mars 3.71)')
    parser.add_argument('--tilt', default=None, metavar='ROLL,PITCH',
                        help=f'{TILT_HELP} (default: level)')
    add_common_flags(parser)
    parser.set_defaults(handler=run)


def evaluate(dynamics: ArmDynamics, q: Any, qd: Any, qdd: Any) -> dict[str, Any]:
    """Every term at one state, SI."""
    mass = dynamics.mass_matrix(q)
    coriolis = dynamics.coriolis_matrix(q, qd)
    return {
        'M': mass,
        'C': coriolis,
        'c_qd': dynamics.coriolis_torque(q, qd),
        'G': dynamics.gravity_torque(q),
        'F': dynamics.friction_torque(qd),
        'tau': dynamics.inverse_dynamics(q, qd, qdd),
    }


def run(args: argparse.Namespace) -> int:
    robot = robot_from_args(args)
    q = parse_vector(args.q, robot.dof, 'q', degrees=args.deg)
    qd = np.zeros(robot.dof) if args.qd is None else \
        parse_vector(args.qd, robot.dof, 'qd', degrees=args.deg)
    qdd = np.zeros(robot.dof) if args.qdd is None else \
        parse_vector(args.qdd, robot.dof, 'qdd', degrees=args.deg)
    try:
        attitude = parse_tilt(args.tilt, degrees=args.deg)
        if attitude is not None:
            robot = robot.with_attitude(attitude)
        dynamics = ArmDynamics(robot, gravity=args.gravity)
        terms = evaluate(dynamics, q, qd, qdd)
    except ValueError as error:
        raise CliError(str(error)) from None
    tilt = angle_out([robot.attitude.roll, robot.attitude.pitch], args.deg)
    if args.json:
        print_json({'joint_names': robot.joint_names, 'convention': CONVENTION,
                    'angle_unit': 'deg' if args.deg else 'rad', 'gravity': dynamics.gravity,
                    'attitude': {'roll': tilt[0], 'pitch': tilt[1]},
                    'gravity_vector': dynamics.gravity_vector,
                    'q': angle_out(q, args.deg), 'qd': angle_out(qd, args.deg),
                    'qdd': angle_out(qdd, args.deg), **terms})
        return 0
    unit = 'deg' if args.deg else 'rad'
    print(f'state ({unit}, {unit}/s, {unit}/s^2), gravity {dynamics.gravity} m/s^2:')
    if not robot.attitude.level:
        print(f'  tilt roll {tilt[0]:.6g} {unit}, pitch {tilt[1]:.6g} {unit}: gravity in the '
              f'arm base {format_vector(dynamics.gravity_vector)} m/s^2')
    for name, values in (('q', q), ('qd', qd), ('qdd', qdd)):
        print(f'  {name:<4}{format_vector(angle_out(values, args.deg))}')
    print(f'{CONVENTION}  (SI: kg m^2, N m s/rad, N m)')
    for name in ('M', 'C'):
        print(f'{name} =')
        for row in terms[name]:
            print(f'  {format_vector(row + 0.0)}')   # + 0.0: no negative zeros
    for name, label in (('c_qd', 'C qd'), ('G', 'G'), ('F', 'F'), ('tau', 'tau')):
        print(f'{label:<5}= {format_vector(terms[name] + 0.0)}')
    return 0
