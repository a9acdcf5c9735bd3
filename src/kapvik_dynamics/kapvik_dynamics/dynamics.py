"""Joint-space dynamics of the Kapvik arm (report sec. 5): tau = M qdd + C qd + G + F.

Pure Python (no rclpy), SI units, radians. Two implementations of the rigid-body part:

- our recursive Newton-Euler (report sec. 5.1, Craig's formulation) in numpy: outward link
  velocities and accelerations, inward forces and moments, gravity g_arm as an acceleration
  -g_arm of the base (upward, +z, on a level deck), an optional external wrench at the tool. The
  kernel is batched over rows of (qd, qdd, base acceleration) at one q, so M (eq. 15: its
  columns are NE(q, 0, e_j)) and the Coriolis matrix each take a single pass;
- Pinocchio (rnea, crba, computeCoriolisMatrix, computeGeneralizedGravity, aba) on a model
  built from the same URDF, with armature = G^2 Jm.

Gravity is a vector in the base frame: (0, 0, -g) on a level deck, turned by the rover's
attitude on a slope (kapvik_description.attitude, robot.gravity_vector).

They agree to ~1e-15 (tests/test_dynamics.py). `backend='auto'` uses, per call site, the one
measured faster by benchmarks/bench_dynamics.py (see AUTO_BACKENDS); Pinocchio's C++ wins
every call site on this 4-joint arm because each numpy call costs about 1 us of overhead
and the numpy NE makes a few hundred of them. Friction (eq. 17) is ours on both backends.

The Coriolis matrix is the Christoffel factorisation,
C_ij = sum_k Gamma_ijk qd_k with Gamma_ijk = (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) / 2,
the one for which dM/dt - 2C is skew-symmetric. Since Gamma_ijk is symmetric in (j, k),
C(q, qd) w is the symmetric bilinear form whose quadratic form is the Coriolis vector
c(qd) = NE(q, qd, 0) without gravity; polarisation gives it exactly from NE:
C(q, qd) e_j = (c(qd + s e_j) - c(qd - s e_j)) / (4 s) for any s > 0 (we take s = |qd| for
the best rounding). Pinocchio's computeCoriolisMatrix is the same factorisation.

An ArmDynamics holds mutable Pinocchio workspaces: one instance per thread.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
import functools
import math
from types import MappingProxyType
from typing import Any, cast

import numpy as np
import numpy.typing as npt

from kapvik_description.arrays import all_finite, read_only_array
from kapvik_description.attitude import Attitude, gravity_vector
from kapvik_description.mass_model import link_inertias, next_joint_origin
from kapvik_description.model import RobotDescription

FloatArray = npt.NDArray[np.float64]
Accelerator = Callable[[FloatArray, FloatArray, FloatArray], FloatArray]

BACKENDS = ('auto', 'numpy', 'pinocchio')
CALL_SITES = ('rnea', 'mass_matrix', 'coriolis_matrix', 'coriolis_torque', 'gravity_torque',
              'inverse_dynamics', 'forward_dynamics', 'base_wrench')
# The faster backend per call site, measured by benchmarks/bench_dynamics.py (the algorithm
# alone, us per call on the 2-core development machine, numpy NE vs Pinocchio):
#   rnea 136 vs 0.8, mass_matrix 144 vs 0.5, coriolis_matrix 149 vs 1.3,
#   coriolis_torque 133 vs 0.7, gravity_torque 132 vs 0.5, forward_dynamics 157 vs 1.4
#   (inverse_dynamics is rnea plus G^2 Jm qdd); base_wrench, through ArmDynamics with its
#   checks, 680 to 950 vs 12 (measured under load). docs/dynamics.md has the whole table.
AUTO_BACKENDS: Mapping[str, str] = MappingProxyType({site: 'pinocchio' for site in CALL_SITES})


# -- input validation ----------------------------------------------------------------------

def as_vector(value: Any, name: str, length: int) -> FloatArray:
    """A finite float vector of the given length, or ValueError naming the argument."""
    try:
        array = np.ascontiguousarray(value, dtype=np.float64)   # Pinocchio wants contiguous
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be {length} numbers, got {value!r}') from None
    if array.shape != (length,):
        raise ValueError(f'{name} must have shape ({length},), got {array.shape}')
    if not all_finite(array):
        raise ValueError(f'{name} must be finite, got {array.tolist()}')
    return array


def _gravity(robot: RobotDescription, gravity: Any, attitude: Attitude | None
             ) -> tuple[float, FloatArray]:
    """ArmDynamics' gravity arguments as a magnitude and a (3,) vector in the base frame."""
    if gravity is None or np.ndim(gravity) == 0:
        magnitude = _non_negative(robot.gravity if gravity is None else gravity, 'gravity')
        return magnitude, gravity_vector(magnitude,
                                         robot.attitude if attitude is None else attitude)
    if attitude is not None:
        raise ValueError('give gravity as a magnitude with an attitude, or as a vector alone')
    vector = read_only_array(as_vector(gravity, 'gravity', 3) + 0.0)
    return math.sqrt(float(vector @ vector)), vector


