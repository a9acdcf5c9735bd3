"""Computed-torque law: the tick itself, and the closed loop on the plant with the encoder."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from kapvik_controller.control_law import ComputedTorqueController, ControlOutput
from kapvik_controller.estimator import JointMode, JointStateEstimator
from kapvik_controller.reference import InterpolatedTrajectory, Reference, hold
from kapvik_dynamics.dynamics import ArmDynamics
from kapvik_dynamics.plant import ArmPlant
from kapvik_encoder_sim.encoder_model import EncoderModel
from kapvik_planner.trajectory import LspbTrajectory, knot_points

LEAD = 1.0      # s the arm holds before the trajectory starts (the planner's reaction time)
TAIL = 3.0      # s after the trajectory's end
SETTLE = 1.0    # s: the acceptance counts errors after the first second


def make_controller(robot, *, mass_scale=1.0, **options):
    estimator = JointStateEstimator(robot.dof, 1.0 / robot.control.rate,
                                    robot.encoder_noise_stddev)
    return ComputedTorqueController(robot, ArmDynamics(robot, mass_scale=mass_scale),
                                    kp=robot.control.kp, kv=robot.control.kv,
                                    estimator=estimator, **options)


def scenario_trajectory(robot, name):
    """The scenario's LSPB via-point trajectory as the planner publishes it (its knots,
    positions and velocities), starting after LEAD."""
    route = robot.scenario(name)
    lspb = LspbTrajectory(np.array(route.via_points), np.array(route.segment_times),
                          robot.max_accelerations * route.acceleration_scale)
    times_ns, q, qd = knot_points(lspb)
    return InterpolatedTrajectory(LEAD, times_ns / 1e9, q, qd), np.array(route.via_points[0])


def closed_loop(robot, name, *, seed=1, mass_scale=1.0, friction_scale=1.0, smooth=True):
    """Plant at 1 kHz (perturbed), encoder, controller at 100 Hz: true errors per tick.
    smooth: the plant's smooth step of one control period, as the plant node runs it (an
    event-free tick one RK4 step; events at 1 kHz; tests/test_plant.py holds it to the
    steps of 1 ms); False: every step of 1 ms."""
    trajectory, start = scenario_trajectory(robot, name)
    plant = ArmPlant(robot, ArmDynamics(robot, mass_scale=mass_scale,
                                        friction_scale=friction_scale),
                     initial_positions=start,
                     smooth_step=1.0 / robot.control.rate if smooth else None)
    encoder = EncoderModel(robot.encoder_noise_stddev, seed=seed)
    controller = make_controller(robot)
    dt = 1.0 / robot.control.rate
    ticks = int(round((trajectory.end_time + TAIL) / dt)) + 1
    errors = np.empty((ticks, robot.dof))
    torques = np.empty((ticks, robot.dof))
    for tick in range(ticks):
        time = tick * dt
        truth = plant.positions
        reference = trajectory.sample(time)
        output = controller.step(encoder.measure(truth), reference if time >= LEAD else None)
        errors[tick] = reference.positions - truth
        torques[tick] = output.torque
        plant.set_command(output.torque)
        plant.advance(dt)
    return np.degrees(errors), torques, controller, plant


@pytest.mark.parametrize('mass_scale, friction_scale', [
    (1.0, 1.0), (1.1, 1.1), (0.9, 0.9), (1.1, 0.9), (0.9, 1.1)])
def test_closed_loop_tracks_within_the_acceptance_also_perturbed(robot, mass_scale,
                                                                 friction_scale):
    errors, torques, controller, plant = closed_loop(
        robot, 'sample_retrieval_to_sample_transfer', seed=2, mass_scale=mass_scale,
        friction_scale=friction_scale)
    settled = errors[int(SETTLE * robot.control.rate):]
    assert np.abs(settled).max(axis=0) == pytest.approx(np.zeros(4), abs=0.075)   # 3 sigma
    assert np.sqrt((settled ** 2).mean(axis=0)).max() <= 0.0125                 # sigma / 2
    assert np.abs(errors[-1]).max() < 0.01                                      # at the goal
    assert np.all(np.abs(torques) <= robot.torque_limits)
    assert controller.saturation_count == 0
    assert plant.positions == pytest.approx(
        np.array(robot.configuration('sample_transfer').positions), abs=math.radians(0.01))


def test_closed_loop_scenario_5a_nominal(robot):
    """On the plant's steps of 1 ms throughout: the joints held by friction break away (or
    not) at the resolution of the plant's own step."""
    errors, _, _, _ = closed_loop(robot, 'stowage_to_navigation', seed=3, smooth=False)
    settled = errors[int(SETTLE * robot.control.rate):]
    assert np.abs(settled).max() < 0.075
    assert np.sqrt((settled ** 2).mean(axis=0)).max() <= 0.0125
    assert np.abs(errors[-1]).max() < 0.01
    # the joints the scenario does not move are held still by friction: no error at all
    assert np.abs(errors[:, [0, 3]]).max() < 1e-9


