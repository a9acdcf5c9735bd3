"""The rover on a slope: gravity turned by its attitude, in both dynamics backends."""

from __future__ import annotations

import math

import numpy as np
import pinocchio
import pytest

from kapvik_description import LEVEL, Attitude, RobotDescription, gravity_vector
from kapvik_description.attitude import attitude_from_specific_force
from kapvik_dynamics.dynamics import ArmDynamics, NewtonEuler
from kapvik_dynamics.pinocchio_model import build_pinocchio_model
from kapvik_dynamics.plant import ArmPlant
from test_dynamics import random_states
import test_power

BACKENDS = ('numpy', 'pinocchio')
RELATIVE = 1e-12
TILTS = [Attitude.from_degrees(roll, pitch)
         for roll, pitch in ((10.0, 0.0), (0.0, 10.0), (-7.5, 15.0), (20.0, -20.0), (0.5, 0.0))]


def random_attitudes(count: int, seed: int) -> list[Attitude]:
    """Roll and pitch up to 35 deg each (beyond any slope a rover stands on)."""
    rng = np.random.default_rng(seed)
    return [Attitude(*rng.uniform(-math.radians(35.0), math.radians(35.0), 2))
            for _ in range(count)]


def world_gravity_in_base(gravity: float, attitude: Attitude, yaw: float = 0.0) -> np.ndarray:
    """R^T (0, 0, -g) with R from Pinocchio's rpyToMatrix (REP 103: Rz(yaw) Ry(pitch) Rx(roll)):
    a reference independent of kapvik_description.attitude."""
    rotation = pinocchio.rpy.rpyToMatrix(attitude.roll, attitude.pitch, yaw)
    return rotation.T @ np.array([0.0, 0.0, -gravity])


def reference_model(robot: RobotDescription, attitude: Attitude
                    ) -> tuple[pinocchio.Model, pinocchio.Data]:
    """The level arm's Pinocchio model, its gravity set to the rotated vector by hand."""
    model = build_pinocchio_model(robot)
    model.gravity.linear = world_gravity_in_base(robot.gravity, attitude)
    return model, model.createData()


def assert_relative(ours: np.ndarray, reference: np.ndarray, what: str) -> None:
    error = float(np.linalg.norm(ours - reference))
    assert error <= RELATIVE * max(float(np.linalg.norm(reference)), 1e-12), \
        f'{what}: |error| {error:.3g} vs |reference| {np.linalg.norm(reference):.3g}'


# -- the gravity vector ----------------------------------------------------------------------

def test_level_gravity_is_exactly_down() -> None:
    vector = gravity_vector(3.71)
    assert vector.tolist() == [0.0, 0.0, -3.71]
    assert not np.signbit(vector[:2]).any()   # no negative zeros
    assert not vector.flags.writeable
    assert LEVEL.level and LEVEL.tilt == 0.0


@pytest.mark.parametrize('yaw', [0.0, 1.0, -2.5])
def test_gravity_vector_is_the_rotated_world_gravity_whatever_the_yaw(yaw: float) -> None:
    for attitude in random_attitudes(50, seed=1) + TILTS:
        vector = gravity_vector(3.71, attitude)
        np.testing.assert_allclose(vector, world_gravity_in_base(3.71, attitude, yaw),
                                   rtol=0.0, atol=1e-15)
        assert float(np.linalg.norm(vector)) == pytest.approx(3.71, rel=1e-15)
        # the tilt is the angle between the deck's normal and the vertical
        assert math.acos(-vector[2] / 3.71) == pytest.approx(attitude.tilt, abs=1e-7)


def test_directions_of_rep_103() -> None:
    """Nose down (positive pitch): gravity pulls forward; right side down (positive roll):
    it pulls to the right, -y."""
    forward = gravity_vector(3.71, Attitude.from_degrees(0.0, 10.0))
    assert forward[0] == pytest.approx(3.71 * math.sin(math.radians(10.0)))
    assert forward[1] == 0.0
    right = gravity_vector(3.71, Attitude.from_degrees(10.0, 0.0))
    assert right[1] == pytest.approx(-3.71 * math.sin(math.radians(10.0)))
    assert right[0] == 0.0


