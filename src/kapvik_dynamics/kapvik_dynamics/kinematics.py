"""Forward and inverse kinematics, Jacobians and singularities of the Kapvik arm.

Pure Python and numpy (no rclpy), SI units and radians.

Convention (report eq. 2, modified Denavit-Hartenberg): the transform from frame i-1 to
frame i is ``Rx(alpha_{i-1}) Dx(a_{i-1}) Rz(theta_i) Dz(d_i)`` with ``theta_i = q_i +
offset_i``, using the rows of the robot description (by default offset [0, 90, 180, 0] deg
and a = [0, 0, 0.44, 0.46] m; docs/kinematics.md explains why). Frame 0 is the arm base
(z up), frame i moves with joint i, and the tool frame is frame 4 translated by the
description's tool offset.

The arm is an azimuth joint about z0 followed by a planar 3R chain whose axes z2 = z3 = z4
are horizontal (alpha_1 = 90 deg). With ``psi_k = theta_2 + ... + theta_k`` the in-plane
angle of link k and the unit vectors ``e_r = (cos theta_1, sin theta_1, 0)`` (radial),
``e_z = (0, 0, 1)`` and ``n = (sin theta_1, -cos theta_1, 0)`` (the planar axes), every frame
origin is ``(a_0, 0, d_1) + U e_r + V e_z + W n`` and the rotation of frame k >= 2 is
``[e_r cos psi_k + e_z sin psi_k, -e_r sin psi_k + e_z cos psi_k, n]``. Forward kinematics,
the Jacobian and the inverse all work on these in-plane coordinates (U, V, W), in closed form.

The tool pitch is ``psi_4 = theta_2 + theta_3 + theta_4``: the direction of the tool x axis
in the arm plane, measured from e_r towards e_z. It is the 4th controllable coordinate.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
from typing import Any, cast

import numpy as np
import numpy.typing as npt

from kapvik_description import RobotDescription
from kapvik_description.urdf import rpy_from_rotation

FloatArray = npt.NDArray[np.float64]
ArrayLike = npt.ArrayLike

DOF = 4
TWO_PI = 2.0 * math.pi

# The structure the closed forms rely on: alpha_{i-1} of the four MDH rows.
REQUIRED_ALPHA = (0.0, math.pi / 2.0, 0.0, 0.0)
ALPHA_TOLERANCE = 1e-12        # rad
LIMIT_TOLERANCE = 1e-9         # rad, as RobotDescription.within_limits
REACH_TOLERANCE = 1e-12        # on cos(theta_3): FK round-off on a stretched or folded arm
AXIS_TOLERANCE = 1e-12         # m, a tool point this close to the azimuth axis has no unique q1
MAX_ANGLE = 1e6                # rad, far beyond any joint range; keeps sums of angles finite
SMALL_ARRAY = 16               # up to this size, checking floats one by one beats numpy

# Unreachable reasons (UnreachableError.reason).
OUT_OF_REACH = 'out_of_reach'
INSIDE_INNER_BOUNDARY = 'inside_inner_boundary'
ON_AZIMUTH_AXIS = 'on_azimuth_axis'
INVALID_INPUT = 'invalid_input'
OUTSIDE_JOINT_LIMITS = 'outside_joint_limits'   # reachable, but no branch within the limits
NOT_CONVERGED = 'not_converged'                 # numerical IK only

# Singularities (Kinematics.singularities).
ELBOW_STRETCHED = 'elbow_stretched'
ELBOW_FOLDED = 'elbow_folded'
TOOL_ON_AZIMUTH_AXIS = 'tool_on_azimuth_axis'


class UnreachableError(ValueError):
    """No joint configuration reaches the target; `reason` says why (one of the names above)."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class IkSolution:
    """One closed-form inverse kinematics branch."""

    q: FloatArray         # rad, (4,)
    branch: str           # 'azimuth_forward' | 'azimuth_back' + '/elbow_up' | '/elbow_down' ...
    within_limits: bool   # all four joints inside the description's limits
    distance: float       # rad, Euclidean distance to the seed (to q = 0 without a seed)


# -- input validation ----------------------------------------------------------------------