def test_without_the_estimator_noise_would_swamp_the_torque(robot):
    """The reason for the filter: velocity from a finite difference of the readings."""
    encoder = EncoderModel(robot.encoder_noise_stddev, seed=4)
    q = np.array(robot.configuration('navigation').positions)
    readings = np.array([encoder.measure(q) for _ in range(500)])
    finite_difference = np.diff(readings, axis=0) * robot.control.rate
    controller = make_controller(robot)
    velocities = [controller.step(reading, hold(q)).qd_hat for reading in readings]
    assert np.degrees(finite_difference.std()) > 3.0            # deg/s, the brief's ~6 deg/s
    assert np.degrees(np.std(velocities[100:])) < 0.01


def test_holding_at_the_reference_is_gravity_compensation(robot):
    q = np.array(robot.configuration('navigation').positions)
    controller = make_controller(robot)
    output = controller.step(q, hold(q))
    assert output.torque == pytest.approx(ArmDynamics(robot).gravity_torque(q), abs=1e-12)
    assert np.all(output.position_error == 0.0) and np.all(output.qd_hat == 0.0)
    assert list(output.modes) == [JointMode.STUCK] * 4
    assert not output.saturated.any() and not output.stale


def test_moving_reference_gets_the_inverse_dynamics_and_smoothed_friction(robot):
    dynamics = ArmDynamics(robot)
    q = np.array(robot.configuration('sample_transfer').positions)
    velocity = np.array([1e-5, -1e-5, 0.05, -0.05])     # two joints inside the smoothing
    acceleration = np.array([1e-3, -1e-3, 0.0, 0.0])
    controller = make_controller(robot, disturbance_compensation=False)
    controller.reset(q)
    controller.estimator.reset(q, velocity)             # a perfect estimate, moving
    controller._modes = [int(JointMode.MOVING)] * 4
    dt = 1.0 / robot.control.rate
    output = controller.step(q + velocity * dt, Reference(q, velocity, acceleration,
                                                          tracking=True))
    assert output.q_hat == pytest.approx(q + velocity * dt, abs=1e-15)   # no innovation
    assert not output.saturated.any()
    # the estimate moved one period; the law acts on the estimate it reports
    expected = dynamics.inverse_dynamics(output.q_hat, output.qd_hat, output.tau_prime,
                                         friction_velocity=np.zeros(4)) \
        + dynamics.friction_torque(velocity, smoothing_velocity=3e-5)
    assert output.torque == pytest.approx(expected, rel=1e-12, abs=1e-12)
    friction = output.torque - dynamics.inverse_dynamics(
        output.q_hat, output.qd_hat, output.tau_prime, friction_velocity=np.zeros(4))
    assert 0.0 < friction[0] < robot.friction_positive[0]         # blended near zero speed
    assert friction[2] == pytest.approx(robot.friction_positive[2], rel=1e-6)
    assert friction[3] == pytest.approx(robot.friction_negative[3], rel=1e-6)


def test_friction_compensation_switch(robot):
    q = np.array(robot.configuration('stowage').positions)
    reference = Reference(q, np.full(4, 1e-3), np.zeros(4), tracking=True)
    on, off = make_controller(robot), make_controller(robot, friction_compensation=False)
    difference = on.step(q, reference).torque - off.step(q, reference).torque
    assert difference == pytest.approx(robot.friction_positive, rel=1e-6)


def test_saturation_is_clipped_reported_and_counted(robot):
    q = np.array(robot.configuration('stowage').positions)
    controller = make_controller(robot)
    far = hold(q + np.array([0.0, 0.5, -0.5, 0.0]))   # 29 deg off: Kp e M >> tau_m G
    output = controller.step(q, far)
    assert list(output.saturated) == [False, True, True, False]
    assert np.abs(output.torque[1:3]) == pytest.approx(robot.torque_limits[1:3])
    assert controller.saturation_count == 1