def test_attitude_from_an_accelerometer_at_rest() -> None:
    for attitude in random_attitudes(50, seed=2):
        measured = attitude_from_specific_force(-gravity_vector(3.71, attitude))
        assert measured.roll == pytest.approx(attitude.roll, abs=1e-14)
        assert measured.pitch == pytest.approx(attitude.pitch, abs=1e-14)
    with pytest.raises(ValueError, match='specific_force'):
        attitude_from_specific_force([0.0, 0.0, 0.0])


@pytest.mark.parametrize('roll, pitch', [(math.nan, 0.0), (0.0, math.inf), (True, 0.0),
                                         ('0', 0.0)])
def test_bad_attitudes_are_refused(roll: object, pitch: object) -> None:
    with pytest.raises(ValueError, match='roll|pitch'):
        Attitude(roll, pitch)   # type: ignore[arg-type]


def test_bad_gravity_arguments(robot: RobotDescription) -> None:
    with pytest.raises(ValueError, match='gravity'):
        gravity_vector(-1.0)
    with pytest.raises(ValueError, match='gravity'):
        ArmDynamics(robot, gravity=[0.0, 0.0])
    with pytest.raises(ValueError, match='gravity'):
        ArmDynamics(robot, gravity=[0.0, 0.0, math.nan])
    with pytest.raises(ValueError, match='attitude'):
        ArmDynamics(robot, gravity=[0.0, 0.0, -3.71], attitude=TILTS[0])
    with pytest.raises(TypeError, match='Attitude'):
        robot.with_attitude((0.1, 0.2))   # type: ignore[arg-type]


def test_the_ways_to_give_gravity_agree(robot: RobotDescription) -> None:
    attitude = TILTS[2]
    q = robot.configuration('sample_transfer').positions
    on_slope = robot.with_attitude(attitude)
    expected = ArmDynamics(on_slope).gravity_torque(q)
    for dynamics in (ArmDynamics(robot, attitude=attitude),
                     ArmDynamics(robot, gravity=gravity_vector(robot.gravity, attitude)),
                     ArmDynamics(on_slope, gravity=robot.gravity)):
        np.testing.assert_array_equal(dynamics.gravity_vector, on_slope.gravity_vector)
        np.testing.assert_array_equal(dynamics.gravity_torque(q), expected)
    assert ArmDynamics(on_slope).gravity == pytest.approx(robot.gravity, rel=1e-15)
    earth = ArmDynamics(on_slope, gravity=9.81)
    np.testing.assert_allclose(earth.gravity_torque(q), expected * 9.81 / robot.gravity,
                               rtol=1e-12)


# -- the level deck: the very operations of gravity along -z -----------------------------------

def test_level_deck_repeats_gravity_along_minus_z_bit_for_bit(robot: RobotDescription) -> None:
    """The level vector reaches the kernels as the scalar-gravity code built them: numpy NE's
    base acceleration (0, 0, g) and Pinocchio's model gravity (0, 0, -g), equal to the bit."""
    newton_euler = NewtonEuler(robot)
    model = build_pinocchio_model(robot)
    model.gravity.linear = np.array([0.0, 0.0, -robot.gravity])
    model.armature = np.zeros(robot.dof)
    data = model.createData()
    numpy_dynamics = ArmDynamics(robot.with_attitude(LEVEL), backend='numpy')
    pinocchio_dynamics = ArmDynamics(robot, backend='pinocchio')
    np.testing.assert_array_equal(numpy_dynamics.kernel._base_acceleration,
                                  [[0.0, 0.0, robot.gravity]])
    zeros = np.zeros((1, robot.dof))
    for q, _, _ in zip(*random_states(robot, 50, seed=3), strict=True):
        upward = newton_euler.torques(q, zeros, zeros, np.array([[0.0, 0.0, robot.gravity]]))
        assert numpy_dynamics.gravity_torque(q).tobytes() == upward[0].tobytes()
        reference = pinocchio.computeGeneralizedGravity(model, data, q)
        assert pinocchio_dynamics.gravity_torque(q).tobytes() == reference.tobytes()


# -- gravity torques, inverse and forward dynamics under tilt ----------------------------------

