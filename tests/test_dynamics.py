"""Dynamics: our Newton-Euler against Pinocchio, the structure of M and C, friction, inputs."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio
import pytest

from kapvik_description import RobotDescription
from kapvik_dynamics.dynamics import AUTO_BACKENDS, CALL_SITES, ArmDynamics
from kapvik_dynamics.pinocchio_model import build_pinocchio_model, tool_frame_id

STATES = 1000
RELATIVE = 1e-9


def random_states(robot: RobotDescription, count: int, seed: int
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions within the limits; velocities up to 3x and accelerations up to 10x the limits
    (beyond what the arm can do, so that the quadratic terms are not negligible)."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(robot.lower_limits, robot.upper_limits, (count, robot.dof))
    qd = rng.uniform(-3.0, 3.0, (count, robot.dof)) * robot.velocity_limits
    qdd = rng.uniform(-10.0, 10.0, (count, robot.dof)) * robot.max_accelerations
    return q, qd, qdd


def assert_relative(ours: np.ndarray, reference: np.ndarray, what: str) -> None:
    error = np.linalg.norm(ours - reference)
    assert error <= RELATIVE * max(np.linalg.norm(reference), 1e-12), \
        f'{what}: |error| {error:.3g} vs |reference| {np.linalg.norm(reference):.3g}'


@pytest.fixture(scope='module')
def numpy_dynamics(robot: RobotDescription) -> ArmDynamics:
    return ArmDynamics(robot, backend='numpy')


@pytest.fixture(scope='module')
def pinocchio_dynamics(robot: RobotDescription) -> ArmDynamics:
    return ArmDynamics(robot, backend='pinocchio')


@pytest.mark.parametrize('backend', ['numpy', 'pinocchio', 'auto'])
def test_equals_pinocchio_at_random_states(robot: RobotDescription, backend: str) -> None:
    dynamics = ArmDynamics(robot, backend=backend)
    model = build_pinocchio_model(robot)   # an independent model: raw Pinocchio calls
    data = model.createData()
    for q, qd, qdd in zip(*random_states(robot, STATES, seed=1), strict=True):
        mass = dynamics.mass_matrix(q)
        assert_relative(mass, pinocchio.crba(model, data, q), 'M')
        gravity = pinocchio.computeGeneralizedGravity(model, data, q)
        assert_relative(dynamics.gravity_torque(q), gravity, 'G')
        coriolis = pinocchio.nonLinearEffects(model, data, q, qd) - gravity
        assert_relative(dynamics.coriolis_torque(q, qd), coriolis, 'C qd')
        assert_relative(dynamics.coriolis_matrix(q, qd) @ qd, coriolis, 'C(q, qd) qd')
        full = pinocchio.rnea(model, data, q, qd, qdd) + dynamics.friction_torque(qd)
        assert_relative(dynamics.inverse_dynamics(q, qd, qdd), full, 'inverse dynamics')
        rigid = full - dynamics.friction_torque(qd) - model.armature * qdd
        assert_relative(dynamics.rnea(q, qd, qdd), rigid, 'rnea')


def test_coriolis_matrix_is_pinocchios_factorisation(robot: RobotDescription,
                                                     numpy_dynamics: ArmDynamics) -> None:
    model = build_pinocchio_model(robot)
    data = model.createData()
    for q, qd, _ in zip(*random_states(robot, 200, seed=2), strict=True):
        assert_relative(numpy_dynamics.coriolis_matrix(q, qd),
                        pinocchio.computeCoriolisMatrix(model, data, q, qd), 'C')


def test_mass_matrix_is_symmetric_positive_definite(robot: RobotDescription,
                                                    numpy_dynamics: ArmDynamics,
                                                    pinocchio_dynamics: ArmDynamics) -> None:
    for q, _, _ in zip(*random_states(robot, 200, seed=3), strict=True):
        for dynamics in (numpy_dynamics, pinocchio_dynamics):
            mass = dynamics.mass_matrix(q)
            np.testing.assert_array_equal(mass, mass.T)
            np.linalg.cholesky(mass)   # raises unless positive definite
            # the rotors (40 to 102 kg m^2) dominate the links (at most 1.3 kg m^2)
            rigid = mass - np.diag(robot.reflected_inertia)
            assert np.all(np.linalg.eigvalsh(rigid) > -1e-12)
            assert np.max(np.abs(rigid)) < 1.5


def test_mass_matrix_columns_are_newton_euler(robot: RobotDescription,
                                              numpy_dynamics: ArmDynamics) -> None:
    """Eq. 15: M e_j = NE(q, 0, e_j) without gravity, plus G^2 Jm on the diagonal."""
    q = np.array([0.4, -0.6, 1.2, -0.3])
    mass = numpy_dynamics.mass_matrix(q)
    for column in range(robot.dof):
        unit = np.eye(robot.dof)[column]
        expected = numpy_dynamics.rnea(q, np.zeros(4), unit, gravity=False) \
            + robot.reflected_inertia * unit
        np.testing.assert_allclose(mass[:, column], expected, rtol=1e-14, atol=1e-16)


def test_mass_matrix_derivative_minus_2c_is_skew(robot: RobotDescription,
                                                 numpy_dynamics: ArmDynamics,
                                                 pinocchio_dynamics: ArmDynamics) -> None:
    epsilon = 1e-3
    mass = numpy_dynamics.mass_matrix
    for q, qd, _ in zip(*random_states(robot, 50, seed=5), strict=True):
        # dM/dt along the motion: 5-point central difference of M(q + t qd), O(t^4)
        mass_rate = (8.0 * (mass(q + epsilon * qd) - mass(q - epsilon * qd))
                     - (mass(q + 2.0 * epsilon * qd) - mass(q - 2.0 * epsilon * qd))) \
            / (12.0 * epsilon)
        scale = np.max(np.abs(mass_rate)) + 1e-12
        for dynamics in (numpy_dynamics, pinocchio_dynamics):
            skew = mass_rate - 2.0 * dynamics.coriolis_matrix(q, qd)
            assert np.max(np.abs(skew + skew.T)) <= 1e-7 * scale
            assert np.max(np.abs(skew)) > 1e-3 * scale   # not trivially zero
        # control: another matrix with the same C qd, c qd^T / |qd|^2, is not skew-compatible
        coriolis = numpy_dynamics.coriolis_torque(q, qd)
        other = mass_rate - 2.0 * np.outer(coriolis, qd) / (qd @ qd)
        assert np.max(np.abs(other + other.T)) > 1e-3 * scale


def test_coriolis_is_quadratic_and_vanishes_at_rest(numpy_dynamics: ArmDynamics) -> None:
    q, qd = np.array([0.1, 0.5, -0.8, 0.2]), np.array([0.1, -0.05, 0.2, 0.15])
    np.testing.assert_allclose(numpy_dynamics.coriolis_torque(q, 3.0 * qd),
                               9.0 * numpy_dynamics.coriolis_torque(q, qd), rtol=1e-13)
    np.testing.assert_array_equal(numpy_dynamics.coriolis_matrix(q, np.zeros(4)), 0.0)
    np.testing.assert_allclose(numpy_dynamics.coriolis_torque(q, np.zeros(4)), 0.0, atol=1e-18)


def test_gravity_is_the_gradient_of_the_potential_energy(robot: RobotDescription,
                                                         numpy_dynamics: ArmDynamics) -> None:
    epsilon = 1e-6
    for q, _, _ in zip(*random_states(robot, 20, seed=6), strict=True):
        gradient = [(numpy_dynamics.potential_energy(q + epsilon * unit)
                     - numpy_dynamics.potential_energy(q - epsilon * unit)) / (2.0 * epsilon)
                    for unit in np.eye(robot.dof)]
        np.testing.assert_allclose(numpy_dynamics.gravity_torque(q), gradient, atol=1e-8)


def test_potential_and_kinetic_energy_equal_pinocchios(robot: RobotDescription,
                                                       numpy_dynamics: ArmDynamics) -> None:
    model = build_pinocchio_model(robot)
    data = model.createData()
    for q, qd, _ in zip(*random_states(robot, 20, seed=7), strict=True):
        assert numpy_dynamics.potential_energy(q) == pytest.approx(
            pinocchio.computePotentialEnergy(model, data, q), rel=1e-12, abs=1e-14)
        mass = pinocchio.crba(model, data, q)
        assert numpy_dynamics.kinetic_energy(q, qd) == pytest.approx(0.5 * qd @ mass @ qd,
                                                                     rel=1e-12)


def test_gravity_torques_at_the_named_configurations(robot: RobotDescription,
                                                     pinocchio_dynamics: ArmDynamics) -> None:
    """The numbers docs/dynamics.md quotes (Mars gravity; J1 and J4 carry no gravity load)."""
    expected = {'stowage': [0.0, -2.7818, 2.3247, 0.0],
                'navigation': [0.0, -4.8993, -1.5917, 0.0],
                'sample_retrieval': [0.0, 5.8144, 0.8863, 0.0],
                'sample_transfer': [0.0, 3.2909, 1.1522, 0.0]}
    for name, torque in expected.items():
        np.testing.assert_allclose(
            pinocchio_dynamics.gravity_torque(robot.configuration(name).positions), torque,
            atol=5e-5, err_msg=name)


def test_external_wrench_at_the_tool(robot: RobotDescription, numpy_dynamics: ArmDynamics,
                                     pinocchio_dynamics: ArmDynamics) -> None:
    model = build_pinocchio_model(robot)
    data = model.createData()
    frame = tool_frame_id(model)
    for q, qd, qdd in zip(*random_states(robot, 50, seed=8), strict=True):
        wrench = np.random.default_rng(9).normal(size=6)
        jacobian = pinocchio.computeFrameJacobian(model, data, q, frame,
                                                  pinocchio.LOCAL_WORLD_ALIGNED)
        expected = numpy_dynamics.rnea(q, qd, qdd) - jacobian.T @ wrench
        for dynamics in (numpy_dynamics, pinocchio_dynamics):
            assert_relative(dynamics.rnea(q, qd, qdd, external_wrench=wrench), expected,
                            'rnea with wrench')
    # a payload's weight on the tool costs what the same mass at the tool point costs
    q = robot.configuration('sample_transfer').positions
    weight = np.array([0.0, 0.0, -0.2 * robot.gravity, 0.0, 0.0, 0.0])
    heavier = ArmDynamics(dataclasses.replace(
        robot, tool=dataclasses.replace(robot.tool, mass=robot.tool.mass + 0.2)), backend='numpy')
    np.testing.assert_allclose(numpy_dynamics.rnea(q, np.zeros(4), np.zeros(4),
                                                   external_wrench=weight),
                               heavier.gravity_torque(q), rtol=1e-12, atol=1e-14)


def test_friction_is_eq_17(robot: RobotDescription, numpy_dynamics: ArmDynamics) -> None:
    friction = numpy_dynamics.friction_torque([0.1, -0.1, 0.0, 1e-300])
    assert friction[0] == pytest.approx(robot.gear_ratios[0] * 1.5e-4)    # +1.26 N m
    assert friction[1] == pytest.approx(-robot.gear_ratios[1] * 5e-4)     # -4.20 N m
    assert friction[2] == 0.0
    assert friction[3] == pytest.approx(robot.gear_ratios[3] * 1.5e-4)
    np.testing.assert_allclose(robot.friction_positive[:2], 1.26)
    np.testing.assert_allclose(robot.friction_negative[:2], -4.2)
    scaled = ArmDynamics(robot, friction_scale=0.9).friction_torque([1.0, -1.0, 1.0, -1.0])
    np.testing.assert_allclose(scaled, 0.9 * numpy_dynamics.friction_torque([1, -1, 1, -1]))


def test_smoothed_friction_is_continuous_and_zero_at_rest(robot: RobotDescription,
                                                          numpy_dynamics: ArmDynamics) -> None:
    smoothing = 1e-3
    assert np.all(numpy_dynamics.friction_torque(np.zeros(4),
                                                 smoothing_velocity=smoothing) == 0.0)
    far = numpy_dynamics.friction_torque([1.0, -1.0, 1.0, -1.0], smoothing_velocity=smoothing)
    np.testing.assert_allclose(far, numpy_dynamics.friction_torque([1.0, -1.0, 1.0, -1.0]))
    tiny = numpy_dynamics.friction_torque([1e-9, -1e-9, 1e-9, -1e-9],
                                          smoothing_velocity=smoothing)
    assert np.max(np.abs(tiny)) < 1e-5
    # monotonic across 0 on every joint
    rates = np.linspace(-5 * smoothing, 5 * smoothing, 101)
    values = np.array([numpy_dynamics.friction_torque(np.full(4, rate),
                                                      smoothing_velocity=smoothing)
                       for rate in rates])
    assert np.all(np.diff(values, axis=0) >= 0.0)
    at_one_percent = numpy_dynamics.friction_torque(np.full(4, 2.65 * smoothing),
                                                    smoothing_velocity=smoothing)
    np.testing.assert_allclose(at_one_percent, robot.friction_positive, rtol=0.01)


def test_inverse_dynamics_is_the_sum_of_its_terms(robot: RobotDescription,
                                                  numpy_dynamics: ArmDynamics,
                                                  pinocchio_dynamics: ArmDynamics) -> None:
    for q, qd, qdd in zip(*random_states(robot, 50, seed=10), strict=True):
        for dynamics in (numpy_dynamics, pinocchio_dynamics):
            total = dynamics.mass_matrix(q) @ qdd + dynamics.coriolis_matrix(q, qd) @ qd \
                + dynamics.gravity_torque(q) + dynamics.friction_torque(qd)
            assert_relative(dynamics.inverse_dynamics(q, qd, qdd), total, 'sum of terms')
    q, qd, qdd = np.zeros(4), np.array([0.1, -0.1, 0.1, -0.1]), np.zeros(4)
    desired = np.array([-0.1, 0.1, 0.0, -0.1])   # the sign that selects the friction level
    expected = numpy_dynamics.inverse_dynamics(q, qd, qdd) - numpy_dynamics.friction_torque(qd) \
        + numpy_dynamics.friction_torque(desired)
    np.testing.assert_allclose(numpy_dynamics.inverse_dynamics(
        q, qd, qdd, friction_velocity=desired), expected, rtol=1e-14, atol=1e-14)


def test_rows_of_states_are_each_states_inverse_dynamics(robot: RobotDescription,
                                                        numpy_dynamics: ArmDynamics,
                                                        pinocchio_dynamics: ArmDynamics) -> None:
    q, qd, qdd = random_states(robot, 200, seed=12)
    qd[::7] = 0.0   # at rest: no friction
    for dynamics in (numpy_dynamics, pinocchio_dynamics):
        rows = dynamics.inverse_dynamics_rows(q, qd, qdd)
        assert rows.shape == (200, robot.dof)
        for row, state in zip(rows, zip(q, qd, qdd, strict=True), strict=True):
            assert_relative(row, pinocchio_dynamics.inverse_dynamics(*state), 'rows')
    # one state as the only row: the single-state NE up to rounding
    np.testing.assert_allclose(numpy_dynamics.inverse_dynamics_rows(q[:1], qd[:1], qdd[:1])[0],
                               numpy_dynamics.inverse_dynamics(q[0], qd[0], qdd[0]),
                               rtol=1e-13, atol=1e-13)
    for bad, message in (((q[:, :3], qd, qdd), r'q must have shape \(rows, 4\)'),
                         ((q, qd[:10], qdd), 'the same shape'),
                         ((q, qd, np.full_like(qdd, np.nan)), 'qdd must be finite')):
        with pytest.raises(ValueError, match=message):
            numpy_dynamics.inverse_dynamics_rows(*bad)


def test_forward_dynamics_inverts_inverse_dynamics(robot: RobotDescription,
                                                   numpy_dynamics: ArmDynamics,
                                                   pinocchio_dynamics: ArmDynamics) -> None:
    for q, qd, qdd in zip(*random_states(robot, 100, seed=11), strict=True):
        for dynamics in (numpy_dynamics, pinocchio_dynamics):
            tau = dynamics.inverse_dynamics(q, qd, qdd)
            np.testing.assert_allclose(dynamics.forward_dynamics(q, qd, tau), qdd,
                                       rtol=1e-10, atol=1e-13)


def test_locked_joints_match_the_reduced_solve(robot: RobotDescription,
                                               numpy_dynamics: ArmDynamics,
                                               pinocchio_dynamics: ArmDynamics) -> None:
    """The plant's stiction model: the big-armature ABA equals solving M_ff qdd_f = tau_f - h_f."""
    rng = np.random.default_rng(12)
    for q, qd, _ in zip(*random_states(robot, 50, seed=12), strict=True):
        locked = tuple(bool(flag) for flag in rng.integers(0, 2, robot.dof))
        rates = np.where(locked, 0.0, qd)
        tau = rng.uniform(-10.0, 10.0, robot.dof)
        reduced = numpy_dynamics.kernel.locked_forward_dynamics(q, rates, tau, locked)
        fast = pinocchio_dynamics.kernel.locked_forward_dynamics(q, rates, tau, locked)
        assert np.all(fast[list(locked)] == 0.0) and np.all(reduced[list(locked)] == 0.0)
        np.testing.assert_allclose(fast, reduced, rtol=1e-12, atol=1e-16)