def test_outputs_are_whole_frozen_and_keep_their_values(robot):
    """Each tick's output is a complete, read-only ControlOutput that the ticks after it
    do not change (outputs share arrays, the estimator reuses its buffers)."""
    q = np.array(robot.configuration('stowage').positions)
    controller = make_controller(robot)
    references = [hold(q + np.array([0.0, 0.5, -0.5, 0.0])),
                  hold(q + np.array([0.5, 0.0, 0.0, 0.5])), hold(q)]
    outputs = [controller.step(q, references[0]), controller.step(q, references[1]),
               controller.step(None, references[2])]
    names = [field.name for field in dataclasses.fields(ControlOutput)]
    arrays = [name for name in names if isinstance(getattr(outputs[0], name), np.ndarray)]
    kept = [{name: getattr(output, name).copy() for name in arrays} for output in outputs]
    for _ in range(50):
        controller.step(q + 1e-4, None)
    kp, kv = robot.control.kp, robot.control.kv
    for output, values, reference in zip(outputs, kept, references, strict=True):
        assert sorted(vars(output)) == sorted(names)
        # each vector sits under its own name: the errors and the servo law (report eq. 21)
        # from the estimate and the reference the output holds
        assert output.reference is reference
        np.testing.assert_allclose(output.position_error, reference.positions - output.q_hat,
                                   rtol=0.0, atol=1e-15)
        np.testing.assert_allclose(output.velocity_error, reference.velocities - output.qd_hat,
                                   rtol=0.0, atol=1e-15)
        np.testing.assert_allclose(output.tau_prime, reference.accelerations
                                   + kv * output.velocity_error + kp * output.position_error,
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(
            np.abs(output.torque[output.saturated]), robot.torque_limits[output.saturated])
        with pytest.raises(dataclasses.FrozenInstanceError):
            output.stale = False  # type: ignore[misc]
        for name in arrays:
            assert getattr(output, name).tobytes() == values[name].tobytes(), name
            with pytest.raises(ValueError):
                getattr(output, name)[0] = 0
    assert [output.saturated.tolist() for output in outputs] == [
        [False, True, True, False], [True, False, False, True], [False] * 4]
    assert [output.stale for output in outputs] == [False, False, True]
    # the first tick starts the estimator from its reading, at rest
    assert outputs[0].q_hat.tolist() == q.tolist() and outputs[0].qd_hat.tolist() == [0.0] * 4


def test_lost_reading_gives_a_stale_prediction_and_bad_readings_raise(robot):
    q = np.array(robot.configuration('stowage').positions)
    controller = make_controller(robot)
    with pytest.raises(ValueError, match='no reading yet'):
        controller.step(None, None)
    controller.step(q, None)
    output = controller.step(None, None)
    assert output.stale and np.all(np.isfinite(output.torque))
    assert not controller.step(q, None).stale
    for bad in ([0.0, math.nan, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, math.inf, 0.0, 0.0]):
        with pytest.raises(ValueError, match='reading'):
            controller.step(bad, None)
    with pytest.raises(ValueError, match='reference'):
        controller.step(q, hold([0.0, 0.0]))


def test_hold_without_reference_stays_where_the_arm_rests(robot):
    q = np.array(robot.configuration('navigation').positions)
    encoder = EncoderModel(robot.encoder_noise_stddev, seed=5)
    controller = make_controller(robot)
    for _ in range(200):
        output = controller.step(encoder.measure(q), None)
    assert output.reference.tracking is False
    # the hold point is the average of the readings, not the first noisy one
    assert np.abs(controller.hold_target - q).max() < 0.25 * robot.encoder_noise_stddev
    assert output.torque == pytest.approx(ArmDynamics(robot).gravity_torque(q), abs=0.5)


@pytest.mark.parametrize('arguments, message', [
    ({'kp': -1.0}, 'kp'), ({'kv': math.nan}, 'kv'), ({'kp': [1.0, 2.0]}, 'kp'),
    ({'friction_smoothing_velocity': 0.0}, 'friction_smoothing_velocity'),
    ({'hold_friction_fraction': 1.5}, 'hold_friction_fraction'),
    ({'hold_deadband': -1.0}, 'hold_deadband'),
])
def test_bad_settings_are_refused_by_name(robot, arguments, message):
    settings = {'kp': 100.0, 'kv': 20.0, **arguments}
    estimator = JointStateEstimator(robot.dof, 0.01, robot.encoder_noise_stddev)
    with pytest.raises(ValueError, match=message):
        ComputedTorqueController(robot, ArmDynamics(robot), estimator=estimator, **settings)


# -- the reference -------------------------------------------------------------------------

def small_trajectory(start_time=2.0, fields=('velocities', 'accelerations')):
    times = np.array([0.0, 0.01, 0.02, 0.03])
    positions = np.array([[0.0, 1.0], [0.1, 1.1], [0.3, 1.2], [0.6, 1.2]])
    optional = {'velocities': np.array([[0.0, 0.0], [20.0, 10.0], [25.0, 5.0], [0.0, 0.0]]),
                'accelerations': np.array([[2e3, 1e3], [1e3, -5e2], [-2e3, -5e2], [0.0, 0.0]])}
    return InterpolatedTrajectory(start_time, times, positions,
                                  *(optional[field] for field in fields))


def test_reference_is_exact_at_points_interpolated_between_and_at_rest_outside():
    trajectory = small_trajectory()
    assert trajectory.interpolation == 'quintic'
    sample = trajectory.sample(2.02)
    assert sample.positions == pytest.approx([0.3, 1.2], abs=1e-15) and sample.tracking
    assert sample.velocities == pytest.approx([25.0, 5.0], abs=1e-12)
    assert sample.accelerations == pytest.approx([-2e3, -5e2], abs=1e-9)
    # a ulp-level tick just after the point moves on from it at the point's velocity
    assert trajectory.sample(2.0 + 0.02 + 1e-12).positions == pytest.approx(
        [0.3 + 25e-12, 1.2 + 5e-12], abs=1e-14)
    linear = small_trajectory(fields=())
    assert linear.interpolation == 'linear'
    middle = linear.sample(2.015)
    assert middle.positions == pytest.approx([0.2, 1.15])
    assert middle.velocities == pytest.approx([20.0, 10.0])
    assert np.all(middle.accelerations == 0.0)
    trajectory = linear
    before, after = trajectory.sample(1.0), trajectory.sample(5.0)
    assert before.positions.tolist() == [0.0, 1.0] and not before.tracking
    assert after.positions.tolist() == [0.6, 1.2] and not after.tracking
    for rest in (before, after):
        assert np.all(rest.velocities == 0.0) and np.all(rest.accelerations == 0.0)
    # going back in time (a new tick source) still finds the right segment
    assert trajectory.sample(2.005).positions == pytest.approx([0.05, 1.05])
    assert trajectory.end_time == pytest.approx(2.03) and trajectory.goal.tolist() == [0.6, 1.2]


def test_reference_arrays_are_read_only():
    sample = small_trajectory().sample(2.01)
    with pytest.raises(ValueError):
        sample.positions[0] = 1.0
    with pytest.raises(ValueError):
        hold([0.1, 0.2]).velocities[0] = 1.0


@pytest.mark.parametrize('change, message', [
    (lambda a: a.update(times=[0.0, 0.02, 0.01, 0.03]), 'increase'),
    (lambda a: a.update(times=[-0.01, 0.0, 0.01, 0.02]), '>= 0'),
    (lambda a: a.update(positions=np.zeros((3, 2))), 'positions'),
    (lambda a: a.update(velocities=np.full((4, 2), math.nan)), 'velocities'),
    (lambda a: a.update(accelerations=np.zeros((4, 3))), 'disagree on the joint count'),
    (lambda a: a.update(velocities=None), 'accelerations need velocities'),
    (lambda a: a.update(start=math.inf), 'start time'),
    (lambda a: a.update(times=[]), 'at least one point'),
])
def test_reference_refuses_malformed_trajectories(change, message):
    arguments = {'start': 0.0, 'times': [0.0, 0.01, 0.02, 0.03],
                 'positions': np.zeros((4, 2)), 'velocities': np.zeros((4, 2)),
                 'accelerations': np.zeros((4, 2))}
    change(arguments)
    with pytest.raises(ValueError, match=message):
        InterpolatedTrajectory(arguments['start'], arguments['times'],
                               arguments['positions'], arguments['velocities'],
                               arguments['accelerations'])


def test_hold_is_at_rest_and_refuses_non_finite_positions():
    reference = hold([0.1, -0.2, 0.3, 0.0])
    assert not reference.tracking and np.all(reference.velocities == 0.0)
    with pytest.raises(ValueError, match='hold'):
        hold([0.1, math.nan])
