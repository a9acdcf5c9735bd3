"""The simulated arm: energy, holding, stick-slip friction, hard stops, saturation, braking."""

from __future__ import annotations

from collections.abc import Callable
import math

import numpy as np
import pytest

from kapvik_description import RobotDescription
from kapvik_dynamics.dynamics import ArmDynamics
from kapvik_dynamics.plant import ArmPlant, PlantStepReport

RAISED = np.array([0.3, -0.3, 0.8, -0.2])   # rad: upper arm and forearm up, off every stop


@pytest.fixture(scope='module')
def dynamics(robot: RobotDescription) -> ArmDynamics:
    return ArmDynamics(robot)


def total_energy(dynamics: ArmDynamics, plant: ArmPlant) -> float:
    return dynamics.kinetic_energy(plant.positions, plant.velocities) \
        + dynamics.potential_energy(plant.positions)


@pytest.mark.parametrize('smooth_step', [None, 0.01])
def test_energy_is_conserved_without_friction_and_torque(robot: RobotDescription,
                                                         smooth_step: float | None) -> None:
    """RK4 at the default 1 ms step: 10 s of free fall and swing, every joint moving (with
    the smooth step, one RK4 step of 10 ms per block: drift 1.6e-13 of the total)."""
    frictionless = ArmDynamics(robot, friction_scale=0.0)
    plant = ArmPlant(robot, frictionless, initial_positions=RAISED,
                     initial_velocities=[0.05, 0.02, -0.03, -0.04], smooth_step=smooth_step)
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


# -- the smooth step and the held arm ------------------------------------------------------
Torque = Callable[[np.ndarray, np.ndarray, int], np.ndarray]   # (q, qd, tick) -> N m
State = tuple[bytes, bytes, float, list[bool], list[bool]]


def run_ticks(plant: ArmPlant, torque: Torque, ticks: int, *, substeps: int = 1
              ) -> tuple[np.ndarray, np.ndarray, list[list[bool]]]:
    """Positions, velocities and at_limit after each 10 ms control tick, the command set
    from the state at the tick's start; substeps advance calls per tick (10: one step each,
    so that no block and no skip can form)."""
    positions, velocities, at_limit = [], [], []
    for tick in range(ticks):
        plant.set_command(torque(plant.positions, plant.velocities, tick))
        reports = [plant.advance(0.01 / substeps) for _ in range(substeps)]
        positions.append(plant.positions)
        velocities.append(plant.velocities)
        at_limit.append(np.any([report.at_limit for report in reports], axis=0).tolist())
    return np.array(positions), np.array(velocities), at_limit


def count_calls(monkeypatch: pytest.MonkeyPatch, plant: ArmPlant, method: str
                ) -> list[float]:
    """Record the plant's time at each call of one of its private step methods (which path
    it takes, and when)."""
    calls: list[float] = []
    original = getattr(plant, method)

    def counting(*args: object) -> object:
        calls.append(plant.time)
        return original(*args)
    monkeypatch.setattr(plant, method, counting)
    return calls


def state(plant: ArmPlant, report: PlantStepReport) -> State:
    return (plant.positions.tobytes(), plant.velocities.tobytes(), plant.time,
            report.at_limit.tolist(), report.saturated.tolist())


def scripted_run(plant: ArmPlant, script: list[tuple[object, float]], period: float,
                 per_call: int) -> list[State]:
    """Commands (an array, or 'brake') each held for a duration, advanced in periods, each
    period in per_call advance calls; the state after each period."""
    states = []
    for command, duration in script:
        if isinstance(command, str):
            plant.brake()
        else:
            plant.set_command(command)
        for _ in range(round(duration / period)):
            reports = [plant.advance(period / per_call) for _ in range(per_call)]
            at_limit = np.any([report.at_limit for report in reports], axis=0)
            states.append(state(plant, PlantStepReport(reports[-1].saturated, at_limit)))
    return states