@pytest.mark.parametrize('backend', BACKENDS)
def test_tilted_dynamics_equal_pinocchios_rnea_with_the_rotated_gravity(
        robot: RobotDescription, backend: str) -> None:
    states = zip(*random_states(robot, 200, seed=4), random_attitudes(200, seed=5), strict=True)
    for q, qd, qdd, attitude in states:
        dynamics = ArmDynamics(robot.with_attitude(attitude), backend=backend)
        model, data = reference_model(robot, attitude)
        zeros = np.zeros(robot.dof)
        assert_relative(dynamics.gravity_torque(q), pinocchio.rnea(model, data, q, zeros, zeros),
                        f'G at {attitude}')
        full = pinocchio.rnea(model, data, q, qd, qdd)   # with the armature G^2 Jm qdd
        assert_relative(dynamics.inverse_dynamics(q, qd, qdd) - dynamics.friction_torque(qd),
                        full, f'inverse dynamics at {attitude}')
        assert_relative(dynamics.rnea(q, qd, qdd), full - model.armature * qdd,
                        f'rnea at {attitude}')
        # gravity adds nothing to M and C
        level = ArmDynamics(robot, backend=backend)
        np.testing.assert_array_equal(dynamics.mass_matrix(q), level.mass_matrix(q))
        np.testing.assert_array_equal(dynamics.coriolis_matrix(q, qd),
                                      level.coriolis_matrix(q, qd))


def test_tilted_rows_are_each_states_inverse_dynamics(robot: RobotDescription) -> None:
    dynamics = ArmDynamics(robot.with_attitude(TILTS[3]))
    q, qd, qdd = random_states(robot, 100, seed=6)
    rows = dynamics.inverse_dynamics_rows(q, qd, qdd)
    for index in range(q.shape[0]):
        assert_relative(rows[index], dynamics.inverse_dynamics(q[index], qd[index], qdd[index]),
                        'rows')


@pytest.mark.parametrize('backend', BACKENDS)
def test_tilted_forward_dynamics_inverts_inverse_dynamics(robot: RobotDescription,
                                                          backend: str) -> None:
    states = zip(*random_states(robot, 100, seed=7), random_attitudes(100, seed=8), strict=True)
    for q, qd, qdd, attitude in states:
        dynamics = ArmDynamics(robot.with_attitude(attitude), backend=backend)
        tau = dynamics.inverse_dynamics(q, qd, qdd)
        np.testing.assert_allclose(dynamics.forward_dynamics(q, qd, tau), qdd, rtol=1e-9,
                                   atol=1e-9 * float(np.max(np.abs(qdd))))


def test_gravity_is_the_gradient_of_the_potential_energy_on_a_slope(
        robot: RobotDescription) -> None:
    epsilon = 1e-6
    states = zip(random_states(robot, 20, seed=9)[0], random_attitudes(20, seed=10), strict=True)
    for q, attitude in states:
        dynamics = ArmDynamics(robot.with_attitude(attitude), backend='numpy')
        model, data = reference_model(robot, attitude)
        assert dynamics.potential_energy(q) == pytest.approx(
            pinocchio.computePotentialEnergy(model, data, q), rel=1e-12, abs=1e-14)
        gradient = [(dynamics.potential_energy(q + epsilon * unit)
                     - dynamics.potential_energy(q - epsilon * unit)) / (2.0 * epsilon)
                    for unit in np.eye(robot.dof)]
        np.testing.assert_allclose(dynamics.gravity_torque(q), gradient, atol=1e-8)


# -- the azimuth joint ----------------------------------------------------------------------------

