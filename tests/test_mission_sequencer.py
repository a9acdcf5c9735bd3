"""Missions: planned and checked by plan_mission, their loads predicted, run by the sequencer."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from kapvik_description import RobotDescription
from kapvik_description.model import Mission, MissionLeg
from kapvik_dynamics.dynamics import ArmDynamics
from kapvik_planner.clearance import ClearanceChecker
from kapvik_planner.mission_sequencer import MissionSequencer, check_mission_start
from kapvik_planner.missions import (
    MissionPlan,
    carried_sample,
    plan_mission,
    predict_loads,
    resolve_legs,
)
from kapvik_planner.planning import plan_between


@pytest.fixture(scope='module')
def checker(robot: RobotDescription) -> ClearanceChecker:
    return ClearanceChecker(robot)


@pytest.fixture(scope='module')
def sample_return(robot: RobotDescription, checker: ClearanceChecker) -> MissionPlan:
    return plan_mission(robot, robot.mission('sample_return'), checker=checker)


def start_kwargs(**changes: object) -> dict[str, object]:
    kwargs: dict[str, object] = {'moving_to': None, 'resting_at': 'stowage',
                                 'resting_reason': '', 'payload_service_ready': True}
    kwargs.update(changes)
    return kwargs


# -- when a mission may start ----------------------------------------------------------------

def test_a_mission_starts_from_rest_at_its_start(robot: RobotDescription) -> None:
    mission = check_mission_start(robot, 'sample_return', 1.0, **start_kwargs())
    assert mission == robot.mission('sample_return')
    for name, scale, changes, reason in [
        ('moon', 1.0, {}, "unknown mission 'moon'; known: sample_return"),
        ('sample_return', 0.0, {}, 'duration_scale must be a positive finite number, got 0.0'),
        ('sample_return', math.nan, {}, 'duration_scale must be a positive finite number'),
        ('sample_return', 1.0, {'moving_to': 'navigation'}, "busy: moving to 'navigation'"),
        ('sample_return', 1.0, {'resting_at': 'navigation'},
         "the mission starts at 'stowage'; the arm is at 'navigation'"),
        ('sample_return', 1.0, {'resting_at': None, 'resting_reason': 'no joint state yet'},
         "the mission starts at 'stowage'; the arm is not at rest there (no joint state yet)"),
        ('sample_return', 1.0, {'payload_service_ready': False},
         'no /plant/set_payload service for the payload events'),
    ]:
        with pytest.raises(ValueError) as raised:
            check_mission_start(robot, name, scale, **start_kwargs(**changes))
        assert str(raised.value).startswith(reason)
    without_sample = dataclasses.replace(robot, sample=None)
    with pytest.raises(ValueError, match='payload events but the description no `payload`'):
        check_mission_start(without_sample, 'sample_return', 1.0, **start_kwargs())


# -- the plan ------------------------------------------------------------------------------

def test_every_leg_is_planned_as_a_single_move_would_be(
        robot: RobotDescription, sample_return: MissionPlan) -> None:
    mission = robot.mission('sample_return')
    assert [leg.name for leg in sample_return.legs] == [leg.name for leg in mission.legs]
    for leg, described in zip(sample_return.legs, mission.legs, strict=True):
        alone = plan_between(robot, described.start, described.goal)
        assert leg.plan.route.name == alone.route.name
        np.testing.assert_array_equal(leg.plan.trajectory.via_points,
                                      alone.trajectory.via_points)
        np.testing.assert_array_equal(leg.plan.segment_times, alone.segment_times)
        np.testing.assert_array_equal(leg.goal.start_positions,
                                      robot.configuration(described.start).positions)
        np.testing.assert_array_equal(leg.goal.goal_positions,
                                      robot.configuration(described.goal).positions)
        assert leg.loads is None                      # not asked for
    assert sample_return.durations == tuple(leg.plan.duration for leg in sample_return.legs)


def test_the_sample_rides_from_the_attach_to_the_release(
        robot: RobotDescription, sample_return: MissionPlan) -> None:
    sample = carried_sample(robot)
    assert sample is not None and sample.mass == pytest.approx(robot.sample.mass)
    carried = [leg.payload for leg in sample_return.legs]
    assert [payload is not None for payload in carried] == \
        [False, False, True, True, True, False, False]
    assert all(payload == sample for payload in carried if payload is not None)
    heavier = carried_sample(robot, 0.5)
    assert heavier is not None and heavier.mass == 0.5
    assert heavier.inertia_diagonal[0] == pytest.approx(
        sample.inertia_diagonal[0] * 0.5 / sample.mass)
    assert carried_sample(robot, 0.0) == sample
    assert carried_sample(dataclasses.replace(robot, sample=None)) is None


def test_surroundings_are_checked_only_with_a_checker(
        robot: RobotDescription, sample_return: MissionPlan) -> None:
    warned = [leg.name for leg in sample_return.legs if leg.warnings]
    # stowage folds the forearm onto the upper arm: the elbow singularity
    assert warned == ['stowage_to_sample_retrieval', 'sample_transfer_to_stowage']
    assert all('manipulability' in warning for leg in sample_return.legs
               for warning in leg.warnings)
    unchecked = plan_mission(robot, robot.mission('sample_return'))
    assert not any(leg.warnings for leg in unchecked.legs)


def test_a_failing_leg_names_itself(robot: RobotDescription, checker: ClearanceChecker) -> None:
    mission = Mission(name='too_fast', description='', start='stowage', source='test',
                      legs=(MissionLeg('stowage', 'sample_retrieval', None),
                            MissionLeg('sample_retrieval', 'stowage', None)))
    with pytest.raises(ValueError,
                       match=r'^leg 1 \(stowage -> sample_retrieval\): infeasible .*eq\. 18'):
        plan_mission(robot, mission, duration_scale=0.2, checker=checker)
    unknown = dataclasses.replace(mission, legs=(MissionLeg('stowage', 'moon', None),))
    with pytest.raises(KeyError, match="unknown configuration 'moon'"):
        resolve_legs(robot, unknown)


def test_predicted_loads_balance_the_energy(robot: RobotDescription, checker: ClearanceChecker,
                                            sample_return: MissionPlan) -> None:
    """A rest-to-rest leg: the drives' net work is the change of potential energy plus
    the friction losses, with and without the sample in the scoop."""
    carrying = sample_return.legs[3]         # sample_retrieval -> sample_transfer, with it
    assert carrying.payload is not None
    peak_currents = []
    for payload in (carrying.payload, None):
        loads = predict_loads(robot, carrying.goal, carrying.plan, payload, checker)
        dynamics = ArmDynamics(robot.with_payload(payload))
        _, q, qd, _ = carrying.plan.sample_at_rate(robot.control.rate)
        lifted = dynamics.potential_energy(q[-1]) - dynamics.potential_energy(q[0])
        friction = sum(float(dynamics.friction_torque(velocity) @ step)
                       for velocity, step in zip(qd[:-1], np.diff(q, axis=0), strict=True))
        assert loads.net_work.sum() == pytest.approx(lifted + friction, rel=5e-4)
        assert np.all(loads.positive_work >= loads.net_work - 1e-12)
        assert loads.min_clearance is not None and loads.min_clearance > 0.0
        assert loads.peak_base_force > 4.59 * robot.gravity   # the moving arm's weight
        peak_currents.append(loads.peak_current[1])
    assert peak_currents[0] > peak_currents[1]   # the sample asks more of the shoulder


def test_the_mission_plan_predicts_each_legs_loads_with_its_payload(
        robot: RobotDescription, checker: ClearanceChecker) -> None:
    mission = Mission(name='scoop_only', description='', start='sample_retrieval',
                      source='test', legs=(MissionLeg('sample_retrieval', 'scoop', 'attach'),
                                           MissionLeg('scoop', 'sample_retrieval', 'release')))
    planned = plan_mission(robot, mission, checker=checker, sample_mass=0.5, with_loads=True)
    payloads = [leg.payload for leg in planned.legs]
    assert payloads[0] is None and payloads[1] is not None and payloads[1].mass == 0.5
    for leg, payload in zip(planned.legs, payloads, strict=True):
        assert leg.loads is not None
        expected = predict_loads(robot, leg.goal, leg.plan, payload, checker)
        np.testing.assert_array_equal(leg.loads.net_work, expected.net_work)
        np.testing.assert_array_equal(leg.loads.peak_current, expected.peak_current)
        assert leg.loads.min_manipulability == expected.min_manipulability
    unchecked = predict_loads(robot, planned.legs[0].goal, planned.legs[0].plan, None)
    assert unchecked.min_clearance is None and unchecked.min_manipulability is None


# -- running it ------------------------------------------------------------------------------

def test_the_sequencer_runs_the_legs_in_order(sample_return: MissionPlan) -> None:
    run = MissionSequencer(sample_return)
    planned = sample_return.durations
    seen = []
    while (leg := run.next_leg()) is not None:
        seen.append(leg.name)
        assert run.may_start(leg.goal.start_positions) \
            and not run.may_start(leg.goal.goal_positions)
        assert not run.may_start(None)
        assert run.progress(-1.0) == (0.0, pytest.approx(sum(planned[:run.index])
                                                         / sum(planned)))
        assert run.progress(planned[run.index] + 5.0) == (
            1.0, pytest.approx(sum(planned[:run.index + 1]) / sum(planned)))
        error = np.array([0.0, -2e-4, 1e-4, 0.0])
        assert run.leg_ended(success=True, message='settled', duration=planned[run.index] + 2,
                             error=error, canceled=False) is None
        assert run.payload_event == leg.goal.payload_event
    assert seen == [leg.name for leg in sample_return.legs]
    assert run.next_leg() is None
    assert [record.name for record in run.records] == seen
    assert all(record.final_error == pytest.approx(2e-4) for record in run.records)
    total = sum(planned) + 2 * len(planned)
    assert run.final_message() == f'7 legs done in {total:.1f} s, largest final error ' \
                                  '0.0002 rad'


def test_the_sequencers_failure_messages_name_the_leg(sample_return: MissionPlan) -> None:
    run = MissionSequencer(sample_return)
    run.next_leg()
    run.leg_ended(success=True, message='settled', duration=92.0, error=np.zeros(4),
                  canceled=False)
    run.next_leg()
    where = 'leg 2/7 (sample_retrieval -> scoop)'
    assert run.where == where
    assert run.progress(35.0 / 2) == (0.5, pytest.approx(
        (sample_return.durations[0] + 17.5) / sample_return.duration))
    assert run.canceled_before() == f'canceled before {where}'
    assert run.not_at_start('') == \
        f"{where} failed: the arm is not at rest at 'sample_retrieval' (not at rest there)"
    assert run.not_at_start('no joint state yet') == \
        f"{where} failed: the arm is not at rest at 'sample_retrieval' (no joint state yet)"
    assert run.start_failed('rejected: busy') == f'{where} failed: rejected: busy'
    assert run.payload_failed('no answer') == f'{where}: payload attach failed: no answer'
    assert run.leg_ended(success=False, message='did not settle', duration=50.0,
                         error=np.full(4, np.inf), canceled=False) == \
        f'{where} failed: did not settle'
    assert run.records[-1].final_error == math.inf
    assert run.final_error is not None and np.all(np.isinf(run.final_error))
    assert run.leg_ended(success=False, message='canceled: stopped', duration=1.0,
                         error=np.zeros(0), canceled=True) == \
        f'canceled during {where}: canceled: stopped'
    assert run.records[-1].final_error == math.inf       # nothing measured
    with pytest.raises(ValueError, match='has no legs'):
        MissionSequencer(MissionPlan(mission=sample_return.mission, legs=()))