def test_smooth_step_off_is_the_step_by_step_integration(
        robot: RobotDescription, dynamics: ArmDynamics) -> None:
    """smooth_step None (and == step) changes nothing: 10 ms ticks give, bit for bit, what
    advancing one step at a time gives (falling, a stop, breakaway, sticking, brake,
    saturation; durations that are not whole steps)."""
    start = np.array(robot.configuration('navigation').positions)
    gravity = dynamics.gravity_torque(start)
    script: list[tuple[object, float]] = [
        (np.zeros(4), 0.6),                          # J2 and J3 fall, J2 to its stop
        (gravity + [3.0, 0.0, 0.0, 20.0], 0.5),      # J1 breaks away, J4 into its stop
        (gravity + [-3.0, 0.0, 0.0, -20.0], 0.5),    # J1 sticks, J4 leaves the stop
        ('brake', 0.1),
        (gravity + [100.0, 0.0, 0.0, 0.0], 0.3),     # saturated
        (gravity, 0.6)]
    for period in (0.01, 0.0135):
        runs = []
        # off, equal to the step (1 ms), and off advanced one step at a time
        for smooth_step, per_call in ((None, 1), (1e-3, 1), (None, 10)):
            plant = ArmPlant(robot, dynamics, initial_positions=start,
                             initial_velocities=[0.0, 0.05, -0.05, 0.0],
                             smooth_step=smooth_step)
            runs.append(scripted_run(plant, script, period, per_call))
        assert runs[0] == runs[1] == runs[2]


