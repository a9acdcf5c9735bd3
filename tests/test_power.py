"""Motor power, work and current; the energy balance of the simulated arm."""

from __future__ import annotations

import numpy as np
import pytest

from kapvik_description import RobotDescription
from kapvik_dynamics.dynamics import ArmDynamics
from kapvik_dynamics.plant import ArmPlant
from kapvik_dynamics.power import EnergyMeter, mechanical_power, motor_current

CONTROL_PERIOD = 0.01   # s


def test_power_and_current_per_joint(robot: RobotDescription) -> None:
    tau = np.array([10.0, -20.0, 5.0, 0.0])
    qd = np.array([0.1, 0.05, -0.2, 0.3])
    np.testing.assert_allclose(mechanical_power(tau, qd), [1.0, -1.0, -1.0, 0.0])
    current = motor_current(tau, robot.gear_ratios, robot.motor.torque_constant)
    np.testing.assert_allclose(current, np.abs(tau) / (robot.gear_ratios * 8.67e-3 / 0.84))
    # the rated torque at the joint, tau_m G, draws the rated current
    np.testing.assert_allclose(
        motor_current(robot.torque_limits, robot.gear_ratios, robot.motor.torque_constant),
        np.full(4, 0.84))


def test_bad_input_is_refused(robot: RobotDescription) -> None:
    with pytest.raises(ValueError, match='velocity must have shape'):
        mechanical_power([1.0, 2.0], [1.0])
    with pytest.raises(ValueError, match='torque must be finite'):
        motor_current([np.nan, 0.0, 0.0, 0.0], robot.gear_ratios, 0.01)
    with pytest.raises(ValueError, match='torque_constant'):
        motor_current(np.zeros(4), robot.gear_ratios, 0.0)
    with pytest.raises(ValueError, match='end_positions'):
        EnergyMeter(robot).add_period(np.zeros(4), np.zeros(4), np.zeros(3), np.zeros(4))