def _finite_array(value: ArrayLike, name: str) -> FloatArray:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be numeric, got {value!r}') from None
    finite = (all(map(math.isfinite, array.ravel().tolist())) if array.size <= SMALL_ARRAY
              else bool(np.isfinite(array).all()))
    if not finite:
        bad = np.argwhere(~np.isfinite(array))[0]
        index = ', '.join(str(int(item)) for item in bad)
        raise ValueError(f'{name}[{index}] must be finite, got {array[tuple(bad)]}')
    return array


def _configurations(q: ArrayLike, name: str = 'q') -> tuple[FloatArray, bool]:
    """q as a float array of shape (4,) or (N, 4), and whether it is a batch."""
    if isinstance(q, np.ndarray) and q.shape == (DOF,) and q.dtype == np.float64 \
            and all(-MAX_ANGLE <= value <= MAX_ANGLE for value in q.tolist()):
        return q, False   # the common case, checked in a fraction of np.isfinite's time
    array = _finite_array(q, name)
    if array.size and np.abs(array).max() > MAX_ANGLE:   # sums of such angles overflow
        bad = np.argwhere(np.abs(array) > MAX_ANGLE)[0]
        index = ', '.join(str(int(item)) for item in bad)
        raise ValueError(f'{name}[{index}] = {array[tuple(bad)]:g} rad is not a joint angle '
                         f'(|q| must be <= {MAX_ANGLE:g} rad)')
    if array.shape == (DOF,):
        return array, False
    if array.ndim == 2 and array.shape[1] == DOF:
        return array, True
    raise ValueError(f'{name} must have shape (4,) or (N, 4), got {array.shape}')


def _scalar_configuration(q: ArrayLike, name: str = 'q') -> FloatArray:
    array, batch = _configurations(q, name)
    if batch:
        raise ValueError(f'{name} must have shape (4,), got {array.shape}')
    return array


def _finite_scalar(value: Any, name: str) -> float:
    array = _finite_array(value, name)
    if array.shape != ():
        raise ValueError(f'{name} must be a single number, got shape {array.shape}')
    return float(array)


def _wrap(angle: float) -> float:
    """Angle in [-pi, pi)."""
    return (angle + math.pi) % TWO_PI - math.pi


# -- the kinematics ------------------------------------------------------------------------