def _non_negative(value: float, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) \
            or not math.isfinite(value) or value < 0.0:
        raise ValueError(f'{name} must be a finite number >= 0, got {value!r}')
    return float(value)


# -- the numpy Newton-Euler ----------------------------------------------------------------

def _skew(vector: FloatArray) -> FloatArray:
    """S(p) with x @ S(p) = x cross p for row vectors x."""
    x, y, z = vector
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def _rotate(rows: FloatArray, rotation: FloatArray) -> FloatArray:
    """rows @ rotation: one rotation (3, 3) for every row, or one per row (B, 3, 3)."""
    if rotation.ndim == 2:
        return rows @ rotation
    return cast(FloatArray, np.einsum('bi,bij->bj', rows, rotation))


def _cross(left: FloatArray, right: FloatArray) -> FloatArray:
    """Row-wise cross product of (B, 3) arrays (np.cross costs 15 us on tiny arrays)."""
    l0, l1, l2 = left[:, 0], left[:, 1], left[:, 2]
    r0, r1, r2 = right[:, 0], right[:, 1], right[:, 2]
    out = np.empty_like(left)
    out[:, 0] = l1 * r2 - l2 * r1
    out[:, 1] = l2 * r0 - l0 * r2
    out[:, 2] = l0 * r1 - l1 * r0
    return out


