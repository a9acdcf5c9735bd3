"""plan_mission on a slope: the legs that carry the sample are checked with it in the scoop
and the slope's gravity, and a plan that would saturate is refused naming the joint, the
time and the margin (pure: no ROS)."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

from kapvik_description import Attitude, RobotDescription
from kapvik_planner.missions import plan_mission
from kapvik_planner.planning import dynamics_torque_model, torque_model_with_payload

UPHILL = Attitude.from_slope(math.radians(20.0), math.pi)   # nose uphill
SAMPLE_KG = 2.0
CARRYING = [False, False, True, True, True, False, False]   # sample_return's legs


def weak_gearboxes(robot: RobotDescription, efficiency: float) -> RobotDescription:
    """The arm with gearboxes that deliver only `efficiency` of the motor torque: the torque
    limits shrink, the plans (the accelerations are tau_m / (Jm G)) stay the same."""
    return dataclasses.replace(robot, motor=dataclasses.replace(robot.motor,
                                                                efficiency=efficiency))


def peaks(robot: RobotDescription, attitude: Attitude | None = None,
          sample_mass: float | None = SAMPLE_KG) -> np.ndarray:
    on_slope = robot if attitude is None else robot.with_attitude(attitude)
    plan = plan_mission(on_slope, robot.mission('sample_return'), sample_mass=sample_mass)
    return np.array([leg.plan.peak_torques / robot.torque_limits for leg in plan.legs])


def test_the_carrying_legs_are_checked_with_the_sample(robot: RobotDescription) -> None:
    loaded, empty_arm = peaks(robot), peaks(robot, sample_mass=None)
    mission = plan_mission(robot, robot.mission('sample_return'), sample_mass=SAMPLE_KG)
    assert [leg.payload is not None for leg in mission.legs] == CARRYING
    for carrying, with_sample, without in zip(CARRYING, loaded, empty_arm, strict=True):
        if carrying:   # 2 kg in the scoop needs more of the shoulder and the elbow
            assert with_sample.max() > without.max() * 1.2
        else:
            np.testing.assert_array_equal(with_sample, without)


def test_a_model_of_its_own_is_used_as_given(robot: RobotDescription) -> None:
    def own(q, qd, qdd):   # no with_payload: it knows what it carries
        return np.zeros(robot.dof)
    assert torque_model_with_payload(own, robot.sample.payload()) is own
    model = dynamics_torque_model(robot.with_attitude(UPHILL))
    loaded = torque_model_with_payload(model, robot.sample.payload())
    assert loaded.robot.attitude == UPHILL and loaded.robot.payload == robot.sample.payload()


def test_a_leg_that_saturates_with_the_sample_is_refused_naming_joint_time_margin(
        robot: RobotDescription) -> None:
    """Gearboxes of 13 % efficiency: the empty arm's legs fit, the third leg with 2 kg in the
    scoop on a 20 deg slope does not (the check with the empty arm would have passed it)."""
    weak = weak_gearboxes(robot, 0.13)
    assert peaks(robot, UPHILL, sample_mass=None).max() < 0.13
    empty_arm = dynamics_torque_model(weak.with_attitude(UPHILL))
    plan_mission(weak.with_attitude(UPHILL), robot.mission('sample_return'),
                 sample_mass=SAMPLE_KG, torque_model=lambda q, qd, qdd: empty_arm(q, qd, qdd))
    with pytest.raises(ValueError) as refused:
        plan_mission(weak.with_attitude(UPHILL), robot.mission('sample_return'),
                     sample_mass=SAMPLE_KG)
    message = str(refused.value)
    match = re.fullmatch(
        r'leg 3 \(scoop -> sample_retrieval\): infeasible trajectory: joint (\w+), segment '
        r'\d+: torque needed ([\d.]+) N m, available ([\d.]+) N m \(inverse dynamics at t = '
        r'([\d.]+) s exceeds tau_m G: margin limit - needed = (-[\d.]+) N m\)', message)
    assert match is not None, message
    joint, needed, available, time, margin = match.groups()
    assert joint in robot.joint_names
    assert float(margin) == pytest.approx(float(available) - float(needed), abs=2e-3)
    assert float(available) == pytest.approx(
        weak.torque_limits[robot.joint_names.index(joint)], rel=1e-5)
    assert 0.0 <= float(time)


def test_the_slope_alone_can_tip_a_plan_over_its_limits(robot: RobotDescription) -> None:
    """With 2 kg in the scoop the sortie's worst leg needs more uphill than on the level: a
    gearbox between the two refuses it on the slope only."""
    level, uphill = peaks(robot).max(), peaks(robot, UPHILL).max()
    assert uphill > level
    weak = weak_gearboxes(robot, 0.5 * (level + uphill))
    plan_mission(weak, robot.mission('sample_return'), sample_mass=SAMPLE_KG)
    with pytest.raises(ValueError, match=r'torque needed .* margin limit - needed = -'):
        plan_mission(weak.with_attitude(UPHILL), robot.mission('sample_return'),
                     sample_mass=SAMPLE_KG)
