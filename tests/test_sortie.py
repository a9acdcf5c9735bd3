"""The sample-return sortie in closed loop on the pure cores: the planner's plans of every
leg, the plant at 1 kHz carrying the sample from the scoop leg's end to the dump leg's end,
the encoder, and the controller whose model knows nothing of the sample."""

from __future__ import annotations

import pathlib

import numpy as np
import pytest

from kapvik_controller.control_law import ComputedTorqueController
from kapvik_controller.estimator import JointStateEstimator
from kapvik_controller.reference import InterpolatedTrajectory, hold
from kapvik_description import RobotDescription
from kapvik_dynamics.dynamics import ArmDynamics
from kapvik_dynamics.plant import ArmPlant
from kapvik_dynamics.power import EnergyMeter
from kapvik_encoder_sim.encoder_model import EncoderModel
from kapvik_planner.planning import plan_between
from kapvik_planner.trajectory import knot_points

LEAD = 1.0      # s of hold before each leg (the planner's settle check and start delay)
SETTLE = 1.0    # s: the acceptance counts the errors from 1 s after a leg's start
TAIL = 2.0      # s of hold after each leg's end


def carried(robot: RobotDescription) -> list[bool]:
    """Per leg of the sortie: whether the sample is in the scoop while it runs."""
    flags, carrying = [], False
    for leg in robot.mission('sample_return').legs:
        flags.append(carrying)
        if leg.payload_event is not None:
            carrying = leg.payload_event == 'attach'
    return flags


def run_sortie(robot: RobotDescription, *, mass_scale: float, friction_scale: float,
               seed: int, carried_only: bool = False
               ) -> list[tuple[str, np.ndarray, float, float]]:
    """Per leg: (name, true errors in deg after SETTLE (ticks, dof), net work J, positive
    work J). carried_only: the legs with the sample in the scoop alone, from the first of
    them at rest."""
    mission = robot.mission('sample_return')
    sample = robot.sample
    assert sample is not None
    flags = carried(robot)
    legs_run = [leg for leg, carrying in zip(mission.legs, flags, strict=True)
                if carrying or not carried_only]

    def true_dynamics(carrying: bool) -> ArmDynamics:
        return ArmDynamics(robot.with_payload(sample.payload() if carrying else None),
                           mass_scale=mass_scale, friction_scale=friction_scale)

    dt = 1.0 / robot.control.rate
    plant = ArmPlant(robot, true_dynamics(carried_only), smooth_step=dt,
                     initial_positions=robot.configuration(legs_run[0].start).positions)
    encoder = EncoderModel(robot.encoder_noise_stddev, seed=seed)
    estimator = JointStateEstimator(robot.dof, dt, robot.encoder_noise_stddev)
    controller = ComputedTorqueController(robot, ArmDynamics(robot), kp=robot.control.kp,
                                          kv=robot.control.kv, estimator=estimator)
    meter = EnergyMeter(robot)
    legs = []
    for leg in legs_run:
        plan = plan_between(robot, leg.start, leg.goal)
        times_ns, q, qd = knot_points(plan.trajectory)
        trajectory = InterpolatedTrajectory(LEAD, times_ns / 1e9, q, qd)
        start_q = np.array(robot.configuration(leg.start).positions)
        ticks = int(round((LEAD + plan.duration + TAIL) / dt)) + 1
        errors = []
        net, positive = meter.net_work.sum(), meter.positive_work.sum()
        periods: list[tuple[np.ndarray, ...]] = []   # (torque, q at start, q and qd at end)
        for tick in range(ticks):
            time = tick * dt
            truth = plant.positions
            reference = trajectory.sample(time) if time >= LEAD else hold(start_q)
            output = controller.step(encoder.measure(truth), reference)
            if time >= LEAD + SETTLE:
                errors.append(reference.positions - truth)
            plant.set_command(output.torque)
            plant.advance(dt)
            periods.append((plant.applied_torque, truth, plant.positions, plant.velocities))
        # the leg's periods metered at once, as add_period after each tick would
        meter.add_periods(*(np.array(rows) for rows in zip(*periods, strict=True)))
        if leg.payload_event is not None:
            plant.set_dynamics(true_dynamics(leg.payload_event == 'attach'))
        legs.append((leg.name, np.degrees(np.array(errors)),
                     float(meter.net_work.sum() - net),
                     float(meter.positive_work.sum() - positive)))
    return legs


