"""Time-optimal timing on the real graph (issue 24): the sortie on a 10 deg slope, timed by
the planner with toppra within (1 - margin) of the motor torques, with the sample it
carries and gravity from the IMU, followed by the controller through the quintic of its
knots: every leg within the tracking bounds of the report scenarios, no saturation, in
under a third of the LSPB sortie's time."""

from __future__ import annotations

import math

from kapvik_bringup.sim import SimOptions, run_mission
from kapvik_description.attitude import Attitude
from kapvik_planner.missions import plan_mission

MAX_ERROR_DEG = 0.075
RMS_ERROR_DEG = 0.0125


def test_the_time_optimal_sortie_on_a_slope_tracks_without_saturating(robot):
    pitch = math.radians(10.0)
    result = run_mission(robot, robot.mission('sample_return'),
                         SimOptions(seed=2, rover_pitch=pitch, timing='time_optimal',
                                    torque_margin=0.1))
    assert result.success, result.message
    for leg in result.legs:
        for joint in leg.metrics.joints:
            assert joint.max_error_deg <= MAX_ERROR_DEG, (leg.name, joint)
            assert joint.rms_error_deg <= RMS_ERROR_DEG, (leg.name, joint)
            assert joint.saturations == 0, (leg.name, joint)
    lspb = plan_mission(robot.with_attitude(Attitude(0.0, pitch)),
                        robot.mission('sample_return')).duration
    assert result.metrics.sim_duration < lspb / 3
    assert result.parameters['timing'] == 'time_optimal'
