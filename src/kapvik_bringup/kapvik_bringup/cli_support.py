"""Shared helpers of the `kapvik` subcommands: argument parsing, units, output."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import json
import math
import sys
from typing import Any

import numpy as np
import numpy.typing as npt

from kapvik_description import Attitude, DescriptionError, RobotDescription, load_description


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


def add_common_flags(parser: argparse.ArgumentParser, *, deg: bool = True) -> None:
    """--deg (angles in and out in degrees), --json, --description PATH."""
    if deg:
        parser.add_argument('--deg', action='store_true',
                            help='joint angles and pitch in degrees (default: radians)')
    parser.add_argument('--json', action='store_true', help='machine-readable JSON output')
    parser.add_argument('--description', metavar='PATH', default=None,
                        help='robot description YAML (default: the installed kapvik.yaml)')


def robot_from_args(args: argparse.Namespace) -> RobotDescription:
    try:
        return load_description(getattr(args, 'description', None))
    except DescriptionError as error:
        raise CliError(str(error)) from None


def parse_vector(values: Sequence[str], length: int, name: str, *, degrees: bool = False
                 ) -> npt.NDArray[np.float64]:
    """Finite floats of the given count, converted from degrees when asked."""
    if len(values) != length:
        raise CliError(f'{name} needs {length} values, got {len(values)}')
    result = np.empty(length)
    for index, text in enumerate(values):
        try:
            value = float(text)
        except ValueError:
            raise CliError(f'{name}[{index}] is not a number: {text!r}') from None
        if not math.isfinite(value):
            raise CliError(f'{name}[{index}] must be finite, got {text}')
        result[index] = math.radians(value) if degrees else value
    return result


TILT_HELP = ('the attitude of the rover, ROLL,PITCH (REP 103: roll about x, then pitch about y; '
             'radians, degrees with --deg; a negative first value as --tilt=-5,0)')


def parse_pose(text: str, flag: str, *, degrees: bool = False
               ) -> tuple[tuple[float, float, float], float | None]:
    """X,Y,Z (m) or X,Y,Z,PITCH (rad; deg with degrees): the tool point and its pitch (None:
    free)."""
    values = text.split(',')
    if len(values) not in (3, 4):
        raise CliError(f'{flag} takes X,Y,Z or X,Y,Z,PITCH, got {text!r}')
    x, y, z = (float(value) for value in parse_vector(values[:3], 3, flag))
    pitch = None if len(values) == 3 \
        else float(parse_vector(values[3:], 1, f'{flag} pitch', degrees=degrees)[0])
    return (x, y, z), pitch


def parse_tilt(text: str | None, *, degrees: bool = False) -> Attitude | None:
    """--tilt ROLL,PITCH as an Attitude (None: not given)."""
    if text is None:
        return None
    roll, pitch = parse_vector(text.split(','), 2, 'tilt', degrees=degrees)
    return Attitude(float(roll), float(pitch))


def angle_out(value: Any, degrees: bool) -> Any:
    """Radians to the output unit (numbers, arrays, nested lists)."""
    array = np.asarray(value, dtype=float)
    return np.degrees(array) if degrees else array


def to_jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(key): to_jsonable(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(item) for item in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    return value


def print_json(value: Any) -> None:
    json.dump(to_jsonable(value), sys.stdout, indent=2)
    sys.stdout.write('\n')


def format_vector(values: Any, precision: int = 6) -> str:
    return '[' + ', '.join(f'{float(item):.{precision}g}' for item in np.ravel(values)) + ']'