def test_gravity_and_mass_scale(robot: RobotDescription) -> None:
    q = robot.configuration('sample_transfer').positions
    mars = ArmDynamics(robot)
    earth = ArmDynamics(robot, gravity=9.81)
    np.testing.assert_allclose(earth.gravity_torque(q), mars.gravity_torque(q) * 9.81 / 3.71,
                               rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(ArmDynamics(robot, gravity=0.0).gravity_torque(q), 0.0)
    for backend in ('numpy', 'pinocchio'):
        heavy = ArmDynamics(robot, mass_scale=1.1, backend=backend)
        np.testing.assert_allclose(heavy.gravity_torque(q), 1.1 * mars.gravity_torque(q),
                                   rtol=1e-12, atol=1e-15)
        rigid = mars.mass_matrix(q) - np.diag(robot.reflected_inertia)
        np.testing.assert_allclose(heavy.mass_matrix(q) - np.diag(robot.reflected_inertia),
                                   1.1 * rigid, rtol=1e-9, atol=1e-15)


def test_backend_choice(robot: RobotDescription) -> None:
    assert set(AUTO_BACKENDS) == set(CALL_SITES)
    assert dict(ArmDynamics(robot).backends) == dict(AUTO_BACKENDS)
    assert set(ArmDynamics(robot, backend='numpy').backends.values()) == {'numpy'}
    with pytest.raises(ValueError, match='backend'):
        ArmDynamics(robot, backend='matlab')


@pytest.mark.parametrize('bad, message', [
    ([0.0, 0.0, math.nan, 0.0], 'finite'), ([0.0, math.inf, 0.0, 0.0], 'finite'),
    ([0.0, 0.0, 0.0], 'shape'), ([[0.0] * 4], 'shape'), ('abcd', 'numbers')])
def test_bad_inputs_name_the_argument(robot: RobotDescription, numpy_dynamics: ArmDynamics,
                                      bad: object, message: str) -> None:
    good = np.zeros(robot.dof)
    calls = {
        'q': lambda: numpy_dynamics.mass_matrix(bad),
        'qd': lambda: numpy_dynamics.coriolis_matrix(good, bad),
        'qdd': lambda: numpy_dynamics.inverse_dynamics(good, good, bad),
        'tau': lambda: numpy_dynamics.forward_dynamics(good, good, bad),
        'friction_velocity': lambda: numpy_dynamics.inverse_dynamics(
            good, good, good, friction_velocity=bad),
    }
    for name, call in calls.items():
        with pytest.raises(ValueError, match=f'^{name} must.*{message}'):
            call()
    with pytest.raises(ValueError, match='external_wrench'):
        numpy_dynamics.rnea(good, good, good, external_wrench=[1.0, 2.0])


@pytest.mark.parametrize('keyword, value', [('gravity', -1.0), ('mass_scale', 0.0),
                                            ('friction_scale', math.nan),
                                            ('mass_scale', True)])
def test_bad_parameters(robot: RobotDescription, keyword: str, value: float) -> None:
    with pytest.raises(ValueError, match=keyword):
        ArmDynamics(robot, **{keyword: value})


def test_large_but_finite_inputs_are_accepted(numpy_dynamics: ArmDynamics) -> None:
    # the fast finiteness check (a dot product) overflows here; the exact one must accept
    torque = numpy_dynamics.gravity_torque([1e200, 0.0, 0.0, 0.0])
    assert np.all(np.isfinite(torque))
