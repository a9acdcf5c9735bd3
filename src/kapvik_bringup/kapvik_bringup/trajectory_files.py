"""Joint trajectories in files, for FollowJointTrajectory goals (`kapvik follow FILE`,
`kapvik sim --follow FILE`): YAML or CSV in, typed arrays out (pure: no ROS).

YAML, the fields of a trajectory_msgs/JointTrajectory and of the goal's tolerances::

    joint_names: [azimuth_joint, shoulder_joint, elbow_joint, wrist_joint]   # any order
    points:
      - {time_from_start: 0.0, positions: [0, 1.5708, 0, 0]}
      - {time_from_start: 20.0, positions: [0.3, 1.2, 0.2, 0], velocities: [0, 0, 0, 0]}
    goal_time_tolerance: 1.0          # s, optional
    path_tolerance: {shoulder_joint: 0.01}   # rad per joint, optional
    goal_tolerance: {shoulder_joint: 0.002}

Positions in rad and rad/s (degrees with `degrees=True`); a field given in one point must
be given in every point (as joint_trajectory_controller requires).

CSV, as `kapvik plan --csv` writes it: a header `t, q_<joint>..., [qd_<joint>...,
qdd_<joint>...]` and one row per point.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import csv
from dataclasses import dataclass, field
import math
import pathlib
from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
FIELDS = ('positions', 'velocities', 'accelerations')
CSV_PREFIXES = {'positions': 'q_', 'velocities': 'qd_', 'accelerations': 'qdd_'}


class TrajectoryFileError(ValueError):
    """The file does not hold a usable trajectory; the message says where."""


@dataclass(frozen=True, eq=False)
class TrajectoryFile:
    joint_names: tuple[str, ...]
    times: FloatArray                       # s from the start, (n,)
    positions: FloatArray                   # rad, (n, joints)
    velocities: FloatArray | None = None    # rad/s
    accelerations: FloatArray | None = None   # rad/s^2
    goal_time_tolerance: float = 0.0        # s; 0: the controller's default
    path_tolerance: Mapping[str, float] = field(default_factory=dict)   # rad per joint
    goal_tolerance: Mapping[str, float] = field(default_factory=dict)

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def goal_in(self, joint_names: Sequence[str]) -> FloatArray:
        """rad: the last point's positions in joint_names' order."""
        order = [self.joint_names.index(name) for name in joint_names]
        goal: FloatArray = self.positions[-1, order]
        return goal


def read_trajectory_file(path: pathlib.Path, *, degrees: bool = False) -> TrajectoryFile:
    """The trajectory of a .yaml/.yml or .csv file (see the module docstring)."""
    if not path.is_file():
        raise TrajectoryFileError(f'{path}: no such file')
    if path.suffix.lower() in ('.yaml', '.yml'):
        return _from_yaml(path, degrees)
    if path.suffix.lower() == '.csv':
        return _from_csv(path, degrees)
    raise TrajectoryFileError(f'{path}: a trajectory is a .yaml or a .csv file')


def _from_yaml(path: pathlib.Path, degrees: bool) -> TrajectoryFile:
    import yaml

    from kapvik_description import yaml_io

    try:
        document = yaml_io.safe_load(path.read_text())
    except yaml.YAMLError as error:
        raise TrajectoryFileError(f'{path}: not YAML: {error}') from None
    if not isinstance(document, dict) or not isinstance(document.get('points'), list):
        raise TrajectoryFileError(f'{path}: expected joint_names and a list of points')
    names = tuple(str(name) for name in document.get('joint_names') or ())
    points = document['points']
    if not names or not points:
        raise TrajectoryFileError(f'{path}: joint_names and points must not be empty')
    given = [name for name in FIELDS if name in points[0]]
    arrays = {}
    for name in given:
        rows = []
        for index, point in enumerate(points):
            if name not in point:
                raise TrajectoryFileError(f'{path}: point {index} has no {name} (point 0 has)')
            rows.append(point[name])
        arrays[name] = _matrix(rows, len(names), f'{path}: {name}', degrees)
    if 'positions' not in arrays:
        raise TrajectoryFileError(f'{path}: the points need positions')
    times = _vector([point.get('time_from_start') for point in points], f'{path}: times')
    return TrajectoryFile(
        joint_names=names, times=times, positions=arrays['positions'],
        velocities=arrays.get('velocities'), accelerations=arrays.get('accelerations'),
        goal_time_tolerance=float(document.get('goal_time_tolerance') or 0.0),
        path_tolerance=_tolerances(document.get('path_tolerance'), names, degrees, path),
        goal_tolerance=_tolerances(document.get('goal_tolerance'), names, degrees, path))


def _from_csv(path: pathlib.Path, degrees: bool) -> TrajectoryFile:
    with path.open(newline='') as stream:
        rows = list(csv.reader(stream))
    if len(rows) < 2:
        raise TrajectoryFileError(f'{path}: a header and at least one row are needed')
    header, body = [cell.strip() for cell in rows[0]], rows[1:]
    if not header or header[0] != 't':
        raise TrajectoryFileError(f'{path}: the first column must be t (s)')
    names = tuple(cell[len('q_'):] for cell in header if cell.startswith('q_'))
    if not names:
        raise TrajectoryFileError(f'{path}: no q_<joint> column')
    table = _matrix([row for row in body], len(header), f'{path}: rows', False)
    arrays = {}
    for name, prefix in CSV_PREFIXES.items():
        columns = [header.index(prefix + joint) for joint in names if prefix + joint in header]
        if columns and len(columns) != len(names):
            raise TrajectoryFileError(f'{path}: {prefix}<joint> columns for some joints only')
        if columns:
            arrays[name] = np.radians(table[:, columns]) if degrees else table[:, columns]
    return TrajectoryFile(joint_names=names, times=table[:, 0], positions=arrays['positions'],
                          velocities=arrays.get('velocities'),
                          accelerations=arrays.get('accelerations'))


def _matrix(rows: Sequence[Any], width: int, where: str, degrees: bool) -> FloatArray:
    try:
        matrix = np.array(rows, dtype=float)
    except (TypeError, ValueError):
        raise TrajectoryFileError(f'{where}: every value must be a number') from None
    if matrix.ndim != 2 or matrix.shape[1] != width:
        raise TrajectoryFileError(f'{where}: {width} values per point needed, got shape '
                                  f'{matrix.shape}')
    if not np.all(np.isfinite(matrix)):
        raise TrajectoryFileError(f'{where}: values must be finite')
    return np.radians(matrix) if degrees else matrix


def _vector(values: Sequence[Any], where: str) -> FloatArray:
    if any(value is None for value in values):
        raise TrajectoryFileError(f'{where}: every point needs time_from_start (s)')
    vector = _matrix([[value] for value in values], 1, where, False)[:, 0]
    if np.any(np.diff(vector) <= 0.0) or vector[0] < 0.0:
        raise TrajectoryFileError(f'{where}: time_from_start must start >= 0 and increase')
    return vector


def _tolerances(value: Any, names: Sequence[str], degrees: bool, path: pathlib.Path
                ) -> dict[str, float]:
    if value is None:
        return {}
    if not isinstance(value, dict) or not set(value) <= set(names):
        raise TrajectoryFileError(f'{path}: a tolerance maps joint names to rad')
    return {str(joint): math.radians(float(tolerance)) if degrees else float(tolerance)
            for joint, tolerance in value.items()}