# The nominal arm through the whole sortie; the arm 10 % heavier or lighter and its friction
# the same (the model's mismatch of test_control_law's perturbed runs) through the legs that
# carry the sample, where the model knows neither.
@pytest.mark.parametrize('mass_scale, friction_scale, carried_only',
                         [(1.0, 1.0, False), (1.1, 1.1, True), (0.9, 0.9, True)])
def test_the_sortie_tracks_within_the_acceptance_with_the_sample_unknown(
        robot: RobotDescription, mass_scale: float, friction_scale: float,
        carried_only: bool) -> None:
    legs = run_sortie(robot, mass_scale=mass_scale, friction_scale=friction_scale, seed=5,
                      carried_only=carried_only)
    mission_legs = robot.mission('sample_return').legs
    assert [name for name, *_ in legs] == [
        leg.name for leg, carrying in zip(mission_legs, carried(robot), strict=True)
        if carrying or not carried_only]
    for name, errors, net_work, positive_work in legs:
        assert np.abs(errors).max() <= 0.075, name                      # at every tick
        assert np.sqrt((errors ** 2).mean(axis=0)).max() <= 0.0125, name  # RMS per joint
        assert positive_work >= net_work - 1e-12, name


def test_kapvik_plan_mission_predicts_each_legs_loads(
        capsys: pytest.CaptureFixture[str], robot: RobotDescription) -> None:
    import json

    from kapvik_bringup.cli import main

    assert main(['plan', '--mission', 'sample_return', '--json']) == 0
    result = json.loads(capsys.readouterr().out)
    legs = result['legs']
    assert [leg['leg'] for leg in legs] == [leg.name for leg in
                                            robot.mission('sample_return').legs]
    # the sample is in the scoop from the scoop leg's end to the dump leg's end
    carrying = [leg['payload_mass_kg'] > 0.0 for leg in legs]
    assert carrying == carried(robot) == [False, False, True, True, True, False, False]
    for leg in legs:
        assert leg['min_clearance_m'] > 0.0
        assert sum(leg['positive_work_j'].values()) >= sum(leg['net_work_j'].values()) - 1e-9
        assert max(leg['peak_current_a'].values()) < robot.motor.rated_current
    # at rest the deck carries the moving arm's weight, the sample's on the carrying legs
    total = result['total']
    assert total['payload_mass_kg'] == pytest.approx(robot.sample.mass)
    assert total['peak_base_force_n'] > 4.59 * robot.gravity
    assert main(['plan', '--mission', 'moon']) == 2
    assert "unknown mission 'moon'" in capsys.readouterr().err


def test_the_reference_bag_plots_power_energy_loads_and_payload(
        robot: RobotDescription, tmp_path: pathlib.Path) -> None:
    """The loads figure of the recorded sortie while it carries the sample (a window of the
    run: the other figures of plot_bag, the same for any bag, are test_plot's), and the
    payload in the scoop where the mission puts it."""
    from kapvik_recording import plot

    bag = pathlib.Path(__file__).parent.parent / 'bags' / 'sample_return'
    wanted = ['/plant/joint_states']    # what the figure reads besides the loads
    origin = plot.load_run(bag, robot, wanted, window=(0.0, 1.0)).origin   # the run's t = 0
    spans = plot._payload_spans(bag, origin)
    window = (spans[0][0] - 10.0, spans[0][1] + 10.0)
    run = plot.load_run(bag, robot, wanted, window=window)
    assert run.reference_position is None and run.true_position is not None
    assert run.origin == origin
    assert window[0] <= run.true_position.time[0] < window[0] + 0.02   # 100 Hz
    assert window[1] - 0.02 < run.true_position.time[-1] <= window[1]
    assert plot.plot_loads(bag, run, robot, tmp_path) == tmp_path / 'sample_return_loads.png'
    assert (tmp_path / 'sample_return_loads.png').stat().st_size > 20_000
    # in the scoop from the scoop leg's end to the dump leg's end: legs 3 to 5
    assert len(spans) == 1
    carried = spans[0][1] - spans[0][0]
    planned = sum(plan_between(robot, leg.start, leg.goal).duration
                  for leg in robot.mission('sample_return').legs[2:5])
    assert planned < carried < planned + 15.0
