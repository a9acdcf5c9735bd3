"""The simulated arm: energy, holding, stick-slip friction, hard stops, saturation, braking."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kapvik_description import RobotDescription
from kapvik_dynamics.dynamics import ArmDynamics
from kapvik_dynamics.plant import ArmPlant

RAISED = np.array([0.3, -0.3, 0.8, -0.2])   # rad: upper arm and forearm up, off every stop


@pytest.fixture(scope='module')
def dynamics(robot: RobotDescription) -> ArmDynamics:
    return ArmDynamics(robot)


def total_energy(dynamics: ArmDynamics, plant: ArmPlant) -> float:
    return dynamics.kinetic_energy(plant.positions, plant.velocities) \
        + dynamics.potential_energy(plant.positions)


def test_energy_is_conserved_without_friction_and_torque(robot: RobotDescription) -> None:
    """RK4 at the default 1 ms step: 10 s of free fall and swing, every joint moving."""
    frictionless = ArmDynamics(robot, friction_scale=0.0)
    plant = ArmPlant(robot, frictionless, initial_positions=RAISED,
                     initial_velocities=[0.05, 0.02, -0.03, -0.04])
    assert plant.step == 1e-3
    start = total_energy(frictionless, plant)
    largest_kinetic, drift = 0.0, 0.0
    for _ in range(100):
        report = plant.advance(0.1)
        assert not report.at_limit.any()
        drift = max(drift, abs(total_energy(frictionless, plant) - start))
        largest_kinetic = max(largest_kinetic,
                              frictionless.kinetic_energy(plant.positions, plant.velocities))
    assert plant.time == pytest.approx(10.0)
    assert largest_kinetic > 0.5 * abs(start)   # most of the energy changed form
    assert drift <= 1e-6 * abs(start)
    assert np.max(np.abs(plant.positions - RAISED)) > 0.5   # it really moved


@pytest.mark.parametrize('name', ['stowage', 'navigation', 'sample_retrieval',
                                  'sample_transfer'])
def test_gravity_torque_holds_every_named_configuration(
        robot: RobotDescription, dynamics: ArmDynamics, name: str) -> None:
    start = np.array(robot.configuration(name).positions)
    plant = ArmPlant(robot, dynamics, initial_positions=start)
    plant.set_command(dynamics.gravity_torque(start))
    plant.advance(60.0)
    assert plant.time == pytest.approx(60.0)
    np.testing.assert_array_equal(plant.positions, start)
    np.testing.assert_array_equal(plant.velocities, 0.0)
    # without friction nothing but G itself can hold the arm: it balances to rounding
    frictionless = ArmDynamics(robot, friction_scale=0.0)
    plant = ArmPlant(robot, frictionless, initial_positions=start)
    plant.set_command(frictionless.gravity_torque(start))
    plant.advance(60.0)
    np.testing.assert_allclose(plant.positions, start, rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(plant.velocities, 0.0, atol=1e-12)


@pytest.mark.parametrize('name, falling', [
    ('stowage', []),               # J2 is pushed into its 90 deg stop, J3: |G| 2.32 < 2.65
    ('navigation', [1, 2]),        # J2: -G 4.90 > +1.26, J3: -G 1.59 > +0.795
    ('sample_retrieval', [1]),     # J2: -G -5.81 < -4.20; J3: -G -0.89 > -2.65 holds
    ('sample_transfer', []),       # J2: -G -3.29 > -4.20, J3: -G -1.15 > -2.65: both hold
])
def test_zero_torque_falls_only_where_friction_cannot_hold(
        robot: RobotDescription, dynamics: ArmDynamics, name: str, falling: list[int]) -> None:
    start = np.array(robot.configuration(name).positions)
    # the prediction from the numbers: with tau = 0 the drive is -G; a joint holds while
    # G Tc- <= -G <= G Tc+, or while -G pushes it into the stop it rests against
    drive = -dynamics.gravity_torque(start)
    into_stop = ((start >= robot.upper_limits) & (drive > 0.0)) \
        | ((start <= robot.lower_limits) & (drive < 0.0))
    holds = ((robot.friction_negative <= drive) & (drive <= robot.friction_positive)) | into_stop
    assert sorted(np.flatnonzero(~holds).tolist()) == falling
    plant = ArmPlant(robot, dynamics, initial_positions=start)
    plant.advance(1.0)
    moved = plant.positions != start
    assert sorted(np.flatnonzero(moved).tolist()) == falling
    # each falling joint goes the way gravity pulls it
    for joint in falling:
        assert np.sign(plant.positions[joint] - start[joint]) == np.sign(drive[joint])


def test_resting_joint_breaks_away_exactly_at_its_friction_level(
        robot: RobotDescription, dynamics: ArmDynamics) -> None:
    start = np.array(robot.configuration('sample_transfer').positions)
    gravity = dynamics.gravity_torque(start)
    for joint in range(robot.dof):
        for level, sign in ((robot.friction_positive[joint], 1.0),
                            (robot.friction_negative[joint], -1.0)):
            below = ArmPlant(robot, dynamics, initial_positions=start)
            torque = gravity.copy()
            torque[joint] += 0.999 * level
            below.set_command(torque)
            below.advance(2.0)
            np.testing.assert_array_equal(below.positions, start)   # no drift at all
            np.testing.assert_array_equal(below.velocities, 0.0)
            above = ArmPlant(robot, dynamics, initial_positions=start)
            torque[joint] = gravity[joint] + 1.01 * level
            above.set_command(torque)
            above.advance(0.2)
            assert np.sign(above.velocities[joint]) == sign
            others = np.arange(robot.dof) != joint
            np.testing.assert_array_equal(above.velocities[others], 0.0)


def test_sliding_joint_decelerates_by_friction_stops_and_stays(
        robot: RobotDescription, dynamics: ArmDynamics) -> None:
    """The azimuth, spun at 0.05 rad/s with the rest held at gravity: qdd = -G Tc+ / M_11,
    then it stops within one step of v0 M_11 / (G Tc+) and never moves again (no chatter)."""
    start = np.array(robot.configuration('sample_transfer').positions)
    plant = ArmPlant(robot, dynamics, initial_positions=start,
                     initial_velocities=[0.05, 0.0, 0.0, 0.0])
    plant.set_command(dynamics.gravity_torque(start))
    inertia = dynamics.mass_matrix(start)[0, 0]
    deceleration = robot.friction_positive[0] / inertia
    plant.advance(1.0)
    assert plant.velocities[0] == pytest.approx(0.05 - deceleration, rel=1e-9)
    stop_time = 0.05 / deceleration
    velocities = []
    while plant.time < stop_time + 1.0:
        plant.advance(plant.step)
        velocities.append(plant.velocities[0])
    stopped_at = plant.step * (1 + np.flatnonzero(np.array(velocities) == 0.0)[0]) + 1.0
    assert abs(stopped_at - stop_time) <= 1.5 * plant.step
    assert np.all(np.array(velocities) >= 0.0)   # it never reversed
    assert np.all(np.array(velocities)[-500:] == 0.0)
    resting = plant.positions
    plant.advance(5.0)
    np.testing.assert_array_equal(plant.positions, resting)
    expected_angle = start[0] + 0.5 * 0.05 * stop_time
    assert plant.positions[0] == pytest.approx(expected_angle, abs=1e-6)
    np.testing.assert_array_equal(plant.positions[1:], start[1:])


def test_hard_stop_clamps_reports_and_releases(robot: RobotDescription,
                                               dynamics: ArmDynamics) -> None:
    start = np.array(robot.configuration('navigation').positions)
    plant = ArmPlant(robot, dynamics, initial_positions=start)
    torque = dynamics.gravity_torque(start)
    torque[3] = 20.0    # drive the wrist into its +5 deg stop
    plant.set_command(torque)
    report = plant.advance(5.0)
    assert report.at_limit.tolist() == [False, False, False, True]
    assert plant.positions[3] == robot.upper_limits[3]
    assert plant.velocities[3] == 0.0
    plant.advance(2.0)   # still pushed into the stop: held there
    assert plant.positions[3] == robot.upper_limits[3] and plant.velocities[3] == 0.0
    torque[3] = -20.0    # pull away: it leaves the stop
    plant.set_command(torque)
    report = plant.advance(1.0)
    assert report.at_limit[3]   # it was at the stop during this advance
    assert plant.positions[3] < robot.upper_limits[3] and plant.velocities[3] < 0.0
    assert not plant.advance(0.1).at_limit[3]


def test_saturation_is_reported_never_silent(robot: RobotDescription,
                                             dynamics: ArmDynamics) -> None:
    plant = ArmPlant(robot, dynamics)
    command = np.array([100.0, -10.0, -50.0, 58.0])
    saturated = plant.set_command(command)
    assert saturated.tolist() == [True, False, True, False]
    np.testing.assert_allclose(plant.applied_torque,
                               [robot.torque_limits[0], -10.0, -robot.torque_limits[2], 58.0])
    assert plant.saturation_count == 1
    assert plant.advance(0.01).saturated.tolist() == [True, False, True, False]
    assert not plant.set_command(np.zeros(4)).any()
    assert plant.saturation_count == 1
    assert not plant.advance(0.01).saturated.any()


def test_brake_holds_until_the_next_command(robot: RobotDescription,
                                            dynamics: ArmDynamics) -> None:
    start = np.array(robot.configuration('navigation').positions)
    plant = ArmPlant(robot, dynamics, initial_positions=start,
                     initial_velocities=[0.0, 0.05, -0.05, 0.0])
    plant.advance(0.5)
    held = plant.positions
    plant.brake()   # zero torque would let J2 and J3 fall; the brake holds them
    assert plant.braked
    plant.advance(10.0)
    np.testing.assert_array_equal(plant.positions, held)
    np.testing.assert_array_equal(plant.velocities, 0.0)
    np.testing.assert_array_equal(plant.applied_torque, 0.0)
    plant.set_command(np.zeros(4))
    assert not plant.braked
    plant.advance(1.0)
    assert np.any(plant.positions != held)


def test_time_advances_by_whole_steps(robot: RobotDescription, dynamics: ArmDynamics) -> None:
    plant = ArmPlant(robot, dynamics, step=0.002)
    plant.advance(0.003)
    assert plant.time == pytest.approx(0.002)
    plant.advance(0.003)
    assert plant.time == pytest.approx(0.006)
    for _ in range(1000):
        plant.advance(0.01)
    assert plant.time == pytest.approx(10.006)
    assert ArmPlant(robot, dynamics).step == pytest.approx(1.0 / robot.plant_rate)


def test_default_start_is_stowage_at_rest(robot: RobotDescription) -> None:
    plant = ArmPlant(robot)
    np.testing.assert_array_equal(plant.positions, robot.configuration('stowage').positions)
    np.testing.assert_array_equal(plant.velocities, 0.0)
    assert plant.time == 0.0 and plant.saturation_count == 0
    plant.positions[0] = 1.0   # copies: the state cannot be changed from outside
    assert plant.positions[0] == 0.0


def test_plant_follows_the_perturbed_model(robot: RobotDescription,
                                           dynamics: ArmDynamics) -> None:
    """The plant integrates the model it is given: one command, a 10 % heavier arm, another
    motion (the controller's nominal model against a perturbed plant)."""
    heavy = ArmDynamics(robot, mass_scale=1.1)
    start = np.array(robot.configuration('navigation').positions)
    nominal_plant = ArmPlant(robot, dynamics, initial_positions=start,
                             initial_velocities=[0.0, 0.01, 0.0, 0.0])
    heavy_plant = ArmPlant(robot, heavy, initial_positions=start,
                           initial_velocities=[0.0, 0.01, 0.0, 0.0])
    for plant in (nominal_plant, heavy_plant):
        plant.set_command(dynamics.gravity_torque(start))
        plant.advance(0.2)
    assert not np.array_equal(nominal_plant.positions, heavy_plant.positions)


@pytest.mark.parametrize('torque', [[0.0, 0.0, math.nan, 0.0], [0.0, math.inf, 0.0, 0.0],
                                    [0.0, 0.0, 0.0]])
def test_bad_commands_raise(robot: RobotDescription, dynamics: ArmDynamics,
                            torque: list[float]) -> None:
    plant = ArmPlant(robot, dynamics)
    with pytest.raises(ValueError, match='torque'):
        plant.set_command(torque)
    assert plant.saturation_count == 0


def test_bad_construction_and_durations_raise(robot: RobotDescription,
                                              dynamics: ArmDynamics) -> None:
    with pytest.raises(ValueError, match='outside the joint limits'):
        ArmPlant(robot, dynamics, initial_positions=[0.0, 2.0, 0.0, 0.0])
    with pytest.raises(ValueError, match='initial_velocities'):
        ArmPlant(robot, dynamics, initial_velocities=[0.0, math.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match='step'):
        ArmPlant(robot, dynamics, step=0.0)
    plant = ArmPlant(robot, dynamics)
    for duration in (-0.1, math.nan, math.inf):
        with pytest.raises(ValueError, match='duration'):
            plant.advance(duration)


def test_numpy_and_pinocchio_plants_agree(robot: RobotDescription) -> None:
    """Same state, same command, J1 and J4 held by friction: the reduced solve (numpy) and
    the locked-armature ABA (Pinocchio) integrate the same trajectory."""
    start = np.array(robot.configuration('sample_transfer').positions)
    plants = []
    for backend in ('numpy', 'pinocchio'):
        dynamics = ArmDynamics(robot, backend=backend)
        plant = ArmPlant(robot, dynamics, initial_positions=start,
                         initial_velocities=[0.0, 0.03, -0.04, 0.0])
        plant.set_command(dynamics.gravity_torque(start) + [0.5, 2.0, -1.0, -0.5])
        plant.advance(0.2)
        plants.append(plant)
    numpy_plant, pinocchio_plant = plants
    np.testing.assert_array_equal(numpy_plant.positions[[0, 3]], start[[0, 3]])
    np.testing.assert_allclose(numpy_plant.positions, pinocchio_plant.positions, rtol=0,
                               atol=1e-13)
    np.testing.assert_allclose(numpy_plant.velocities, pinocchio_plant.velocities, rtol=0,
                               atol=1e-13)
    assert np.all(numpy_plant.velocities[1:3] != 0.0)
