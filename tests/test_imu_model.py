"""The rover's IMU at rest on a slope, and the attitude the controller and the planner level
from it (pure: no ROS)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio
import pytest

from kapvik_description import LEVEL, Attitude, RobotDescription, gravity_vector
from kapvik_description.model import DescriptionError, ImuSpec, parse_description
from kapvik_dynamics.attitude_estimator import FIRST_CHANGE_AFTER, AttitudeEstimator
from kapvik_encoder_sim.imu_model import ImuModel, specific_force_at_rest

SLOPES = [Attitude.from_degrees(10.0, 0.0), Attitude.from_degrees(0.0, 10.0),
          Attitude.from_degrees(-7.5, 15.0), Attitude.from_degrees(20.0, -20.0)]


def imu_spec(robot: RobotDescription) -> ImuSpec:
    assert robot.imu is not None
    return robot.imu


# -- the description's record ----------------------------------------------------------------

def test_the_described_imu_is_an_adis16470_in_si(robot: RobotDescription) -> None:
    spec = imu_spec(robot)
    assert spec.frame == 'base_link'
    assert spec.accelerometer_noise_density == pytest.approx(23e-6 * 9.80665, rel=1e-3)
    assert spec.accelerometer_bias == pytest.approx(13e-6 * 9.80665, rel=1e-3)
    assert spec.gyro_noise_density == pytest.approx(math.radians(0.008))
    assert spec.gyro_bias == pytest.approx(math.radians(8.0 / 3600.0), rel=1e-3)
    assert 'ADIS16470' in spec.source


def _description_with_imu(robot: RobotDescription, record: str) -> str:
    text = open(robot.source_path).read()
    start = text.index('\nimu:\n')
    end = text.index('\n\n', start + 1)
    return text[:start] + '\n' + record + text[end:]


@pytest.mark.parametrize('record, problem', [
    ('imu:\n  frame: base_link\n  source: x', 'imu.accelerometer_noise_density: missing'),
    ('imu:\n  frame: base_link\n  accelerometer_noise_density: -1.0\n'
     '  accelerometer_bias: 0.0\n  gyro_noise_density_deg: 0.0\n  gyro_bias_deg: 0.0\n'
     '  source: x', 'imu.accelerometer_noise_density: must be >= 0'),
    ('imu:\n  frame: ""\n  source: x', 'imu.frame: must be a non-empty string'),
])
def test_a_bad_imu_record_is_refused_naming_the_field(robot: RobotDescription, record: str,
                                                      problem: str) -> None:
    with pytest.raises(DescriptionError, match=problem):
        parse_description(_description_with_imu(robot, record))


def test_a_description_without_an_imu_record_has_none(robot: RobotDescription) -> None:
    text = open(robot.source_path).read()
    start = text.index('\nimu:\n')
    end = text.index('\n\n', start + 1)
    assert parse_description(text[:start] + text[end:]).imu is None


# -- the attitude's quaternion and the slope's heading -----------------------------------------

def test_the_quaternion_is_the_rotation_of_rep_103() -> None:
    rng = np.random.default_rng(3)
    for roll, pitch in rng.uniform(-1.0, 1.0, (50, 2)):
        attitude = Attitude(roll, pitch)
        x, y, z, w = attitude.quaternion
        rotation = pinocchio.Quaternion(w, x, y, z).toRotationMatrix()
        np.testing.assert_allclose(rotation, pinocchio.rpy.rpyToMatrix(roll, pitch, 0.0),
                                   atol=1e-15)
    assert LEVEL.quaternion == (0.0, 0.0, 0.0, 1.0)


@pytest.mark.parametrize('heading_deg', [0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0])
def test_a_slope_pulls_downhill_along_its_heading(heading_deg: float) -> None:
    slope, heading = math.radians(12.5), math.radians(heading_deg)
    attitude = Attitude.from_slope(slope, heading)
    expected = 3.71 * np.array([math.sin(slope) * math.cos(heading),
                                math.sin(slope) * math.sin(heading), -math.cos(slope)])
    np.testing.assert_allclose(gravity_vector(3.71, attitude), expected, atol=1e-15)
    assert attitude.tilt == pytest.approx(slope, abs=1e-12)


def test_slope_headings_in_rep_103_terms() -> None:
    nose_down = Attitude.from_slope(math.radians(10.0), 0.0)
    assert (nose_down.roll, nose_down.pitch) == (0.0, pytest.approx(math.radians(10.0)))
    left_down = Attitude.from_slope(math.radians(10.0), 0.5 * math.pi)
    assert left_down.roll == pytest.approx(-math.radians(10.0))   # right side up
    assert left_down.pitch == pytest.approx(0.0, abs=1e-15)
    assert Attitude.from_slope(0.0, 1.0).level
    for bad in ((-0.1, 0.0), (math.pi / 2, 0.0), (0.1, math.nan)):
        with pytest.raises(ValueError, match='slope|heading'):
            Attitude.from_slope(*bad)


def test_angle_between_attitudes() -> None:
    assert LEVEL.angle_to(Attitude.from_degrees(0.0, 10.0)) == pytest.approx(math.radians(10.0))
    assert Attitude.from_degrees(3.0, 4.0).angle_to(Attitude.from_degrees(3.0, 4.0)) == 0.0


# -- the IMU ------------------------------------------------------------------------------------

def test_at_rest_the_accelerometer_reads_minus_gravity() -> None:
    assert specific_force_at_rest(gravity_vector(3.71)).tolist() == [0.0, 0.0, 3.71]
    with pytest.raises(ValueError, match='gravity_vector'):
        specific_force_at_rest([0.0, 0.0])


@pytest.mark.parametrize('attitude', SLOPES)
def test_imu_readings_have_the_stated_noise_and_one_bias_per_run(
        robot: RobotDescription, attitude: Attitude) -> None:
    spec = imu_spec(robot)
    imu = ImuModel(spec, rate=100.0, seed=4)
    truth = specific_force_at_rest(gravity_vector(robot.gravity, attitude))
    readings = [imu.measure(truth) for _ in range(4000)]
    forces = np.array([reading.specific_force for reading in readings])
    rates = np.array([reading.angular_velocity for reading in readings])
    # white noise: the density over the 50 Hz Nyquist band
    expected = spec.accelerometer_noise_density * math.sqrt(50.0)
    np.testing.assert_allclose(forces.std(axis=0), expected, rtol=0.05)
    np.testing.assert_allclose(rates.std(axis=0), spec.gyro_noise_density * math.sqrt(50.0),
                               rtol=0.05)
    assert imu.accelerometer_variance == pytest.approx(expected ** 2)
    # the run's bias: what the mean keeps of the truth
    np.testing.assert_allclose(forces.mean(axis=0) - truth, imu.accelerometer_bias,
                               atol=4.0 * expected / math.sqrt(len(readings)))
    np.testing.assert_allclose(rates.mean(axis=0), imu.gyro_bias,
                               atol=4.0 * imu.gyro_stddev / math.sqrt(len(readings)))
    assert 0.0 < float(np.abs(imu.accelerometer_bias).max()) < 5.0 * spec.accelerometer_bias
    # each reading's orientation levels its own specific force
    angles = np.array([[reading.attitude.roll, reading.attitude.pitch]
                       for reading in readings])
    roll_variance, pitch_variance, yaw_variance = imu.orientation_variances(robot.gravity)
    np.testing.assert_allclose(angles.mean(axis=0), [attitude.roll, attitude.pitch],
                               atol=1e-4)
    assert angles[:, 0].var() == pytest.approx(roll_variance / math.cos(attitude.pitch) ** 2,
                                               rel=0.1)
    assert angles[:, 1].var() == pytest.approx(pitch_variance, rel=0.1)
    assert yaw_variance == pytest.approx(math.pi ** 2 / 3.0)


def test_imu_streams_are_seeded(robot: RobotDescription) -> None:
    spec = imu_spec(robot)
    truth = specific_force_at_rest(robot.gravity_vector)
    first, again, other = (ImuModel(spec, 100.0, seed=seed) for seed in (7, 7, 8))
    for _ in range(5):
        one, two, three = (model.measure(truth) for model in (first, again, other))
        assert one.specific_force.tolist() == two.specific_force.tolist()
        assert one.specific_force.tolist() != three.specific_force.tolist()


def test_bad_imu_arguments(robot: RobotDescription) -> None:
    spec = imu_spec(robot)
    for rate in (0.0, -1.0, math.inf):
        with pytest.raises(ValueError, match='rate'):
            ImuModel(spec, rate, seed=1)
    with pytest.raises(ValueError, match='seed'):
        ImuModel(spec, 100.0, seed=-1)
    with pytest.raises(ValueError, match='specific_force'):
        ImuModel(spec, 100.0, seed=1).measure([0.0, math.nan, 1.0])


# -- the attitude estimator ---------------------------------------------------------------------

@pytest.mark.parametrize('attitude', SLOPES)
def test_the_estimator_finds_the_slope_and_then_holds_its_model(
        robot: RobotDescription, attitude: Attitude) -> None:
    imu = ImuModel(imu_spec(robot), 100.0, seed=5)
    truth = specific_force_at_rest(gravity_vector(robot.gravity, attitude))
    estimator = AttitudeEstimator(window=100, threshold=math.radians(0.1))
    changes = [(index, change) for index in range(3000)
               if (change := estimator.add(imu.measure(truth).specific_force)) is not None]
    # the first change waits for FIRST_CHANGE_AFTER readings; the mean's noise moves it no more
    assert [index for index, _ in changes] == [FIRST_CHANGE_AFTER - 1]
    model = changes[0][1]
    assert model is estimator.model
    assert model.angle_to(attitude) < math.radians(0.02)
    assert estimator.estimate is not None
    assert estimator.estimate.angle_to(attitude) < math.radians(0.005)
    assert estimator.readings == 100


def test_on_a_level_deck_the_model_stays_exactly_level(robot: RobotDescription) -> None:
    for seed in range(20):
        imu = ImuModel(imu_spec(robot), 100.0, seed=seed)
        estimator = AttitudeEstimator()
        truth = specific_force_at_rest(robot.gravity_vector)
        assert all(estimator.add(imu.measure(truth).specific_force) is None
                   for _ in range(500))
        assert estimator.model is LEVEL


def test_a_settled_rover_turns_the_model_past_the_threshold_only() -> None:
    estimator = AttitudeEstimator(window=4, threshold=math.radians(1.0))
    tilted = specific_force_at_rest(gravity_vector(3.71, Attitude.from_degrees(0.0, 5.0)))
    slight = specific_force_at_rest(gravity_vector(3.71, Attitude.from_degrees(0.0, 0.5)))
    assert [estimator.add(slight) for _ in range(4)] == [None] * 4   # 0.5 deg < 1 deg
    changes = [estimator.add(tilted) for _ in range(4)]
    # the window's mean turns 1.1, 2.25, 3.4 then 5 deg: each step past 1 deg from the model
    assert [change is not None for change in changes] == [True, True, True, True]
    final = changes[-1]
    assert final is not None and final.pitch == pytest.approx(math.radians(5.0))
    assert estimator.add(tilted) is None


def test_bad_estimator_arguments() -> None:
    with pytest.raises(ValueError, match='window'):
        AttitudeEstimator(window=0)
    with pytest.raises(ValueError, match='threshold'):
        AttitudeEstimator(threshold=-1.0)
    with pytest.raises(ValueError, match='specific force'):
        AttitudeEstimator().add([0.0, 0.0, 0.0])