@pytest.mark.parametrize('backend', BACKENDS)
def test_azimuth_carries_a_gravity_load_on_any_tilt_and_none_on_the_level(
        robot: RobotDescription, backend: str) -> None:
    """G_1 = -(c x m g_arm)_z: the moment of the arm's weight about the vertical azimuth axis.
    Turning the azimuth, G_1 = A sin(q1) + B cos(q1) with amplitude m rho g sin(tilt), rho the
    distance of the arm's centre of mass from the axis; on the level it is 0."""
    model = build_pinocchio_model(robot)
    data = model.createData()
    mass = pinocchio.computeTotalMass(model)
    level = ArmDynamics(robot, backend=backend)
    azimuths = np.linspace(robot.lower_limits[0], robot.upper_limits[0], 13)
    for pose in ('navigation', 'sample_retrieval', 'sample_transfer'):
        q = np.array(robot.configuration(pose).positions)
        centre = pinocchio.centerOfMass(model, data, q)
        rho = math.hypot(centre[0], centre[1])
        assert rho > 0.05   # the arm reaches out from the axis
        for azimuth in azimuths:
            q[0] = azimuth
            assert abs(level.gravity_torque(q)[0]) <= 1e-14 * mass * rho * robot.gravity
        for attitude in TILTS:
            dynamics = ArmDynamics(robot.with_attitude(attitude), backend=backend)
            loads = []
            for azimuth in azimuths:
                q[0] = azimuth
                centre = pinocchio.centerOfMass(model, data, q)
                expected = -mass * np.cross(centre, dynamics.gravity_vector)[2]
                loads.append(dynamics.gravity_torque(q)[0])
                assert loads[-1] == pytest.approx(expected, rel=1e-12,
                                                  abs=1e-14 * mass * rho * robot.gravity)
            basis = np.column_stack((np.sin(azimuths), np.cos(azimuths)))
            (sine, cosine), *_ = np.linalg.lstsq(basis, np.array(loads), rcond=None)
            assert math.hypot(sine, cosine) == pytest.approx(
                mass * rho * robot.gravity * math.sin(attitude.tilt), rel=1e-9)


# -- the base wrench ----------------------------------------------------------------------------

@pytest.mark.parametrize('backend', BACKENDS)
@pytest.mark.parametrize('with_payload', [False, True])
def test_static_base_force_is_the_moving_mass_times_the_tilted_gravity(
        robot: RobotDescription, backend: str, with_payload: bool) -> None:
    assert robot.sample is not None
    payload = robot.sample.payload() if with_payload else None
    loaded = robot.with_payload(payload)
    model = build_pinocchio_model(loaded)
    data = model.createData()
    moving_mass = pinocchio.computeTotalMass(model)
    zeros = np.zeros(robot.dof)
    states = zip(random_states(robot, 30, seed=11)[0], random_attitudes(30, seed=12), strict=True)
    for q, attitude in states:
        dynamics = ArmDynamics(loaded.with_attitude(attitude), backend=backend)
        weight = moving_mass * gravity_vector(robot.gravity, attitude)
        wrench = dynamics.base_wrench(q, zeros, zeros)
        np.testing.assert_allclose(wrench[:3], weight, rtol=0.0, atol=1e-12 * robot.gravity)
        assert float(np.linalg.norm(wrench[:3])) == pytest.approx(moving_mass * robot.gravity,
                                                                  rel=1e-12)
        centre = pinocchio.centerOfMass(model, data, q)
        np.testing.assert_allclose(wrench[3:], np.cross(centre, weight), rtol=0.0,
                                   atol=1e-12 * robot.gravity)


# -- the plant and the energy balance on a slope -------------------------------------------------

def test_tilted_gravity_torque_holds_the_arm_the_level_one_does_not(
        robot: RobotDescription) -> None:
    on_slope = robot.with_attitude(Attitude.from_degrees(0.0, 15.0))
    start = np.array(robot.configuration('sample_transfer').positions)
    frictionless = ArmDynamics(on_slope, friction_scale=0.0)
    plant = ArmPlant(on_slope, frictionless, initial_positions=start)
    plant.set_command(frictionless.gravity_torque(start))
    plant.advance(10.0)
    np.testing.assert_allclose(plant.positions, start, rtol=0.0, atol=1e-9)
    plant = ArmPlant(on_slope, frictionless, initial_positions=start)
    plant.set_command(ArmDynamics(robot, friction_scale=0.0).gravity_torque(start))
    plant.advance(10.0)
    assert float(np.max(np.abs(plant.positions - start))) > 1e-3


@pytest.mark.parametrize('attitude', [Attitude.from_degrees(8.0, -12.0),
                                      Attitude.from_degrees(-15.0, 5.0)])
def test_energy_balance_holds_on_a_slope(robot: RobotDescription, attitude: Attitude) -> None:
    """tests/test_power.py's two balances (net work = change of kinetic + potential energy +
    friction losses), run on a robot whose gravity the slope turns: its dynamics, the plant
    and the potential energy all take the tilted vector from robot.with_attitude."""
    on_slope = robot.with_attitude(attitude)
    test_power.test_energy_balance_of_held_torques_sliding_joints(on_slope)
    test_power.test_energy_balance_with_reversals_and_sticking(on_slope)