def test_held_arm_skips_its_steps_bit_for_bit(robot: RobotDescription, dynamics: ArmDynamics,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    """Every joint locked and none breaking away: one breakaway test per advance, not one per
    step, and the same positions, velocities, time and at_limit reports, bit for bit, as
    advancing one step at a time (a stop holding J2, a breakaway, a stick, held again)."""
    start = np.array(robot.configuration('stowage').positions)   # J2 on its 90 deg stop
    gravity = dynamics.gravity_torque(start)
    push = gravity.copy()
    push[2] += 1.05 * robot.friction_positive[2]   # J3 breaks away, then sticks again
    script: list[tuple[object, float]] = [(gravity, 1.0), (np.zeros(4), 1.0), (push, 0.3),
                                          (gravity, 1.7), ('brake', 0.2), (gravity, 0.5)]
    ticked = ArmPlant(robot, dynamics, initial_positions=start)
    first_stages = count_calls(monkeypatch, ticked, '_first_stage')
    stepped = ArmPlant(robot, dynamics, initial_positions=start)
    ticks = scripted_run(ticked, script, 0.01, 1)
    steps = scripted_run(stepped, script, 0.01, 10)
    assert ticks == steps
    assert all(at_limit[1] for _, _, _, at_limit, _ in ticks)   # J2 held on its stop
    moved = ticked.positions - start
    assert moved[2] > 0.0 and np.all(moved[[0, 1, 3]] == 0.0)   # J3 slid and stuck
    assert np.all(ticked.velocities == 0.0)
    # held, the steps are counted, not integrated: one breakaway test per 10 ms tick, and
    # one per 1 ms step only while J3 slides (~0.32 s): 735 tests for 4,700 steps
    assert len(first_stages) < 0.2 * round(ticked.time / ticked.step)
    assert ticked.time == pytest.approx(4.7)


def tracking(robot: RobotDescription, dynamics: ArmDynamics, speed: float, wave: float,
             hertz: float) -> tuple[np.ndarray, Torque]:
    """Initial velocities and a PD tracking torque (computed torque, 2 rad/s bandwidth) for
    q_d = RAISED + v t + a sin(w t), a w = wave v_max < v = speed v_max: every joint keeps
    moving one way, as in a control tick of the lockstep simulation."""
    velocity = np.array([1.0, -1.0, 1.0, 1.0]) * speed * np.array(robot.velocity_limits)
    omega = 2.0 * math.pi * hertz
    amplitude = wave * np.array(robot.velocity_limits) / omega

    def torque(q: np.ndarray, qd: np.ndarray, tick: int) -> np.ndarray:
        t = 0.01 * tick
        desired = RAISED + velocity * t + amplitude * np.sin(omega * t)
        rate = velocity + amplitude * omega * np.cos(omega * t)
        acceleration = -amplitude * omega ** 2 * np.sin(omega * t)
        feedback = acceleration + 4.0 * (desired - q) + 4.0 * (rate - qd)
        return dynamics.gravity_torque(q) + dynamics.friction_torque(rate) \
            + dynamics.mass_matrix(q) @ feedback
    return velocity, torque


@pytest.mark.parametrize('speed, wave, hertz', [(0.8, 0.5, 2.0), (0.5, 0.45, 0.5)])
def test_smooth_step_matches_fine_steps_on_a_sliding_motion(
        robot: RobotDescription, dynamics: ArmDynamics, monkeypatch: pytest.MonkeyPatch,
        speed: float, wave: float, hertz: float) -> None:
    """smooth_step = 10 ms, torque held per 10 ms tick, 2 s with every joint sliding: one
    RK4 step per tick, no fine step, and the 1 ms trajectory to 1e-10 rad and rad/s (the
    measured worst is 1.2e-12 rad, 1.1e-12 rad/s at 2 Hz; 1 ms against 0.1 ms steps
    differ by 1e-14): the rotors (G^2 Jm = 40-100 kg m^2) make the arm slow on 10 ms."""
    velocity, torque = tracking(robot, dynamics, speed, wave, hertz)
    fine = ArmPlant(robot, dynamics, initial_positions=RAISED, initial_velocities=velocity)
    smooth = ArmPlant(robot, dynamics, initial_positions=RAISED, initial_velocities=velocity,
                      smooth_step=0.01)
    assert smooth.smooth_step == pytest.approx(0.01)
    fine_steps = count_calls(monkeypatch, smooth, '_integrate_step')
    q_fine, qd_fine, _ = run_ticks(fine, torque, 200)
    q_smooth, qd_smooth, _ = run_ticks(smooth, torque, 200)
    assert fine_steps == []
    assert np.min(np.abs(qd_fine)) > 0.002   # sliding throughout
    assert np.max(np.abs(q_fine[-1] - RAISED)) > 0.19   # and really moving
    assert np.max(np.abs(q_smooth - q_fine)) < 1e-10
    assert np.max(np.abs(qd_smooth - qd_fine)) < 1e-10
    assert smooth.time == fine.time


@pytest.mark.parametrize('azimuth_torque, reverses', [(0.0, False), (-6.0, True)])
def test_smooth_step_falls_back_to_fine_steps_where_a_joint_sticks(
        robot: RobotDescription, dynamics: ArmDynamics, monkeypatch: pytest.MonkeyPatch,
        azimuth_torque: float, reverses: bool) -> None:
    """Every joint sliding, the azimuth braked by friction (and by -6 N m: it then breaks
    away backwards, -6 < G Tc- = -4.2): the block in which its velocity changes sign is
    integrated by 1 ms steps, so it sticks at the same step as with fine stepping, and the
    trajectory agrees to 1e-10 rad all along (measured: 2e-14 rad, 4e-16 rad/s)."""
    velocity = np.array([0.02, -0.05, 0.05, 0.05])

    def torque(q: np.ndarray, qd: np.ndarray, tick: int) -> np.ndarray:
        command = dynamics.gravity_torque(q) + dynamics.friction_torque(velocity)
        command[0] = azimuth_torque
        return command
    plants, sticks = [], []
    for smooth_step in (None, 0.01):
        plant = ArmPlant(robot, dynamics, initial_positions=RAISED,
                         initial_velocities=velocity, smooth_step=smooth_step)
        locks = count_calls(monkeypatch, plant, '_lock')
        plants.append(run_ticks(plant, torque, 200))
        sticks.append(locks)
    (q_fine, qd_fine, _), (q_smooth, qd_smooth, _) = plants
    assert sticks[0] == sticks[1] and len(sticks[0]) == 1   # the same step
    stuck = int(np.flatnonzero(qd_fine[:, 0] <= 0.0)[0])   # the tick of the stop
    assert 0.1 < 0.01 * stuck < 1.9
    if reverses:
        assert np.all(qd_fine[stuck + 1:, 0] < 0.0) and np.all(qd_smooth[stuck + 1:, 0] < 0.0)
    else:
        assert np.all(qd_smooth[stuck:, 0] == 0.0) and np.all(qd_fine[stuck:, 0] == 0.0)
    assert np.max(np.abs(q_smooth - q_fine)) < 1e-10
    assert np.max(np.abs(qd_smooth - qd_fine)) < 1e-10


def test_smooth_step_hard_stop_still_clamps(robot: RobotDescription, dynamics: ArmDynamics,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """Every joint sliding, the wrist driven into its +5 deg stop: clamped at the same step
    as with fine stepping (the same at_limit reports, tick by tick), exactly at the limit;
    the trajectories agree to 1e-10 rad (measured: 1e-14)."""
    start = RAISED.copy()
    start[3] = 0.0
    velocity = np.array([0.02, -0.05, 0.05, 0.05])

    def torque(q: np.ndarray, qd: np.ndarray, tick: int) -> np.ndarray:
        return dynamics.gravity_torque(q) + dynamics.friction_torque(velocity) \
            + [0.0, 0.0, 0.0, 2.0]
    runs, locks = [], []
    for smooth_step in (None, 0.01):
        plant = ArmPlant(robot, dynamics, initial_positions=start, initial_velocities=velocity,
                         smooth_step=smooth_step)
        locks.append(count_calls(monkeypatch, plant, '_lock'))
        runs.append(run_ticks(plant, torque, 200))
        assert plant.positions[3] == robot.upper_limits[3] and plant.velocities[3] == 0.0
    (q_fine, qd_fine, limit_fine), (q_smooth, qd_smooth, limit_smooth) = runs
    assert locks[0] == locks[1] and len(locks[0]) == 1
    assert limit_fine == limit_smooth and limit_fine[-1] == [False, False, False, True]
    assert not limit_fine[0][3]
    np.testing.assert_allclose(q_smooth, q_fine, rtol=0.0, atol=1e-10)
    np.testing.assert_allclose(qd_smooth, qd_fine, rtol=0.0, atol=1e-10)


@pytest.mark.parametrize('smooth_step', [0.0015, 0.0005, 0.0, -0.01, math.nan, math.inf,
                                         True, '0.01'])
def test_smooth_step_must_be_a_whole_multiple_of_step(
        robot: RobotDescription, dynamics: ArmDynamics, smooth_step: object) -> None:
    with pytest.raises(ValueError, match='smooth_step'):
        ArmPlant(robot, dynamics, smooth_step=smooth_step)   # type: ignore[arg-type]


def test_smooth_step_accepts_whole_multiples(robot: RobotDescription,
                                             dynamics: ArmDynamics) -> None:
    assert ArmPlant(robot, dynamics).smooth_step is None
    assert ArmPlant(robot, dynamics, smooth_step=0.01).smooth_step == 10 * 0.001
    assert ArmPlant(robot, dynamics, smooth_step=0.003).smooth_step == 3 * 0.001
    assert ArmPlant(robot, dynamics, step=0.002, smooth_step=0.01).smooth_step == 5 * 0.002
    with pytest.raises(ValueError, match='whole multiple'):
        ArmPlant(robot, dynamics, step=0.002, smooth_step=0.011)


def resting_wrist_and_azimuth(dynamics: ArmDynamics, pd: Torque) -> Torque:
    """The PD torque on the shoulder and elbow; on the azimuth and the wrist small torques,
    varying tick by tick, that friction holds ([G Tc-, G Tc+] = [-4.2, 1.26] and
    [-3.35, 1.005] N m; their gravity load and coupling are ~0): the mixed regime."""
    def torque(q: np.ndarray, qd: np.ndarray, tick: int) -> np.ndarray:
        command = pd(q, qd, tick)
        command[0] = 0.6 + 0.4 * math.sin(0.05 * tick)
        command[3] = -1.5 + 1.0 * math.cos(0.07 * tick)
        return command
    return torque


@pytest.mark.parametrize('speed, wave, hertz', [(0.8, 0.5, 2.0), (0.5, 0.45, 0.5)])
def test_smooth_step_matches_fine_steps_with_two_joints_locked(
        robot: RobotDescription, dynamics: ArmDynamics, monkeypatch: pytest.MonkeyPatch,
        speed: float, wave: float, hertz: float) -> None:
    """smooth_step = 10 ms, 2 s, the azimuth and the wrist held by friction while the
    shoulder and elbow track a PD motion: one RK4 step per tick with the locked set held
    (no fine step), the locked joints bit for bit at rest, and the 1 ms trajectory to
    1e-11 rad and rad/s (measured: 1.2e-12 rad, 1.1e-12 rad/s at 2 Hz; 2.6e-14 rad,
    6.4e-14 rad/s at 0.5 Hz; 1 ms against 0.1 ms steps: 2.2e-14 rad)."""
    velocity, pd = tracking(robot, dynamics, speed, wave, hertz)
    velocity = velocity * [0.0, 1.0, 1.0, 0.0]
    torque = resting_wrist_and_azimuth(dynamics, pd)
    fine = ArmPlant(robot, dynamics, initial_positions=RAISED, initial_velocities=velocity)
    smooth = ArmPlant(robot, dynamics, initial_positions=RAISED, initial_velocities=velocity,
                      smooth_step=0.01)
    fine_steps = count_calls(monkeypatch, smooth, '_integrate_step')
    trials = count_calls(monkeypatch, smooth, '_smooth_block')
    q_fine, qd_fine, _ = run_ticks(fine, torque, 200)
    q_smooth, qd_smooth, _ = run_ticks(smooth, torque, 200)
    assert fine_steps == [] and len(trials) == 200
    for q, qd in ((q_fine, qd_fine), (q_smooth, qd_smooth)):
        assert np.all(q[:, [0, 3]] == RAISED[[0, 3]]) and np.all(qd[:, [0, 3]] == 0.0)
    assert np.min(np.abs(qd_fine[:, 1:3])) > 0.002   # shoulder and elbow slide throughout
    assert np.max(np.abs(q_fine[-1] - RAISED)) > 0.19
    assert np.max(np.abs(q_smooth - q_fine)) < 1e-11
    assert np.max(np.abs(qd_smooth - qd_fine)) < 1e-11
    assert smooth.time == fine.time


@pytest.mark.parametrize('joint', [0, 2], ids=['azimuth torque ramp', 'elbow load ramp'])
def test_smooth_step_locked_joint_breaks_away_at_the_fine_step(
        robot: RobotDescription, dynamics: ArmDynamics, monkeypatch: pytest.MonkeyPatch,
        joint: int) -> None:
    """A locked joint driven past its friction level while others slide breaks away at
    the same 1 ms step as with smooth_step None, and the trajectories agree to 1e-12 rad
    and rad/s (measured: 2.6e-14 rad, 6.4e-14 rad/s; 8.8e-15 rad, 6.8e-15 rad/s).

    - azimuth torque ramp, 0.013 N m per tick (shoulder and elbow tracking, the wrist
      held): it passes G Tc+ = 1.26 N m at a tick's start (t = 0.97 s), where the first
      stage's breakaway test releases it: no trial that tick;
    - elbow load ramp: the elbow held at the torque G_3(q0) + 0.7 N m while the shoulder
      slides at -0.06 rad/s, lowering the elbow's gravity load by 2 N m per rad, so the
      friction it needs, tau - G - coupling, reaches G Tc+ = 0.795 N m within a block at
      held torque (t = 0.762 s): the trial's end test sees it and the block is done by
      fine steps (without that test it would break away at the next block, 0.770 s).
    Either way the fine steps are exactly the ten of that tick."""
    if joint == 0:
        velocity, pd = tracking(robot, dynamics, 0.5, 0.45, 0.5)
        velocity = velocity * [0.0, 1.0, 1.0, 0.0]

        def torque(q: np.ndarray, qd: np.ndarray, tick: int) -> np.ndarray:
            command = pd(q, qd, tick)
            command[0], command[3] = 0.013 * tick, -1.0
            return command
    else:
        velocity = np.array([0.0, -0.06, 0.0, 0.0])
        load = dynamics.gravity_torque(RAISED)[2]

        def torque(q: np.ndarray, qd: np.ndarray, tick: int) -> np.ndarray:
            track = 4.0 * (RAISED + velocity * 0.01 * tick - q) + 4.0 * (velocity - qd)
            command = dynamics.gravity_torque(q) + dynamics.friction_torque(velocity) \
                + dynamics.mass_matrix(q) @ track
            command[[0, 2, 3]] = 0.3, load + 0.7, 0.5
            return command
    runs, modes, fine_steps = [], [], []
    for smooth_step in (None, 0.01):
        plant = ArmPlant(robot, dynamics, initial_positions=RAISED,
                         initial_velocities=velocity, smooth_step=smooth_step)
        modes.append(count_calls(monkeypatch, plant, '_set_mode'))
        fine_steps.append(count_calls(monkeypatch, plant, '_integrate_step'))
        runs.append(run_ticks(plant, torque, 200))
    (q_fine, qd_fine, _), (q_smooth, qd_smooth, _) = runs
    assert modes[0] == modes[1] and len(modes[0]) == 1   # the one breakaway, same step
    broke = round(modes[0][0] / 1e-3)
    assert broke == (970 if joint == 0 else 762)
    tick = broke // 10
    assert len(fine_steps[0]) == 2000   # None: every step is a 1 ms step
    assert [round(t / 1e-3) for t in fine_steps[1]] == list(range(10 * tick, 10 * tick + 10))
    for qd in (qd_fine, qd_smooth):
        assert np.all(qd[:tick, joint] == 0.0) and np.all(qd[tick:, joint] > 0.0)
    assert q_smooth[-1, joint] - RAISED[joint] > 5e-4   # it really slid
    assert np.max(np.abs(q_smooth - q_fine)) < 1e-12
    assert np.max(np.abs(qd_smooth - qd_fine)) < 1e-12