class Kinematics:
    """Closed-form kinematics of an arm with the Kapvik structure (alpha = [0, 90, 0, 0] deg).

    Every method takes one configuration q (4,) or, where noted, a batch (N, 4), and
    raises ValueError naming the argument for NaN, inf or a wrong shape.
    """

    def __init__(self, robot: RobotDescription) -> None:
        if robot.dof != DOF:
            raise ValueError(f'the Kapvik kinematics needs {DOF} joints, '
                             f'the robot has {robot.dof}')
        rows = [joint.mdh for joint in robot.joints]
        for index, (row, alpha) in enumerate(zip(rows, REQUIRED_ALPHA, strict=True)):
            if abs(row.alpha - alpha) > ALPHA_TOLERANCE:
                raise ValueError(
                    f'joint {robot.joints[index].name}: alpha = {math.degrees(row.alpha):g} deg, '
                    f'but the closed-form kinematics needs alpha = [0, 90, 0, 0] deg')
        self.robot = robot
        self.frame_names = tuple(joint.child_link for joint in robot.joints) + (robot.tool_frame,)
        self.offsets = np.array([row.offset for row in rows])
        self.offsets.flags.writeable = False
        self.lower_limits = np.asarray(robot.lower_limits)
        self.upper_limits = np.asarray(robot.upper_limits)
        # Constant parts of the chain, in the in-plane coordinates of the module docstring.
        self._base_x = rows[0].a              # a_0: the azimuth axis is at x = a_0
        self._base_z = rows[0].d              # d_1: the shoulder height above the base
        self._shoulder_offset = rows[1].a     # a_1: radial offset of the shoulder axis
        self._upper_arm = rows[2].a           # a_2 (L1)
        self._forearm = rows[3].a             # a_3 (L2)
        self._lateral = (rows[1].d, rows[1].d + rows[2].d, rows[1].d + rows[2].d + rows[3].d)
        tool_x, tool_y, tool_z = robot.tool.offset
        self._tool_in_plane = (tool_x, tool_y)
        self._tool_lateral = self._lateral[2] + tool_z   # W of the tool point
        # Joint transforms: the constant Rx(alpha) Dx(a) of each row, and d.
        self._row_constants = np.array([
            [[1.0, 0.0, 0.0, row.a],
             [0.0, math.cos(row.alpha), -math.sin(row.alpha), 0.0],
             [0.0, math.sin(row.alpha), math.cos(row.alpha), 0.0],
             [0.0, 0.0, 0.0, 1.0]] for row in rows])
        self._row_d = np.array([row.d for row in rows])
        self._pitch_offset = math.fsum(row.offset for row in rows[1:])
        self._offset_list = self.offsets.tolist()
        self._lower_list = (self.lower_limits - LIMIT_TOLERANCE).tolist()
        self._upper_list = (self.upper_limits + LIMIT_TOLERANCE).tolist()

    # -- the shared closed form --------------------------------------------------------------

    def _trig(self, q: FloatArray, batch: bool) -> tuple[Any, ...]:
        """cos/sin of theta_1 and of the in-plane angles psi_2, psi_3, psi_4 (floats or arrays)."""
        if batch:
            theta = q + self.offsets
            psi = np.cumsum(theta[:, 1:], axis=1)
            c1, s1 = np.cos(theta[:, 0]), np.sin(theta[:, 0])
            cos_psi, sin_psi = np.cos(psi), np.sin(psi)
            return (c1, s1, cos_psi[:, 0], sin_psi[:, 0], cos_psi[:, 1], sin_psi[:, 1],
                    cos_psi[:, 2], sin_psi[:, 2])
        q1, q2, q3, q4 = q.tolist()
        o1, o2, o3, o4 = self.offsets.tolist()
        psi2 = q2 + o2
        psi3 = psi2 + q3 + o3
        psi4 = psi3 + q4 + o4
        return (math.cos(q1 + o1), math.sin(q1 + o1), math.cos(psi2), math.sin(psi2),
                math.cos(psi3), math.sin(psi3), math.cos(psi4), math.sin(psi4))

    def _plane(self, trig: tuple[Any, ...]) -> tuple[list[Any], list[Any], list[Any]]:
        """In-plane coordinates U, V, W of frames 2, 3, 4 and the tool point (frame 1: 0, 0, 0)."""
        _, _, c2, s2, c3, s3, c4, s4 = trig
        tool_x, tool_y = self._tool_in_plane
        u2 = self._shoulder_offset
        u3 = u2 + self._upper_arm * c2
        v3 = self._upper_arm * s2
        u4 = u3 + self._forearm * c3
        v4 = v3 + self._forearm * s3
        u_tool = u4 + tool_x * c4 - tool_y * s4
        v_tool = v4 + tool_x * s4 + tool_y * c4
        w2, w3, w4 = self._lateral
        return [u2, u3, u4, u_tool], [0.0, v3, v4, v_tool], [w2, w3, w4, self._tool_lateral]

    def _to_base(self, c1: Any, s1: Any, u: Any, v: Any, w: Any) -> tuple[Any, Any, Any]:
        """Base coordinates of the point (a_0, 0, d_1) + u e_r + v e_z + w n."""
        return self._base_x + u * c1 + w * s1, u * s1 - w * c1, self._base_z + v

    @staticmethod
    def _pack(flat: list[Any], batch: bool, shape: tuple[int, ...]) -> FloatArray:
        """A row-major flat list of floats (or of (N,) arrays) as an array (N?, *shape)."""
        if not batch:
            return np.fromiter(flat, float, len(flat)).reshape(shape)
        count = next(len(item) for item in flat if isinstance(item, np.ndarray))
        result = np.empty((count, len(flat)))
        for index, item in enumerate(flat):
            result[:, index] = item
        return result.reshape((count, *shape))

    # -- forward kinematics ------------------------------------------------------------------

    def joint_transforms(self, q: ArrayLike) -> FloatArray:
        """(4, 4, 4): frame i-1 to frame i, Rx(alpha) Dx(a) Rz(theta) Dz(d) (eq. 2), for /tf."""
        theta = _scalar_configuration(q) + self.offsets
        cos, sin = np.cos(theta), np.sin(theta)
        constant = self._row_constants
        result = np.empty((DOF, 4, 4))
        # C Rz(theta) Dz(d): columns x, y rotate by theta, z is constant, origin moves by d z.
        result[:, :, 0] = constant[:, :, 0] * cos[:, None] + constant[:, :, 1] * sin[:, None]
        result[:, :, 1] = constant[:, :, 1] * cos[:, None] - constant[:, :, 0] * sin[:, None]
        result[:, :, 2] = constant[:, :, 2]
        result[:, :, 3] = constant[:, :, 3] + constant[:, :, 2] * self._row_d[:, None]
        return result

    def frame_poses(self, q: ArrayLike) -> FloatArray:
        """(5, 4, 4) base-to-frame poses of frames 1..4 and the tool; (N, 5, 4, 4) for (N, 4)."""
        array, batch = _configurations(q)
        trig = self._trig(array, batch)
        c1, s1 = trig[0], trig[1]
        u, v, w = self._plane(trig)
        x1, y1, z1 = self._to_base(c1, s1, 0.0, 0.0, 0.0)
        flat: list[Any] = [c1, -s1, 0.0, x1, s1, c1, 0.0, y1, 0.0, 0.0, 1.0, z1,
                           0.0, 0.0, 0.0, 1.0]
        # Frames 2, 3, 4 and the tool (which shares frame 4's rotation).
        for index, (cos_psi, sin_psi) in enumerate(
                ((trig[2], trig[3]), (trig[4], trig[5]), (trig[6], trig[7]), (trig[6], trig[7]))):
            x, y, z = self._to_base(c1, s1, u[index], v[index], w[index])
            flat += [c1 * cos_psi, -c1 * sin_psi, s1, x,
                     s1 * cos_psi, -s1 * sin_psi, -c1, y,
                     sin_psi, cos_psi, 0.0, z,
                     0.0, 0.0, 0.0, 1.0]
        return self._pack(flat, batch, (DOF + 1, 4, 4))

    def tool_pose(self, q: ArrayLike) -> FloatArray:
        """(4, 4) base-to-tool pose, or (N, 4, 4) for (N, 4)."""
        return self.frame_poses(q)[..., DOF, :, :]

    def tool_position(self, q: ArrayLike) -> FloatArray:
        """(3,) tool point in the base frame (m), or (N, 3) for (N, 4)."""
        array, batch = _configurations(q)
        trig = self._trig(array, batch)
        u, v, w = self._plane(trig)
        point = self._to_base(trig[0], trig[1], u[3], v[3], w[3])
        return np.stack(point, axis=-1) if batch else np.array(point)

    def tool_pitch(self, q: ArrayLike) -> float | FloatArray:
        """theta_2 + theta_3 + theta_4 in [-pi, pi): the tool x axis in the arm plane (rad)."""
        array, batch = _configurations(q)
        if not batch:
            _, q2, q3, q4 = array.tolist()
            return _wrap(q2 + q3 + q4 + self._pitch_offset)
        return cast(FloatArray,
                    (array[:, 1:].sum(axis=1) + self._pitch_offset + math.pi) % TWO_PI - math.pi)

    # -- Jacobians ---------------------------------------------------------------------------

    def jacobian(self, q: ArrayLike, frame: str = 'base') -> FloatArray:
        """(6, 4) geometric Jacobian [v; w] of the tool point, or (N, 6, 4) for (N, 4).

        'base': v and w in base axes (Pinocchio's LOCAL_WORLD_ALIGNED); 'tool': in tool axes
        (Pinocchio's LOCAL).
        """
        if frame not in ('base', 'tool'):
            raise ValueError(f"frame must be 'base' or 'tool', got {frame!r}")
        array, batch = _configurations(q)
        trig = self._trig(array, batch)
        c1, s1 = trig[0], trig[1]
        u, v, w = self._plane(trig)
        u_tool, v_tool, w_tool = u[3], v[3], w[3]
        # Joint 1 (axis e_z through (a_0, 0, d_1)): e_z x r; joints 2-4 (axis n through
        # frame k): n x (du e_r + dv e_z + dw n) = du e_z - dv e_r.
        du = [u_tool - u[index] for index in range(3)]
        dv = [v_tool - v[index] for index in range(3)]
        flat: list[Any] = [
            -(u_tool * s1 - w_tool * c1), -c1 * dv[0], -c1 * dv[1], -c1 * dv[2],
            u_tool * c1 + w_tool * s1, -s1 * dv[0], -s1 * dv[1], -s1 * dv[2],
            0.0, du[0], du[1], du[2],
            0.0, s1, s1, s1,
            0.0, -c1, -c1, -c1,
            1.0, 0.0, 0.0, 0.0]
        jacobian = self._pack(flat, batch, (6, DOF))
        if frame == 'tool':
            rotation_t = np.swapaxes(self.tool_pose(array)[..., :3, :3], -1, -2)
            jacobian = np.concatenate([rotation_t @ jacobian[..., :3, :],
                                       rotation_t @ jacobian[..., 3:, :]], axis=-2)
        return jacobian

    def reduced_jacobian(self, q: ArrayLike) -> FloatArray:
        """(4, 4) rows vx, vy, vz (base axes) and pitch rate, or (N, 4, 4) for (N, 4)."""
        jacobian = self.jacobian(q)
        pitch_rate = np.broadcast_to(np.array([0.0, 1.0, 1.0, 1.0]), jacobian[..., :1, :].shape)
        return np.concatenate([jacobian[..., :3, :], pitch_rate], axis=-2)

    def manipulability(self, q: ArrayLike) -> float | FloatArray:
        """|det J_reduced| = sqrt(det(J_r J_r^T)) in m^3: zero exactly at the singularities."""
        return cast(float | FloatArray, np.abs(np.linalg.det(self.reduced_jacobian(q)))[()])

    def singularities(self, q: ArrayLike, tolerance: float = 1e-6) -> tuple[str, ...]:
        """Which factors of det J_reduced = -L1 L2 U sin(theta_3) vanish at q (within tolerance).

        sin(theta_3) = 0: elbow stretched (theta_3 = 0) or folded (theta_3 = 180 deg); U = 0:
        the tool point is on the azimuth axis (U relative to the reach L1 + L2).
        """
        array = _scalar_configuration(q)
        theta3 = float(array[2] + self.offsets[2])
        found = []
        if abs(math.sin(theta3)) <= tolerance:
            found.append(ELBOW_STRETCHED if math.cos(theta3) > 0.0 else ELBOW_FOLDED)
        trig = self._trig(array, False)
        reach = self._upper_arm + self._forearm
        if abs(self._plane(trig)[0][3]) <= tolerance * reach:
            found.append(TOOL_ON_AZIMUTH_AXIS)
        return tuple(found)

    # -- inverse kinematics --------------------------------------------------------------------

    def inverse(self, position: ArrayLike, pitch: float, seed: ArrayLike | None = None, *,
                include_invalid: bool = False) -> list[IkSolution]:
        """All closed-form solutions reaching `position` (m, base) with tool pitch `pitch` (rad).

        Up to four branches (azimuth forward/back x elbow up/down), sorted by distance to
        `seed` (to q = 0 without one). Only solutions within the joint limits unless
        include_invalid. Raises UnreachableError (reason: out_of_reach,
        inside_inner_boundary, on_azimuth_axis, outside_joint_limits, invalid_input).
        """
        target, pitch, seed_q = self._ik_inputs(position, pitch, seed)
        seed_values = seed_q.tolist()
        x = float(target[0]) - self._base_x
        y = float(target[1])
        z_in_plane = float(target[2]) - self._base_z
        lateral = self._tool_lateral
        horizontal = math.hypot(x, y)
        on_axis = horizontal <= AXIS_TOLERANCE and abs(lateral) <= AXIS_TOLERANCE
        if horizontal < abs(lateral) - AXIS_TOLERANCE:
            raise UnreachableError(
                INSIDE_INNER_BOUNDARY,
                f'target {_format(target)} m is {horizontal:.6g} m from the azimuth axis; the '
                f'tool point cannot come closer than its lateral offset {abs(lateral):.6g} m')
        radial = math.sqrt(max(horizontal ** 2 - lateral ** 2, 0.0))
        azimuth = math.atan2(y, x)
        # In-plane offset of the tool point from the wrist (origin of frame 4) at this pitch.
        tool_x, tool_y = self._tool_in_plane
        tool_u = tool_x * math.cos(pitch) - tool_y * math.sin(pitch)
        tool_v = tool_x * math.sin(pitch) + tool_y * math.cos(pitch)
        solutions = []
        failure: UnreachableError | None = None
        for azimuth_name, radial_signed in [('azimuth_forward', radial),
                                            ('azimuth_back', -radial)][:2 if radial > 0 else 1]:
            theta1 = azimuth + math.atan2(lateral, radial_signed)
            wrist_u = radial_signed - self._shoulder_offset - tool_u
            wrist_v = z_in_plane - tool_v
            elbow = self._elbow(wrist_u, wrist_v, target)
            if isinstance(elbow, UnreachableError):
                failure = failure or elbow
                continue
            if on_axis:   # reachable, but by any q1
                raise UnreachableError(
                    ON_AZIMUTH_AXIS,
                    f'target {_format(target)} m is on the azimuth axis: q1 is arbitrary there '
                    f'(use inverse_numerical with a seed)')
            for elbow_name, theta2, theta3 in self._planar_branches(
                    wrist_u, wrist_v, *elbow, reaching_back=radial_signed < 0.0):
                solutions.append(self._solution(
                    (theta1, theta2, theta3, pitch - theta2 - theta3),
                    f'{azimuth_name}/{elbow_name}', seed_values))
        if not solutions:
            assert failure is not None
            raise failure
        solutions.sort(key=lambda solution: solution.distance)
        if include_invalid:
            return solutions
        valid = [solution for solution in solutions if solution.within_limits]
        if not valid:
            raise UnreachableError(
                OUTSIDE_JOINT_LIMITS,
                f'target {_format(target)} m, pitch {pitch:.6g} rad is reachable only outside '
                f'the joint limits (nearest: {solutions[0].branch} q = {_format(solutions[0].q)} '
                f'rad)')
        return valid

    def _ik_inputs(self, position: ArrayLike, pitch: float, seed: ArrayLike | None
                   ) -> tuple[FloatArray, float, FloatArray]:
        try:
            target = _finite_array(position, 'position')
            if target.shape != (3,):
                raise ValueError(f'position must have shape (3,), got {target.shape}')
            pitch_value = _finite_scalar(pitch, 'pitch')
            seed_q = np.zeros(DOF) if seed is None else _scalar_configuration(seed, 'seed')
        except ValueError as error:
            raise UnreachableError(INVALID_INPUT, str(error)) from None
        return target, pitch_value, seed_q

    def _elbow(self, wrist_u: float, wrist_v: float, target: FloatArray
               ) -> tuple[float, float] | UnreachableError:
        """(cos theta_3, |sin theta_3|) putting the wrist at (u, v), or the reason it cannot."""
        upper_arm, forearm = self._upper_arm, self._forearm
        distance_squared = wrist_u ** 2 + wrist_v ** 2
        cos3 = (distance_squared - upper_arm ** 2 - forearm ** 2) / (2.0 * upper_arm * forearm)
        if cos3 > 1.0 + REACH_TOLERANCE:
            return UnreachableError(
                OUT_OF_REACH,
                f'target {_format(target)} m is out of reach: the wrist would be '
                f'{math.sqrt(distance_squared):.6g} m from the shoulder, the arm reaches '
                f'{upper_arm + forearm:.6g} m')
        if cos3 < -1.0 - REACH_TOLERANCE or distance_squared == 0.0:
            return UnreachableError(
                INSIDE_INNER_BOUNDARY,
                f'target {_format(target)} m is inside the inner workspace boundary: the wrist '
                f'would be {math.sqrt(distance_squared):.6g} m from the shoulder, the folded '
                f'arm reaches no closer than {abs(upper_arm - forearm):.6g} m')
        # |sin| from the two boundary distances: accurate near stretched and folded arms.
        product = (((upper_arm + forearm) ** 2 - distance_squared)
                   * (distance_squared - (upper_arm - forearm) ** 2))
        sin3 = math.sqrt(max(product, 0.0)) / (2.0 * upper_arm * forearm)
        return min(max(cos3, -1.0), 1.0), sin3

    def _planar_branches(self, wrist_u: float, wrist_v: float, cos3: float, sin3: float, *,
                         reaching_back: bool) -> list[tuple[str, float, float]]:
        """(elbow name, theta_2, theta_3) putting the wrist at (u, v) of the arm plane."""
        # Elbow up means physically above the line from the shoulder to the wrist, whichever
        # way the arm plane's u axis points: the sign of theta_3 flips with the sign of u.
        side = 1.0 if wrist_u > 0.0 or (wrist_u == 0.0 and not reaching_back) else -1.0
        if sin3 > 0.0:
            elbows = [('elbow_up', -side * sin3), ('elbow_down', side * sin3)]
        else:   # stretched or folded: the two elbows coincide
            elbows = [(ELBOW_STRETCHED if cos3 > 0.0 else ELBOW_FOLDED, 0.0)]
        branches = []
        for name, sin_theta3 in elbows:
            theta3 = math.atan2(sin_theta3, cos3)
            theta2 = math.atan2(wrist_v, wrist_u) - math.atan2(
                self._forearm * sin_theta3, self._upper_arm + self._forearm * cos3)
            branches.append((name, theta2, theta3))
        return branches

    def _solution(self, theta: tuple[float, float, float, float], branch: str,
                  seed: Sequence[float]) -> IkSolution:
        # Plain floats: four numpy reductions here would cost more than the whole solve.
        values, within = [], True
        for angle, offset, lower, upper in zip(theta, self._offset_list, self._lower_list,
                                               self._upper_list, strict=True):
            value = _wrap(angle - offset)
            for candidate in (value, value + TWO_PI, value - TWO_PI):
                if lower <= candidate <= upper:   # a turn away, if that lands inside the limits
                    value = candidate
                    break
            else:
                within = False
            values.append(value)
        q = np.array(values)
        q.flags.writeable = False
        return IkSolution(q=q, branch=branch, within_limits=within,
                          distance=math.dist(values, seed))

    def inverse_numerical(self, position: ArrayLike, pitch: float, seed: ArrayLike, *,
                          max_iterations: int = 100, tolerance: float = 1e-12) -> FloatArray:
        """Levenberg-Marquardt from `seed`, kept inside the joint limits: q (4,) rad.

        Converges to the solution nearest the seed; also works on the azimuth axis, where q1
        keeps the seed's value. Raises UnreachableError (reason not_converged) when the
        residual |(position error m, pitch error rad)| does not fall below tolerance.
        """
        target, pitch, seed_q = self._ik_inputs(position, pitch, seed)
        if max_iterations < 1 or not tolerance > 0.0:
            raise UnreachableError(INVALID_INPUT, 'max_iterations must be >= 1 and tolerance > 0')
        q = np.clip(seed_q, self.lower_limits, self.upper_limits)

        def residual(candidate: FloatArray) -> FloatArray:
            error = np.empty(DOF)
            error[:3] = self.tool_position(candidate) - target
            error[3] = _wrap(float(self.tool_pitch(candidate)) - pitch)
            return error

        error = residual(q)
        cost = float(error @ error)
        damping = 1e-3
        for _ in range(max_iterations):
            if math.sqrt(cost) <= tolerance:
                return q
            jacobian = self.reduced_jacobian(q)
            gradient = jacobian.T @ error
            normal = jacobian.T @ jacobian
            while True:
                step = np.linalg.solve(normal + damping * np.eye(DOF), -gradient)
                candidate = np.clip(q + step, self.lower_limits, self.upper_limits)
                candidate_error = residual(candidate)
                candidate_cost = float(candidate_error @ candidate_error)
                if candidate_cost < cost:
                    q, error, cost = candidate, candidate_error, candidate_cost
                    damping = max(damping / 10.0, 1e-15)
                    break
                damping *= 10.0
                if damping > 1e12:   # no step lowers the residual: a limit or a local minimum
                    raise _not_converged(target, pitch, q, cost)
        if math.sqrt(cost) <= tolerance:
            return q
        raise _not_converged(target, pitch, q, cost)


def _not_converged(target: FloatArray, pitch: float, q: FloatArray, cost: float
                   ) -> UnreachableError:
    return UnreachableError(
        NOT_CONVERGED,
        f'numerical IK for {_format(target)} m, pitch {pitch:.6g} rad stopped at residual '
        f'{math.sqrt(cost):.3g} at q = {_format(q)} rad (a joint limit, an unreachable target '
        f'or a seed on another branch)')


def _format(values: Sequence[float] | FloatArray) -> str:
    return '(' + ', '.join(f'{float(value):.6g}' for value in np.ravel(values)) + ')'


__all__ = [
    'IkSolution', 'Kinematics', 'UnreachableError', 'rpy_from_rotation',
    'OUT_OF_REACH', 'INSIDE_INNER_BOUNDARY', 'ON_AZIMUTH_AXIS', 'INVALID_INPUT',
    'OUTSIDE_JOINT_LIMITS', 'NOT_CONVERGED',
    'ELBOW_STRETCHED', 'ELBOW_FOLDED', 'TOOL_ON_AZIMUTH_AXIS',
]
