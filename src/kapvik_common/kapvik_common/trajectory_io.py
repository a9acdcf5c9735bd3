"""trajectory_msgs/JointTrajectory <-> arrays, through rclpy's message objects.

A point's velocities and accelerations are optional, as in joint_trajectory_controller:
a field is either given for every joint in every point or left empty in all of them (its
array is then None), and which are given decides how a follower interpolates
(kapvik_controller.reference). The planner publishes only the knots of its trajectories,
positions and velocities, a few dozen points (kapvik_planner.trajectory.knot_points), so
the ordinary message path of rclpy is fast enough for every node.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from kapvik_common.stamps import NANOSECONDS, nanoseconds, time_msg

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
OPTIONAL_FIELDS = ('velocities', 'accelerations')


@dataclass(frozen=True)
class TrajectoryArrays:
    """A JointTrajectory as arrays, joints in the message's order.

    stamp_ns: header stamp (0: start on receipt); times_ns: (n,) time_from_start in ns;
    positions: (n, len(joint_names)); velocities, accelerations: the same, or None when the
    points leave them out.
    """

    stamp_ns: int
    frame_id: str
    joint_names: tuple[str, ...]
    times_ns: IntArray
    positions: FloatArray
    velocities: FloatArray | None = None
    accelerations: FloatArray | None = None

    @property
    def times(self) -> FloatArray:
        """(n,) s from the start, as sec + nanosec * 1e-9 (what a message reader computes)."""
        sec, nanosec = np.divmod(self.times_ns, NANOSECONDS)
        return sec + nanosec * 1e-9


def times_ns(seconds: npt.ArrayLike) -> IntArray:
    """Seconds to integer nanoseconds, rounded half to even like round(seconds * 1e9)."""
    return np.round(np.asarray(seconds, dtype=float) * 1e9).astype(np.int64)


def trajectory_arrays(msg: Any) -> TrajectoryArrays:
    """The arrays of a JointTrajectory message.

    ValueError when a point's positions do not match the joints, or an optional field is
    given in some points (or for some joints) and not in others.
    """
    names = tuple(msg.joint_names)
    points = list(msg.points)

    def column(field: str, optional: bool) -> FloatArray | None:
        rows = [getattr(point, field) for point in points]
        if optional and all(len(row) == 0 for row in rows):
            return None
        bad = next((index for index, row in enumerate(rows) if len(row) != len(names)), None)
        if bad is not None:
            raise ValueError(f'point {bad} has {len(rows[bad])} {field} for {len(names)} '
                             f'joints')
        return np.array(rows, dtype=float).reshape(len(rows), len(names))

    positions = column('positions', optional=False)
    assert positions is not None
    times = np.array([nanoseconds(point.time_from_start) for point in points], dtype=np.int64)
    return TrajectoryArrays(nanoseconds(msg.header.stamp), msg.header.frame_id, names, times,
                            positions, column('velocities', optional=True),
                            column('accelerations', optional=True))


def trajectory_message(arrays: TrajectoryArrays) -> Any:
    """The JointTrajectory message of the arrays (fields that are None stay empty)."""
    from builtin_interfaces.msg import Duration
    from std_msgs.msg import Header
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    count = len(arrays.times_ns)
    seconds, nanosecs = (part.tolist() for part in np.divmod(arrays.times_ns, NANOSECONDS))
    optional: dict[str, list[list[float]]] = {}
    for field in OPTIONAL_FIELDS:
        values = getattr(arrays, field)
        optional[field] = [[] for _ in range(count)] if values is None else values.tolist()
    points = [JointTrajectoryPoint(positions=q, velocities=qd, accelerations=qdd,
                                   time_from_start=Duration(sec=s, nanosec=ns))
              for q, qd, qdd, s, ns in zip(arrays.positions.tolist(), optional['velocities'],
                                           optional['accelerations'], seconds, nanosecs,
                                           strict=True)]
    return JointTrajectory(header=Header(stamp=time_msg(arrays.stamp_ns),
                                         frame_id=arrays.frame_id),
                           joint_names=list(arrays.joint_names), points=points)