def test_meter_separates_positive_from_net_work(robot: RobotDescription) -> None:
    meter = EnergyMeter(robot)
    tau = np.array([10.0, 10.0, 0.0, 0.0])
    meter.add_period(tau, np.zeros(4), [0.1, -0.1, 0.0, 0.0], np.zeros(4))   # +1 J, -1 J
    sample = meter.add_period(tau, [0.1, -0.1, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0],
                              [0.5, 0.0, 0.0, 0.0])                          # -1 J, +1 J
    np.testing.assert_allclose(sample.net_work, [0.0, 0.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(sample.positive_work, [1.0, 1.0, 0.0, 0.0])
    np.testing.assert_allclose(meter.peak_power, [5.0, 0.0, 0.0, 0.0])



def test_rows_of_periods_add_up_as_one_period_after_another(robot: RobotDescription) -> None:
    rng = np.random.default_rng(3)
    torques = rng.normal(0.0, 5.0, (40, 4))
    positions = np.cumsum(rng.normal(0.0, 0.01, (41, 4)), axis=0)   # back and forth
    velocities = rng.normal(0.0, 0.1, (41, 4))
    one_by_one, rows = EnergyMeter(robot), EnergyMeter(robot)
    for index, tau in enumerate(torques):
        one_by_one.add_period(tau, positions[index], positions[index + 1],
                              velocities[index + 1])
    rows.add_periods(torques[:25], positions[:25], positions[1:26], velocities[1:26])
    rows.add_periods(torques[25:], positions[25:-1], positions[26:], velocities[26:])
    rows.add_periods(np.zeros((0, 4)), np.zeros((0, 4)), np.zeros((0, 4)), np.zeros((0, 4)))
    assert np.all(rows.positive_work > rows.net_work)     # some periods brake
    for name in ('positive_work', 'net_work', 'peak_power', 'peak_current'):
        np.testing.assert_allclose(getattr(rows, name), getattr(one_by_one, name),
                                   rtol=1e-12, atol=1e-15, err_msg=name)
    np.testing.assert_allclose(motor_current(torques, robot.gear_ratios,
                                             robot.motor.torque_constant)[7],
                               motor_current(torques[7], robot.gear_ratios,
                                             robot.motor.torque_constant))
    with pytest.raises(ValueError, match=r'torques must have shape \(4, 4\)'):
        rows.add_periods(np.zeros(4), np.zeros(4), np.zeros(4), np.zeros(4))
    with pytest.raises(ValueError, match='end_positions must have shape'):
        rows.add_periods(torques, positions[:-1], positions, velocities[1:])

def energy(dynamics: ArmDynamics, plant: ArmPlant) -> float:
    q, qd = plant.positions, plant.velocities
    return dynamics.kinetic_energy(q, qd) + dynamics.potential_energy(q)


def test_energy_balance_of_held_torques_sliding_joints(robot: RobotDescription) -> None:
    """Net work of the applied torques = change of kinetic + potential energy + friction
    losses, to the integrator's tolerance (every joint sliding one way: no events)."""
    dynamics = ArmDynamics(robot)
    start = np.array(robot.configuration('sample_transfer').positions)
    plant = ArmPlant(robot, dynamics, initial_positions=start)
    # gravity held plus a drive beyond friction: each joint accelerates one way
    drive = np.array([8.0, -8.0, 8.0, -8.0])
    meter = EnergyMeter(robot)
    friction_loss = 0.0
    energy_start = energy(dynamics, plant)
    for _ in range(300):   # 3 s
        tau = dynamics.gravity_torque(plant.positions) + drive
        plant.set_command(tau)
        q_start = plant.positions
        travelled = np.zeros(robot.dof)
        for _ in range(10):
            before = plant.positions
            plant.advance(plant.step)
            step = plant.positions - before
            friction_loss += float(dynamics.friction_torque(step) @ step)
            travelled += step
        meter.add_period(plant.applied_torque, q_start, plant.positions, plant.velocities)
    assert np.all(np.sign(plant.velocities) == np.sign(drive))
    change = energy(dynamics, plant) - energy_start
    net_work = float(meter.net_work.sum())
    assert friction_loss > 0.1 * net_work > 0.0   # friction matters in this motion
    assert net_work == pytest.approx(change + friction_loss, rel=1e-9)
    # one way only: no negative work anywhere, positive work equals net work
    np.testing.assert_allclose(meter.positive_work, meter.net_work, rtol=1e-12)


def test_energy_balance_with_reversals_and_sticking(robot: RobotDescription) -> None:
    """A command that reverses the joints: the balance holds up to the energy of the steps
    in which a joint passes through rest (the plant stops it at the step's end)."""
    dynamics = ArmDynamics(robot)
    plant = ArmPlant(robot, dynamics,
                     initial_positions=robot.configuration('sample_retrieval').positions)
    meter = EnergyMeter(robot)
    friction_loss = 0.0
    energy_start = energy(dynamics, plant)
    amplitude = np.array([12.0, 12.0, 8.0, 8.0])
    for period in range(350):   # 3.5 s, a reversal or two per joint, no joint at a stop
        time = period * CONTROL_PERIOD
        tau = dynamics.gravity_torque(plant.positions) \
            + amplitude * np.cos(2.0 * np.pi * time / 2.0 + np.arange(4))
        plant.set_command(tau)
        q_start = plant.positions
        for _ in range(10):
            before = plant.positions
            # a hard stop (velocity zeroed: an inelastic impact) would lose energy for real
            assert not plant.advance(plant.step).at_limit.any()
            step = plant.positions - before
            friction_loss += float(dynamics.friction_torque(step) @ step)
        meter.add_period(plant.applied_torque, q_start, plant.positions, plant.velocities)
    change = energy(dynamics, plant) - energy_start
    net_work = float(meter.net_work.sum())
    assert float(meter.positive_work.sum()) > net_work + 0.1
    # each stop costs at most friction x a step's travel, ~4 N m x 1e-7 rad, and the
    # kinetic energy left in one step, ~100 kg m^2 x (1e-3 rad/s)^2
    assert net_work == pytest.approx(change + friction_loss, abs=1e-4)