class NewtonEuler:
    """Recursive Newton-Euler of report sec. 5.1 in numpy, batched over rows.

    Vectors are rows: a (B, 3) array holds one vector per row, expressed in the link frame,
    and v_child = R^T v_parent is written v_parent @ R. R_i = Rx(alpha_i) Rz(q_i + offset_i)
    is the rotation of frame i in frame i-1 (eq. 2); P_i = Rx(alpha_i) (a_i, 0, d_i) the
    origin of frame i in frame i-1. Rigid bodies only: no rotor inertia, no friction.
    q is one configuration (dof,) shared by all rows, or one per row (B, dof) (a sampled
    trajectory checked against the torque limits in one pass).
    """

    def __init__(self, robot: RobotDescription, *, mass_scale: float = 1.0) -> None:
        self.dof = robot.dof
        self.alphas = np.array([joint.mdh.alpha for joint in robot.joints])
        self.offsets = np.array([joint.mdh.offset for joint in robot.joints])
        self.origins = [next_joint_origin(joint) for joint in robot.joints]
        self.origin_skews = [_skew(origin) for origin in self.origins]
        self.tool_point = np.array(robot.tool.offset, dtype=float)
        self.tool_skew = _skew(self.tool_point)
        links = link_inertias(robot)
        self.masses = [mass_scale * link.mass for link in links]
        self.coms = [link.com.copy() for link in links]
        self.com_skews = [_skew(link.com) for link in links]
        self.inertias = [mass_scale * link.inertia for link in links]
        self.cos_alpha = np.cos(self.alphas)
        self.sin_alpha = np.sin(self.alphas)

    def rotations(self, q: FloatArray) -> FloatArray:
        """(dof, 3, 3), or (B, dof, 3, 3) for rows q: R_i = Rx(alpha_i) Rz(theta_i), frame i
        in frame i-1."""
        theta = q + self.offsets
        cos_t, sin_t = np.cos(theta), np.sin(theta)
        rotations = np.empty(theta.shape + (3, 3))
        rotations[..., 0, 0] = cos_t
        rotations[..., 0, 1] = -sin_t
        rotations[..., 0, 2] = 0.0
        rotations[..., 1, 0] = self.cos_alpha * sin_t
        rotations[..., 1, 1] = self.cos_alpha * cos_t
        rotations[..., 1, 2] = -self.sin_alpha
        rotations[..., 2, 0] = self.sin_alpha * sin_t
        rotations[..., 2, 1] = self.sin_alpha * cos_t
        rotations[..., 2, 2] = self.cos_alpha
        return rotations

    def placements(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Rotation (dof, 3, 3) and origin (dof, 3) of each link frame in the base frame."""
        rotations = self.rotations(q)
        world_rotations = np.empty_like(rotations)
        world_origins = np.empty((self.dof, 3))
        rotation, origin = np.eye(3), np.zeros(3)
        for index in range(self.dof):
            origin = origin + rotation @ self.origins[index]
            rotation = rotation @ rotations[index]
            world_rotations[index], world_origins[index] = rotation, origin
        return world_rotations, world_origins

    def torques(self, q: FloatArray, qd: FloatArray, qdd: FloatArray,
                base_acceleration: FloatArray, tip_force: FloatArray | None = None,
                tip_moment: FloatArray | None = None) -> FloatArray:
        """Joint torques (B, dof) for rows qd, qdd (B, dof) and base accelerations (B, 3),
        at one configuration q (dof,) or at rows q (B, dof).

        tip_force / tip_moment (B, 3): what the tool exerts on its environment at the tool
        point, in the last link frame (Craig's f_{N+1}, n_{N+1}); None for free motion.
        """
        return self.torques_and_base_load(q, qd, qdd, base_acceleration, tip_force,
                                          tip_moment)[0]

    def torques_and_base_load(self, q: FloatArray, qd: FloatArray, qdd: FloatArray,
                              base_acceleration: FloatArray,
                              tip_force: FloatArray | None = None,
                              tip_moment: FloatArray | None = None
                              ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """torques() and the end of the inward recursion: (tau (B, dof), f_1 (B, 3),
        n_1 (B, 3)), the force and moment the base exerts on link 1 at frame 1's origin, in
        frame 1 (Craig's f_1, n_1; n_1's z component is tau_1)."""
        rotations = self.rotations(q)
        rows = qd.shape[0]
        omega = np.zeros((rows, 3))
        omega_dot = np.zeros((rows, 3))
        accel = np.array(base_acceleration, dtype=float)
        forces, moments = [], []
        for index in range(self.dof):   # outward: link velocities, accelerations, loads
            rotation = rotations[..., index, :, :]
            rate, rate_dot = qd[:, index], qdd[:, index]
            # acceleration of this frame's origin, from the parent's motion (still parent frame)
            lever = omega @ self.origin_skews[index]                   # omega x P
            accel = _rotate(omega_dot @ self.origin_skews[index] + _cross(omega, lever) + accel,
                            rotation)
            carried = _rotate(omega, rotation)                         # R^T omega_parent
            omega = carried.copy()
            omega[:, 2] += rate
            omega_dot = _rotate(omega_dot, rotation)
            omega_dot[:, 0] += carried[:, 1] * rate                    # carried x (qd z)
            omega_dot[:, 1] -= carried[:, 0] * rate
            omega_dot[:, 2] += rate_dot
            com_skew = self.com_skews[index]
            com_accel = (omega_dot @ com_skew + _cross(omega, omega @ com_skew) + accel)
            forces.append(self.masses[index] * com_accel)
            inertia = self.inertias[index]
            moments.append(omega_dot @ inertia + _cross(omega, omega @ inertia))
        tau = np.empty((rows, self.dof))
        force = np.zeros((rows, 3)) if tip_force is None else tip_force
        moment = np.zeros((rows, 3)) if tip_moment is None else tip_moment
        for index in reversed(range(self.dof)):   # inward: forces and moments at each joint
            if index + 1 < self.dof:
                child_rotation = rotations[..., index + 1, :, :].swapaxes(-1, -2)   # R_{i+1} f
                force, moment = _rotate(force, child_rotation), _rotate(moment, child_rotation)
                child_skew = self.origin_skews[index + 1]
            else:
                child_skew = self.tool_skew
            # n_i = N_i + R n_{i+1} + Pc x F_i + P_{i+1} x R f_{i+1}   (x @ S(p) = x cross p)
            moment = moments[index] + moment - forces[index] @ self.com_skews[index] \
                - force @ child_skew
            force = forces[index] + force
            tau[:, index] = moment[:, 2]
        return tau, force, moment


# -- Pinocchio -----------------------------------------------------------------------------

class _PinocchioWorkspace:
    """Three models of one arm and their data: with armature (the full M), rigid bodies only
    with and without gravity (so that rnea and C qd need no subtraction)."""

    def __init__(self, robot: RobotDescription, gravity: FloatArray, mass_scale: float
                 ) -> None:
        import pinocchio

        from kapvik_dynamics.pinocchio_model import build_pinocchio_model, tool_frame_id
        self.pin = pinocchio
        self.full = build_pinocchio_model(robot, mass_scale=mass_scale)
        self.full.gravity.linear = np.array(gravity)
        self.rigid = self.full.copy()
        self.rigid.armature = np.zeros(robot.dof)
        self.rigid_free = self.rigid.copy()
        self.rigid_free.gravity.linear = np.zeros(3)
        self.full_data = self.full.createData()
        self.rigid_data = self.rigid.createData()
        self.rigid_free_data = self.rigid_free.createData()
        self.tool_frame = tool_frame_id(self.full, robot.tool_frame)


# -- the unchecked kernel ------------------------------------------------------------------

LOCKED_ROTOR_INERTIA = 1e20   # kg m^2: an armature this large holds a joint as if locked


class DynamicsKernel:
    """The dynamics without input validation, for inner loops that validate at their edge.

    Every argument is a float64 (dof,) array (q, qd, qdd, tau), finite; results are fresh
    arrays. ArmDynamics is this plus validation; the plant steps this directly.
    gravity: (3,) m/s^2 in the base frame, finite.
    """

    def __init__(self, robot: RobotDescription, *, gravity: FloatArray, mass_scale: float,
                 friction_scale: float, backend: str) -> None:
        if backend not in BACKENDS:
            raise ValueError(f'backend must be one of {BACKENDS}, got {backend!r}')
        self.dof = robot.dof
        self.gravity = read_only_array(gravity)
        self.reflected_inertia = np.array(robot.reflected_inertia)
        self.friction_positive = friction_scale * np.array(robot.friction_positive)
        self.friction_negative = friction_scale * np.array(robot.friction_negative)
        self.newton_euler = NewtonEuler(robot, mass_scale=mass_scale)
        # NE's base accelerates against gravity; + 0.0: no negative zeros, so that the level
        # deck's (0, 0, g) is the very array of a scalar gravity along -z
        self._base_acceleration = -self.gravity[None, :] + 0.0
        self._no_base_acceleration = np.zeros((1, 3))
        self._identity = np.eye(self.dof)
        self._zeros = np.zeros(self.dof)
        choice = dict(AUTO_BACKENDS) if backend == 'auto' else \
            {site: backend for site in CALL_SITES}
        self.pinocchio = _PinocchioWorkspace(robot, gravity, mass_scale) \
            if 'pinocchio' in choice.values() else None
        self.backends: Mapping[str, str] = MappingProxyType(choice)
        # bind each call site to its implementation once, so that calls pay no dispatch
        for site in CALL_SITES:
            setattr(self, site, getattr(self, f'_{site}_{choice[site]}'))
        self._accelerators: dict[tuple[bool, ...], Accelerator] = {}

    # Bound in __init__ to the chosen backend's implementation (_<site>_<backend>):
    rnea: Callable[[FloatArray, FloatArray, FloatArray, bool, FloatArray | None], FloatArray]
    mass_matrix: Callable[[FloatArray], FloatArray]
    coriolis_matrix: Callable[[FloatArray, FloatArray], FloatArray]
    coriolis_torque: Callable[[FloatArray, FloatArray], FloatArray]
    gravity_torque: Callable[[FloatArray], FloatArray]
    inverse_dynamics: Callable[[FloatArray, FloatArray, FloatArray], FloatArray]
    """(q, qd, qdd) -> M qdd + C qd + G: rigid bodies plus rotor inertia, no friction."""
    forward_dynamics: Callable[[FloatArray, FloatArray, FloatArray], FloatArray]
    """(q, qd, tau) -> M^-1 (tau - C qd - G), tau net of friction."""
    base_wrench: Callable[[FloatArray, FloatArray, FloatArray], FloatArray]
    """(q, qd, qdd) -> (6,) force and moment of the arm on its base (ArmDynamics.base_wrench)."""

    # -- friction --------------------------------------------------------------------------
    def coulomb(self, qd: FloatArray) -> FloatArray:
        """Eq. 17: G Tc+ where qd > 0, G Tc- where qd < 0, 0 where qd == 0."""
        return (qd > 0.0) * self.friction_positive + (qd < 0.0) * self.friction_negative

    # -- locked joints (stiction, brakes, hard stops) --------------------------------------
    def locked_forward_dynamics(self, q: FloatArray, qd: FloatArray, tau: FloatArray,
                                locked: tuple[bool, ...]) -> FloatArray:
        """qdd with the locked joints held (their qd must be 0; their qdd is exactly 0).

        The free joints move under tau (net of friction) with the locked ones rigid.
        """
        return self.accelerator(locked)(q, qd, tau)

    def accelerator(self, locked: tuple[bool, ...]) -> Accelerator:
        """(q, qd, tau) -> qdd with the given joints locked, built once per pattern.

        On Pinocchio a locked joint gets an armature of LOCKED_ROTOR_INERTIA, which makes
        ABA treat it as rigid to machine precision (1e-16 against the reduced solve in the
        tests) at the cost of one ABA; on numpy the reduced system M_ff qdd_f = tau_f - h_f
        is solved.
        """
        function = self._accelerators.get(locked)
        if function is None:
            function = self._build_accelerator(locked)
            self._accelerators[locked] = function
        return function

    def _build_accelerator(self, locked: tuple[bool, ...]) -> Accelerator:
        if len(locked) != self.dof:
            raise ValueError(f'locked must have {self.dof} flags, got {len(locked)}')
        work = self.pinocchio
        if work is not None and self.backends['forward_dynamics'] == 'pinocchio':
            if not any(locked):
                return functools.partial(work.pin.aba, work.full, work.full_data)
            mask = np.array(locked, dtype=bool)
            model = work.full.copy()
            model.armature = self.reflected_inertia + LOCKED_ROTOR_INERTIA * mask
            data = model.createData()
            free = (~mask).astype(float)
            aba = work.pin.aba
            return lambda q, qd, tau: aba(model, data, q, qd, tau) * free
        if not any(locked):
            return self._forward_dynamics_numpy
        free_index = [index for index in range(self.dof) if not locked[index]]
        reduced = np.ix_(free_index, free_index)

        def reduced_solve(q: FloatArray, qd: FloatArray, tau: FloatArray) -> FloatArray:
            qdd = np.zeros(self.dof)
            if free_index:
                matrix, bias = self._mass_matrix_and_bias_numpy(q, qd)
                qdd[free_index] = np.linalg.solve(matrix[reduced], (tau - bias)[free_index])
            return qdd
        return reduced_solve

    # -- numpy implementations -------------------------------------------------------------
    def _ne(self, q: FloatArray, qd: FloatArray, qdd: FloatArray, gravity: bool,
            tip_force: FloatArray | None = None, tip_moment: FloatArray | None = None
            ) -> FloatArray:
        """One NE row (dof,)."""
        base = self._base_acceleration if gravity else self._no_base_acceleration
        return cast(FloatArray, self.newton_euler.torques(q, qd[None, :], qdd[None, :], base,
                                                          tip_force, tip_moment)[0])

    def _mass_matrix_and_bias_numpy(self, q: FloatArray, qd: FloatArray
                                    ) -> tuple[FloatArray, FloatArray]:
        """M(q) and C qd + G in one batched NE pass: rows 0..dof-1 are M's columns (eq. 15)."""
        rates = np.zeros((self.dof + 1, self.dof))
        rates[-1] = qd
        accelerations = np.zeros((self.dof + 1, self.dof))
        accelerations[:-1] = self._identity
        base = np.zeros((self.dof + 1, 3))
        base[-1] = self._base_acceleration[0]
        torques = self.newton_euler.torques(q, rates, accelerations, base)
        matrix = torques[:-1].T + np.diag(self.reflected_inertia)
        return 0.5 * (matrix + matrix.T), torques[-1]   # exactly symmetric

    def _rnea_numpy(self, q: FloatArray, qd: FloatArray, qdd: FloatArray, gravity: bool,
                    wrench: FloatArray | None) -> FloatArray:
        if wrench is None:
            return self._ne(q, qd, qdd, gravity)
        rotations, _ = self.newton_euler.placements(q)
        tip = rotations[-1]   # the tool exerts -wrench on the environment (row form of R^T)
        return self._ne(q, qd, qdd, gravity, -(wrench[None, :3] @ tip), -(wrench[None, 3:] @ tip))

    def _mass_matrix_numpy(self, q: FloatArray) -> FloatArray:
        columns = self.newton_euler.torques(q, np.zeros((self.dof, self.dof)), self._identity,
                                            np.zeros((self.dof, 3)))
        matrix = columns.T + np.diag(self.reflected_inertia)
        return 0.5 * (matrix + matrix.T)   # exactly symmetric (NE rounds each column alone)

    def _coriolis_matrix_numpy(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        scale = math.sqrt(qd @ qd)   # polarisation step: s = |qd| rounds best
        if scale == 0.0:
            return np.zeros((self.dof, self.dof))
        steps = scale * self._identity
        rates = np.concatenate((qd + steps, qd - steps))
        torques = self.newton_euler.torques(q, rates, np.zeros_like(rates),
                                            np.zeros((2 * self.dof, 3)))
        return (torques[:self.dof] - torques[self.dof:]).T / (4.0 * scale)

    def _coriolis_torque_numpy(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        return self._ne(q, qd, self._zeros, gravity=False)

    def _gravity_torque_numpy(self, q: FloatArray) -> FloatArray:
        return self._ne(q, self._zeros, self._zeros, gravity=True)

    def _inverse_dynamics_numpy(self, q: FloatArray, qd: FloatArray, qdd: FloatArray
                                ) -> FloatArray:
        return self._ne(q, qd, qdd, gravity=True) + self.reflected_inertia * qdd

    def inverse_dynamics_rows(self, q: FloatArray, qd: FloatArray, qdd: FloatArray
                              ) -> FloatArray:
        """inverse_dynamics for rows of states (B, dof) in one batched NE pass: 11,001
        states in 26 ms, against 117 ms one state at a time through Pinocchio."""
        return self.newton_euler.torques(q, qd, qdd, self._base_acceleration) \
            + self.reflected_inertia * qdd

    def _forward_dynamics_numpy(self, q: FloatArray, qd: FloatArray, tau: FloatArray
                                ) -> FloatArray:
        matrix, bias = self._mass_matrix_and_bias_numpy(q, qd)
        return cast(FloatArray, np.linalg.solve(matrix, tau - bias))

    def _base_wrench_numpy(self, q: FloatArray, qd: FloatArray, qdd: FloatArray
                           ) -> FloatArray:
        newton_euler = self.newton_euler
        _, force, moment = newton_euler.torques_and_base_load(
            q, qd[None, :], qdd[None, :], self._base_acceleration)
        rotation = newton_euler.rotations(q)[0]
        origin = newton_euler.origins[0]
        on_link = rotation @ force[0]
        about_base = rotation @ moment[0] + np.cross(origin, on_link)
        return cast(FloatArray, -np.concatenate((on_link, about_base)))

    # -- Pinocchio implementations ---------------------------------------------------------
    def _rnea_pinocchio(self, q: FloatArray, qd: FloatArray, qdd: FloatArray, gravity: bool,
                        wrench: FloatArray | None) -> FloatArray:
        work = self.pinocchio
        assert work is not None
        if gravity:
            tau = work.pin.rnea(work.rigid, work.rigid_data, q, qd, qdd)
        else:
            tau = work.pin.rnea(work.rigid_free, work.rigid_free_data, q, qd, qdd)
        if wrench is not None:   # a wrench w at the tool point costs -J^T w
            jacobian = work.pin.computeFrameJacobian(
                work.rigid, work.rigid_data, q, work.tool_frame,
                work.pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            tau = tau - jacobian.T @ wrench
        return cast(FloatArray, tau)

    def _mass_matrix_pinocchio(self, q: FloatArray) -> FloatArray:
        work = self.pinocchio
        assert work is not None
        return cast(FloatArray, work.pin.crba(work.full, work.full_data, q))   # both triangles

    def _coriolis_matrix_pinocchio(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        work = self.pinocchio
        assert work is not None
        return cast(FloatArray, work.pin.computeCoriolisMatrix(
            work.rigid_free, work.rigid_free_data, q, qd))

    def _coriolis_torque_pinocchio(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        work = self.pinocchio
        assert work is not None
        return cast(FloatArray, work.pin.nonLinearEffects(
            work.rigid_free, work.rigid_free_data, q, qd))

    def _gravity_torque_pinocchio(self, q: FloatArray) -> FloatArray:
        work = self.pinocchio
        assert work is not None
        return cast(FloatArray, work.pin.computeGeneralizedGravity(work.rigid, work.rigid_data, q))

    def _inverse_dynamics_pinocchio(self, q: FloatArray, qd: FloatArray, qdd: FloatArray
                                    ) -> FloatArray:
        work = self.pinocchio
        assert work is not None
        # includes the armature term G^2 Jm qdd
        return cast(FloatArray, work.pin.rnea(work.full, work.full_data, q, qd, qdd))

    def _forward_dynamics_pinocchio(self, q: FloatArray, qd: FloatArray, tau: FloatArray
                                    ) -> FloatArray:
        work = self.pinocchio
        assert work is not None
        return cast(FloatArray, work.pin.aba(work.full, work.full_data, q, qd, tau))

    def _base_wrench_pinocchio(self, q: FloatArray, qd: FloatArray, qdd: FloatArray
                               ) -> FloatArray:
        work = self.pinocchio
        assert work is not None
        data = work.rigid_data
        work.pin.rnea(work.rigid, data, q, qd, qdd)
        # f[1]: what the base exerts on the arm, in joint 1's frame; liMi[1] (joint 1's
        # parent is the base) takes it to the base frame, about its origin
        on_arm = data.liMi[1].act(data.f[1])
        return -np.concatenate((on_arm.linear, on_arm.angular))


# -- the public model ----------------------------------------------------------------------

class ArmDynamics:
    """M, C, G, F, inverse and forward dynamics of the arm; tau = M qdd + C qd + G + F.

    gravity: the magnitude in m/s^2 (default robot.gravity), along the attitude's down
    (default robot.attitude: the rover's roll and pitch; level: -z of the base), or a (3,)
    vector in the base frame (then without attitude). mass_scale multiplies every
    link mass and inertia, friction_scale both Coulomb levels (the plant runs perturbed
    against the controller's nominal model); the rotor inertia G^2 Jm is not scaled.
    backend: 'numpy' (our NE), 'pinocchio', or 'auto' (AUTO_BACKENDS per call site).
    Inputs are validated: a wrong shape, NaN or inf raises ValueError naming the argument.
    """

    def __init__(self, robot: RobotDescription, *, gravity: Any = None,
                 attitude: Attitude | None = None, mass_scale: float = 1.0,
                 friction_scale: float = 1.0, backend: str = 'auto') -> None:
        self.robot = robot
        self.dof = robot.dof
        self.gravity, self.gravity_vector = _gravity(robot, gravity, attitude)   # m/s^2
        self.mass_scale = _non_negative(mass_scale, 'mass_scale')
        if self.mass_scale == 0.0:
            raise ValueError('mass_scale must be > 0, got 0')
        self.friction_scale = _non_negative(friction_scale, 'friction_scale')
        self.kernel = DynamicsKernel(robot, gravity=self.gravity_vector,
                                     mass_scale=self.mass_scale,
                                     friction_scale=self.friction_scale, backend=backend)

    @property
    def backends(self) -> Mapping[str, str]:
        """The backend each call site uses ('numpy' or 'pinocchio')."""
        return self.kernel.backends

    @property
    def friction_positive(self) -> FloatArray:
        """Friction level while qd > 0 (G Tc+ times friction_scale), N m."""
        return self.kernel.friction_positive

    @property
    def friction_negative(self) -> FloatArray:
        """Friction level while qd < 0 (G Tc- times friction_scale, negative), N m."""
        return self.kernel.friction_negative

    def rnea(self, q: Any, qd: Any, qdd: Any, *, gravity: bool = True,
             external_wrench: Any = None) -> FloatArray:
        """Rigid-body inverse dynamics NE(q, qd, qdd), N m: no rotor inertia, no friction.

        external_wrench: (6,) [force (N), moment (N m)] that the environment applies to the
        tool at the tool point, in the base frame; the torques then include -J^T wrench.
        """
        q = as_vector(q, 'q', self.dof)
        qd = as_vector(qd, 'qd', self.dof)
        qdd = as_vector(qdd, 'qdd', self.dof)
        wrench = None if external_wrench is None else as_vector(
            external_wrench, 'external_wrench', 6)
        return self.kernel.rnea(q, qd, qdd, bool(gravity), wrench)

    def mass_matrix(self, q: Any) -> FloatArray:
        """M(q) (dof, dof), kg m^2: NE columns (eq. 15) plus G^2 Jm on the diagonal."""
        return self.kernel.mass_matrix(as_vector(q, 'q', self.dof))

    def coriolis_matrix(self, q: Any, qd: Any) -> FloatArray:
        """C(q, qd) (dof, dof): the Christoffel factorisation (dM/dt - 2C skew-symmetric)."""
        return self.kernel.coriolis_matrix(as_vector(q, 'q', self.dof),
                                           as_vector(qd, 'qd', self.dof))

    def coriolis_torque(self, q: Any, qd: Any) -> FloatArray:
        """C(q, qd) qd, N m: centrifugal and Coriolis torques."""
        return self.kernel.coriolis_torque(as_vector(q, 'q', self.dof),
                                           as_vector(qd, 'qd', self.dof))

    def gravity_torque(self, q: Any) -> FloatArray:
        """G(q) = NE(q, 0, 0), N m (eq. 16): the torque that holds the arm still."""
        return self.kernel.gravity_torque(as_vector(q, 'q', self.dof))

    def friction_torque(self, qd: Any, *, smoothing_velocity: float = 0.0) -> FloatArray:
        """Coulomb friction at the joint output F(qd), N m (eq. 17).

        G Tc+ for qd > 0, G Tc- (negative) for qd < 0, 0 at qd == 0. With
        smoothing_velocity = v_s > 0 the step becomes level * tanh(qd / v_s) (level G Tc+ on
        the positive side, |G Tc-| on the negative side): continuous, 0 at 0, within 1 % of
        the Coulomb level beyond 2.65 v_s. It is what a controller can compensate with
        without chattering on velocity noise; the plant uses the discontinuous model.
        """
        qd = as_vector(qd, 'qd', self.dof)
        smoothing = _non_negative(smoothing_velocity, 'smoothing_velocity')
        if smoothing > 0.0:
            level = np.where(qd >= 0.0, self.kernel.friction_positive,
                             -self.kernel.friction_negative)
            return cast(FloatArray, level * np.tanh(qd / smoothing))
        return self.kernel.coulomb(qd)

    def inverse_dynamics(self, q: Any, qd: Any, qdd: Any, *, friction_velocity: Any = None
                         ) -> FloatArray:
        """tau = M qdd + C qd + G + F, N m, in one pass: NE + G^2 Jm qdd + F.

        friction_velocity: the velocity whose sign selects the friction level (e.g. the
        desired velocity, so that measurement noise cannot flip it); default qd.
        """
        q = as_vector(q, 'q', self.dof)
        qd = as_vector(qd, 'qd', self.dof)
        qdd = as_vector(qdd, 'qdd', self.dof)
        slip = qd if friction_velocity is None else \
            as_vector(friction_velocity, 'friction_velocity', self.dof)
        return self.kernel.inverse_dynamics(q, qd, qdd) + self.kernel.coulomb(slip)

    def inverse_dynamics_rows(self, q: Any, qd: Any, qdd: Any) -> FloatArray:
        """inverse_dynamics of each row of q, qd, qdd (B, dof): (B, dof) N m, friction at
        the sign of qd. One batched pass: what checks a sampled trajectory's torques."""
        arrays = []
        for name, values in (('q', q), ('qd', qd), ('qdd', qdd)):
            array = np.asarray(values, dtype=float)
            if array.ndim != 2 or array.shape[1] != self.dof:
                raise ValueError(f'{name} must have shape (rows, {self.dof}), got {array.shape}')
            if not np.all(np.isfinite(array)):
                raise ValueError(f'{name} must be finite')
            arrays.append(array)
        q, qd, qdd = arrays
        if not q.shape == qd.shape == qdd.shape:
            raise ValueError(f'q, qd and qdd must have the same shape, got {q.shape}, '
                             f'{qd.shape}, {qdd.shape}')
        return self.kernel.inverse_dynamics_rows(q, qd, qdd) + self.kernel.coulomb(qd)

    def forward_dynamics(self, q: Any, qd: Any, tau: Any) -> FloatArray:
        """qdd = M^-1 (tau - C qd - G - F(qd)), rad/s^2 (friction at the sign of qd).

        Where qd == 0 eq. 17 gives no friction: this is the free-motion model; the plant
        adds stiction (a joint at rest stays there while friction can hold it).
        """
        q = as_vector(q, 'q', self.dof)
        qd = as_vector(qd, 'qd', self.dof)
        tau = as_vector(tau, 'tau', self.dof)
        return self.kernel.forward_dynamics(q, qd, tau - self.kernel.coulomb(qd))

    def kinetic_energy(self, q: Any, qd: Any) -> float:
        """qd^T M qd / 2, J (the rotors' kinetic energy included)."""
        qd = as_vector(qd, 'qd', self.dof)
        return 0.5 * float(qd @ self.mass_matrix(q) @ qd)

    def base_wrench(self, q: Any, qd: Any, qdd: Any) -> FloatArray:
        """(6,) [force (N), moment (N m)] the arm exerts on its base (the rover deck) in the
        base frame, the moment about the base origin: the base wrench of the Newton-Euler
        recursion, -(R_1 f_1, R_1 n_1 + P_1 x R_1 f_1), in gravity (payload included).

        At rest it is the moving arm's weight m g_arm (straight down in the world, tilted in
        the base on a slope) and that weight's moment about the base. The azimuth actuator
        sits on the deck and does not move with the arm (brief sec. 3): its weight is not in
        it. The rotors' own angular momentum (Jm G qd, about
        1e-3 N m s) is left out, as in M's rigid-body part.
        """
        return self.kernel.base_wrench(as_vector(q, 'q', self.dof), as_vector(qd, 'qd', self.dof),
                                       as_vector(qdd, 'qdd', self.dof))

    def potential_energy(self, q: Any) -> float:
        """Gravitational energy -sum m_i g_arm . p_i = g sum m_i h_i of the link centres of
        mass p_i, h_i their heights along up = -g_arm / g, J (0 at the base origin)."""
        newton_euler = self.kernel.newton_euler
        rotations, origins = newton_euler.placements(as_vector(q, 'q', self.dof))
        if self.gravity == 0.0:
            return 0.0
        # up is exactly (0, 0, 1) on the level: the heights are then the z of the centres
        up = -self.gravity_vector / self.gravity + 0.0
        return self.gravity * math.fsum(
            mass * (up @ origins[index] + (up @ rotations[index]) @ com)
            for index, (mass, com) in enumerate(
                zip(newton_euler.masses, newton_euler.coms, strict=True)))
