"""The rover's attitude on a slope, and the gravity it turns in the arm's base frame.

Pure Python (no rclpy), radians and SI. The rover's base has REP 103's axes (x forward,
y left, z up), and so has `arm_base`, bolted to the deck. Its orientation in the world is
REP 103's fixed-axis roll about x, then pitch about y, then yaw about z:
R = Rz(yaw) Ry(pitch) Rx(roll). Gravity, (0, 0, -g) in the world, is in `arm_base`

    g_arm = R^T (0, 0, -g) = g (sin(pitch), -cos(pitch) sin(roll), -cos(pitch) cos(roll)),

whatever the yaw (brief sec. 10): a positive pitch puts the nose down and gravity pulls
forward, a positive roll lowers the right side and gravity pulls to the right (-y). The
rover stands on the slope, so the terrain under it stays parallel to the deck: only
gravity turns in `arm_base`, the scene keeps its shape.

The level deck gives exactly (0.0, 0.0, -g), with no negative zeros, so that every
computation on the level repeats the one with gravity along -z bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import numpy as np
import numpy.typing as npt

from kapvik_description.arrays import read_only_array

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Attitude:
    """The rover's roll and pitch, rad (REP 103's fixed axes; yaw does not turn gravity)."""

    roll: float = 0.0    # rad, about the rover's x (forward) axis
    pitch: float = 0.0   # rad, about the y (left) axis, after the roll

    def __post_init__(self) -> None:
        for name in ('roll', 'pitch'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) \
                    or not math.isfinite(value):
                raise ValueError(f'{name} must be a finite number of radians, got {value!r}')
            object.__setattr__(self, name, float(value))

    @classmethod
    def from_degrees(cls, roll: float, pitch: float) -> Attitude:
        return cls(math.radians(roll), math.radians(pitch))

    @classmethod
    def from_slope(cls, slope: float, heading: float) -> Attitude:
        """The rover on a slope of `slope` rad whose downhill direction is `heading` rad
        around it (REP 103: from its x axis, forward, towards its y axis, left; 0: nose
        downhill, pi/2: left side downhill). Gravity in arm_base is then
        g (sin(slope) cos(heading), sin(slope) sin(heading), -cos(slope)):
        pitch = asin(sin(slope) cos(heading)), roll = atan2(-sin(slope) sin(heading),
        cos(slope))."""
        for name, value in (('slope', slope), ('heading', heading)):
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) \
                    or not math.isfinite(value):
                raise ValueError(f'{name} must be a finite number of radians, got {value!r}')
        if not 0.0 <= slope < 0.5 * math.pi:
            raise ValueError(f'slope must be in [0, pi/2) rad, got {slope!r}')
        sin_slope = math.sin(slope)
        pitch = math.asin(max(-1.0, min(1.0, sin_slope * math.cos(heading))))
        roll = math.atan2(-sin_slope * math.sin(heading), math.cos(slope))
        return cls(roll + 0.0, pitch + 0.0)

    @property
    def level(self) -> bool:
        return self.roll == 0.0 and self.pitch == 0.0

    @property
    def tilt(self) -> float:
        """The angle between the deck's normal and the vertical, rad (0 to pi)."""
        return math.acos(max(-1.0, min(1.0, math.cos(self.pitch) * math.cos(self.roll))))

    @property
    def up(self) -> FloatArray:
        """The world's up (a unit vector) in `arm_base`: -g_arm / g."""
        if self.level:
            return read_only_array([0.0, 0.0, 1.0])
        cos_pitch = math.cos(self.pitch)
        return read_only_array([-math.sin(self.pitch), cos_pitch * math.sin(self.roll),
                                cos_pitch * math.cos(self.roll)])

    @property
    def quaternion(self) -> tuple[float, float, float, float]:
        """(x, y, z, w) of the rover's orientation in the world at yaw 0: R = Ry(pitch) Rx(roll),
        the product q_y(pitch) q_x(roll) of the half-angle sines and cosines."""
        sin_roll, cos_roll = math.sin(0.5 * self.roll), math.cos(0.5 * self.roll)
        sin_pitch, cos_pitch = math.sin(0.5 * self.pitch), math.cos(0.5 * self.pitch)
        return (cos_pitch * sin_roll + 0.0, sin_pitch * cos_roll + 0.0,
                -sin_pitch * sin_roll + 0.0, cos_pitch * cos_roll)

    @property
    def rotation(self) -> FloatArray:
        """R = Ry(pitch) Rx(roll) (3, 3): arm_base axes in the world's at yaw 0."""
        sin_roll, cos_roll = math.sin(self.roll), math.cos(self.roll)
        sin_pitch, cos_pitch = math.sin(self.pitch), math.cos(self.pitch)
        return read_only_array([[cos_pitch, sin_pitch * sin_roll, sin_pitch * cos_roll],
                                [0.0, cos_roll, -sin_roll],
                                [-sin_pitch, cos_pitch * sin_roll, cos_pitch * cos_roll]])

    def angle_to(self, other: Attitude) -> float:
        """The angle between the two attitudes' verticals, rad: how far the gravity of one
        turns from the other's."""
        # atan2 of the sine and the cosine: exact near 0, where acos of the cosine is not
        sine = float(np.linalg.norm(np.cross(self.up, other.up)))
        return math.atan2(sine, float(np.dot(self.up, other.up)))


LEVEL = Attitude()


def gravity_vector(gravity: float, attitude: Attitude = LEVEL) -> FloatArray:
    """g_arm (3,) m/s^2 in `arm_base` for a gravity of magnitude `gravity` (m/s^2, >= 0)."""
    if isinstance(gravity, bool) or not isinstance(gravity, (int, float, np.floating)) \
            or not math.isfinite(gravity) or gravity < 0.0:
        raise ValueError(f'gravity must be a finite number >= 0, got {gravity!r}')
    # + 0.0 turns -0.0 into 0.0: the level vector is exactly (0, 0, -g)
    return read_only_array(-float(gravity) * attitude.up + 0.0)


def attitude_from_specific_force(specific_force: Any) -> Attitude:
    """The roll and pitch whose gravity an accelerometer at rest on the deck measures.

    specific_force (3,) m/s^2 in `arm_base`: what an IMU reads at rest, -g_arm (pointing
    up). The inverse of gravity_vector: roll = atan2(f_y, f_z),
    pitch = atan2(-f_x, hypot(f_y, f_z)), for |pitch| < pi/2.
    """
    force = np.asarray(specific_force, dtype=np.float64)
    if force.shape != (3,) or not np.all(np.isfinite(force)) or not np.any(force != 0.0):
        raise ValueError(f'specific_force must be 3 finite numbers, not all 0, got '
                         f'{force.tolist()}')
    x, y, z = (float(value) for value in force)
    return Attitude(roll=math.atan2(y, z), pitch=math.atan2(-x, math.hypot(y, z)))
