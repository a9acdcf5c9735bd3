"""Kinematics: the report's configurations, IK round trips, Jacobians, singularities, errors."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from kapvik_description import RobotDescription
from kapvik_dynamics.kinematics import (
    ELBOW_FOLDED,
    ELBOW_STRETCHED,
    INSIDE_INNER_BOUNDARY,
    INVALID_INPUT,
    NOT_CONVERGED,
    ON_AZIMUTH_AXIS,
    OUT_OF_REACH,
    OUTSIDE_JOINT_LIMITS,
    TOOL_ON_AZIMUTH_AXIS,
    Kinematics,
    UnreachableError,
    rpy_from_rotation,
)

# The branch the report uses for each of its configurations (Figures 4-6).
REPORT_BRANCHES = {
    'navigation': 'azimuth_back/elbow_up',
    'sample_retrieval': 'azimuth_forward/elbow_up',
    'sample_transfer': 'azimuth_forward/elbow_up',
}


@pytest.fixture(scope='module')
def kinematics(robot: RobotDescription) -> Kinematics:
    return Kinematics(robot)


def with_joint_rows(robot: RobotDescription, **rows: dict[str, float]) -> RobotDescription:
    """A copy of robot with some MDH fields replaced, e.g. elbow_joint={'offset': 0.0}."""
    joints = [dataclasses.replace(joint, mdh=dataclasses.replace(joint.mdh, **rows[joint.name]))
              if joint.name in rows else joint for joint in robot.joints]
    return dataclasses.replace(robot, joints=tuple(joints))


@pytest.fixture(scope='module')
def general(robot: RobotDescription) -> Kinematics:
    """The arm with every offset the closed forms support: a_0, a_1, d_i and a tool offset."""
    shifted = with_joint_rows(robot, azimuth_joint={'a': 0.05, 'd': 0.12},
                              shoulder_joint={'a': 0.03, 'd': 0.02},
                              elbow_joint={'d': -0.01}, wrist_joint={'d': 0.015})
    return Kinematics(dataclasses.replace(
        shifted, tool=dataclasses.replace(robot.tool, offset=(0.08, -0.03, 0.02))))


def random_within_limits(robot: RobotDescription, count: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(robot.lower_limits, robot.upper_limits,
                                               (count, 4))


def wrapped(angle):
    return (np.asarray(angle) + math.pi) % (2 * math.pi) - math.pi


# -- the report's configurations --------------------------------------------------------------

@pytest.mark.parametrize('name', sorted(REPORT_BRANCHES))
def test_fk_of_the_report_configurations_hits_its_targets(robot, kinematics, name):
    config = robot.configuration(name)
    position = kinematics.tool_position(np.array(config.positions))
    assert np.abs(position - config.cartesian_target).max() < 1e-3


@pytest.mark.parametrize('name', sorted(REPORT_BRANCHES))
def test_ik_of_the_report_targets_gives_its_joint_values(robot, kinematics, name):
    config = robot.configuration(name)
    q_report = np.array(config.positions)
    solutions = kinematics.inverse(config.cartesian_target, kinematics.tool_pitch(q_report),
                                   include_invalid=True)
    assert len(solutions) == 4
    chosen = [solution for solution in solutions if solution.branch == REPORT_BRANCHES[name]]
    assert len(chosen) == 1 and chosen[0].within_limits
    assert np.degrees(np.abs(chosen[0].q - q_report)).max() < 0.05
    # The report's branch is the only one inside the joint limits.
    assert [solution.branch for solution in kinematics.inverse(
        config.cartesian_target, kinematics.tool_pitch(q_report))] == [REPORT_BRANCHES[name]]


def test_stowage_is_folded_and_has_one_elbow_solution(robot, kinematics):
    q = np.array(robot.configuration('stowage').positions)
    assert kinematics.tool_position(q) == pytest.approx([0.02, 0.0, 0.0], abs=1e-15)
    assert kinematics.singularities(q) == (ELBOW_FOLDED,)
    solutions = kinematics.inverse(kinematics.tool_position(q), kinematics.tool_pitch(q),
                                   include_invalid=True)
    assert [solution.branch for solution in solutions] == [
        'azimuth_forward/elbow_folded', 'azimuth_back/elbow_folded']
    assert solutions[0].q == pytest.approx(q, abs=1e-12)


@pytest.mark.parametrize('slip', ['report_text_lengths', 'no_180_deg_offset'])
def test_the_reports_slips_miss_its_own_targets(robot, slip):
    """Why the convention is offset [0, 90, 180, 0] and a = [0, 0, 0.44, 0.46] (docs)."""
    if slip == 'report_text_lengths':
        literal = robot.with_arm_lengths('report_text')
    else:
        literal = with_joint_rows(robot, elbow_joint={'offset': 0.0})
    misses = [np.linalg.norm(Kinematics(literal).tool_position(np.array(
        robot.configuration(name).positions)) - robot.configuration(name).cartesian_target)
        for name in REPORT_BRANCHES]
    assert max(misses) > 0.01


# -- forward kinematics -----------------------------------------------------------------------

@pytest.mark.parametrize('which', ['default', 'general'])
def test_frame_poses_are_the_product_of_the_mdh_transforms(request, which):
    kinematics = request.getfixturevalue('kinematics' if which == 'default' else which)
    tool_offset = np.array(kinematics.robot.tool.offset)
    for q in np.random.default_rng(1).uniform(-4.0, 4.0, (50, 4)):
        transforms = kinematics.joint_transforms(q)
        poses = kinematics.frame_poses(q)
        product = np.eye(4)
        for index in range(4):
            product = product @ transforms[index]
            np.testing.assert_allclose(poses[index], product, atol=1e-14)
        tool = product.copy()
        tool[:3, 3] += product[:3, :3] @ tool_offset
        np.testing.assert_allclose(poses[4], tool, atol=1e-14)
        np.testing.assert_allclose(kinematics.tool_pose(q), tool, atol=1e-14)
        np.testing.assert_allclose(kinematics.tool_position(q), tool[:3, 3], atol=1e-14)


def test_joint_transforms_follow_eq_2(kinematics):
    """Rx(alpha) Dx(a) Rz(theta) Dz(d), written out for the shoulder and the elbow."""
    q = np.array([0.3, -0.4, 0.5, 0.6])
    transforms = kinematics.joint_transforms(q)
    theta2 = q[1] + math.pi / 2
    np.testing.assert_allclose(transforms[1], [
        [math.cos(theta2), -math.sin(theta2), 0, 0],
        [0, 0, -1, 0],
        [math.sin(theta2), math.cos(theta2), 0, 0],
        [0, 0, 0, 1]], atol=1e-15)
    theta3 = q[2] + math.pi
    np.testing.assert_allclose(transforms[2], [
        [math.cos(theta3), -math.sin(theta3), 0, 0.44],
        [math.sin(theta3), math.cos(theta3), 0, 0],
        [0, 0, 1, 0],
        [0, 0, 0, 1]], atol=1e-15)


def test_batches_equal_one_configuration_at_a_time(kinematics):
    batch = np.random.default_rng(2).uniform(-3.0, 3.0, (25, 4))
    poses = kinematics.frame_poses(batch)
    assert poses.shape == (25, 5, 4, 4)
    assert kinematics.tool_pose(batch).shape == (25, 4, 4)
    jacobians = kinematics.jacobian(batch)
    tool_jacobians = kinematics.jacobian(batch, 'tool')
    reduced = kinematics.reduced_jacobian(batch)
    positions = kinematics.tool_position(batch)
    pitches = kinematics.tool_pitch(batch)
    manipulability = kinematics.manipulability(batch)
    for index, q in enumerate(batch):
        np.testing.assert_allclose(poses[index], kinematics.frame_poses(q), atol=1e-15)
        np.testing.assert_allclose(positions[index], kinematics.tool_position(q), atol=1e-15)
        np.testing.assert_allclose(jacobians[index], kinematics.jacobian(q), atol=1e-15)
        np.testing.assert_allclose(tool_jacobians[index], kinematics.jacobian(q, 'tool'),
                                   atol=1e-15)
        np.testing.assert_allclose(reduced[index], kinematics.reduced_jacobian(q), atol=1e-15)
        assert pitches[index] == pytest.approx(kinematics.tool_pitch(q), abs=1e-12)
        assert manipulability[index] == pytest.approx(kinematics.manipulability(q), abs=1e-15)


def test_tool_pitch_is_the_in_plane_angle_of_the_tool_x_axis(kinematics):
    for q in np.random.default_rng(3).uniform(-3.0, 3.0, (20, 4)):
        pose = kinematics.tool_pose(q)
        radial = np.array([math.cos(q[0]), math.sin(q[0]), 0.0])
        pitch = kinematics.tool_pitch(q)
        assert -math.pi <= pitch < math.pi
        assert pose[:3, 0] == pytest.approx(radial * math.cos(pitch)
                                            + np.array([0, 0, 1]) * math.sin(pitch), abs=1e-14)
        assert pitch == pytest.approx(wrapped(q[1:].sum() + 1.5 * math.pi), abs=1e-12)


def test_rpy_reproduces_the_rotation_including_gimbal_lock():
    def rotation(roll, pitch, yaw):
        cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch),
                                  math.sin(pitch), math.cos(yaw), math.sin(yaw))
        return (np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
                @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
                @ np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]]))

    for angles in [(0.1, 0.2, 0.3), (-2.0, 1.2, 3.0), (0.5, -1.4, -2.5)]:
        assert rpy_from_rotation(rotation(*angles)) == pytest.approx(angles, abs=1e-12)
    for pitch in (math.pi / 2, -math.pi / 2):
        locked = rotation(0.4, pitch, -0.7)
        assert rpy_from_rotation(locked)[1] == pytest.approx(pitch)
        np.testing.assert_allclose(rotation(*rpy_from_rotation(locked)), locked, atol=1e-12)
    homogeneous = np.eye(4)
    homogeneous[:3, :3] = rotation(0.1, 0.2, 0.3)
    assert rpy_from_rotation(homogeneous) == pytest.approx([0.1, 0.2, 0.3])


# -- inverse kinematics -----------------------------------------------------------------------

def test_fk_of_ik_is_the_target_for_10000_random_targets(kinematics):
    rng = np.random.default_rng(4)
    targets = kinematics.tool_position(rng.uniform(-math.pi, math.pi, (10_000, 4)))
    pitches = rng.uniform(-math.pi, math.pi, 10_000)
    solutions, expected, expected_pitch = [], [], []
    for target, pitch in zip(targets, pitches, strict=True):
        for solution in kinematics.inverse(target, pitch, include_invalid=True):
            solutions.append(solution.q)
            expected.append(target)
            expected_pitch.append(pitch)
    q = np.array(solutions)
    assert len(q) >= 4 * 10_000 - 10   # all four branches, barring singular targets
    assert np.abs(kinematics.tool_position(q) - expected).max() < 1e-9
    assert np.abs(wrapped(kinematics.tool_pitch(q) - np.array(expected_pitch))).max() < 1e-12


def test_ik_of_fk_contains_q_for_random_configurations_within_limits(robot, kinematics):
    for q in random_within_limits(robot, 2000, seed=5):
        solutions = kinematics.inverse(kinematics.tool_position(q), kinematics.tool_pitch(q),
                                       seed=q)
        assert solutions[0].q == pytest.approx(q, abs=1e-8)
        assert solutions[0].distance < 1e-8 and solutions[0].within_limits
        assert [solution.distance for solution in solutions] == sorted(
            solution.distance for solution in solutions)


def test_general_arm_round_trips(general):
    """a_0, a_1, d_i and a 3D tool offset: IK still inverts FK on every branch."""
    rng = np.random.default_rng(6)
    for q in rng.uniform(-math.pi, math.pi, (300, 4)):
        target, pitch = general.tool_position(q), general.tool_pitch(q)
        solutions = general.inverse(target, pitch, seed=q, include_invalid=True)
        assert solutions[0].q == pytest.approx(wrapped(q), abs=1e-8)
        for solution in solutions:
            assert general.tool_position(solution.q) == pytest.approx(target, abs=1e-12)
            assert wrapped(general.tool_pitch(solution.q) - pitch) == pytest.approx(0, abs=1e-12)


def test_general_arm_cannot_bring_the_tool_onto_the_azimuth_axis(general):
    with pytest.raises(UnreachableError) as raised:
        general.inverse((0.05, 0.0, 0.4), 0.0)   # the azimuth axis is at x = a_0 = 0.05
    assert raised.value.reason == INSIDE_INNER_BOUNDARY and 'lateral offset' in str(raised.value)


def test_elbow_up_is_above_the_line_from_shoulder_to_wrist(robot, kinematics):
    for q in random_within_limits(robot, 100, seed=7):
        for solution in kinematics.inverse(kinematics.tool_position(q),
                                           kinematics.tool_pitch(q), include_invalid=True):
            poses = kinematics.frame_poses(solution.q)
            shoulder, elbow, wrist = poses[1, :3, 3], poses[2, :3, 3], poses[3, :3, 3]
            reach, bend = wrist - shoulder, elbow - shoulder
            horizontal = reach[:2] / np.linalg.norm(reach[:2])
            height_above_line = bend[2] - reach[2] * (bend[:2] @ horizontal) / (
                reach[:2] @ horizontal)
            assert (height_above_line > 0) == solution.branch.endswith('elbow_up')


def test_ik_sorts_by_distance_to_the_seed(robot, kinematics):
    q = np.array(robot.configuration('sample_transfer').positions)
    target, pitch = kinematics.tool_position(q), kinematics.tool_pitch(q)
    everything = kinematics.inverse(target, pitch, include_invalid=True)
    for solution in everything:
        nearest = kinematics.inverse(target, pitch, seed=solution.q, include_invalid=True)[0]
        assert nearest.branch == solution.branch and nearest.distance == pytest.approx(0)
        assert solution.distance == pytest.approx(np.linalg.norm(solution.q))


@pytest.mark.parametrize('target, pitch, reason', [
    ((3.0, 0.0, 0.0), 0.0, OUT_OF_REACH),
    ((0.0, 0.0, 0.9000001), 0.0, OUT_OF_REACH),
    ((0.0, 0.0, 0.3), 0.0, ON_AZIMUTH_AXIS),
    ((0.01, 0.0, 0.0), 0.0, INSIDE_INNER_BOUNDARY),
    ((0.6, 0.0, -0.31), 1.0, OUTSIDE_JOINT_LIMITS),
    ((math.nan, 0.0, 0.0), 0.0, INVALID_INPUT),
    ((0.5, 0.0, math.inf), 0.0, INVALID_INPUT),
    ((0.5, 0.0), 0.0, INVALID_INPUT),
    ((0.5, 0.0, 0.1), math.nan, INVALID_INPUT),
    ((0.5, 0.0, 0.1), [0.1, 0.2], INVALID_INPUT),
])
def test_unreachable_and_malformed_targets_name_the_reason(kinematics, target, pitch, reason):
    with pytest.raises(UnreachableError) as raised:
        kinematics.inverse(target, pitch)
    assert raised.value.reason == reason
    assert isinstance(raised.value, ValueError)
    assert str(raised.value) and '\n' not in str(raised.value)


def test_targets_on_the_reach_boundaries_are_solved_not_nan(kinematics):
    stretched = kinematics.inverse((0.9, 0.0, 0.0), 0.0, include_invalid=True)
    assert {solution.branch for solution in stretched} == {
        'azimuth_forward/' + ELBOW_STRETCHED, 'azimuth_back/' + ELBOW_STRETCHED}
    near_axis = kinematics.inverse((1e-9, 0.0, 0.5), 0.0, include_invalid=True)
    for solution in stretched + near_axis:
        assert np.all(np.isfinite(solution.q))
    assert kinematics.tool_position(near_axis[0].q) == pytest.approx([1e-9, 0, 0.5], abs=1e-12)
    with pytest.raises(UnreachableError) as raised:
        kinematics.inverse((0.9 + 1e-9, 0.0, 0.0), 0.0)
    assert raised.value.reason == OUT_OF_REACH


def test_numerical_ik_agrees_with_the_closed_form(robot, kinematics):
    rng = np.random.default_rng(8)
    for q in random_within_limits(robot, 100, seed=9):
        seed = np.clip(q + rng.normal(0.0, 0.05, 4), robot.lower_limits, robot.upper_limits)
        solved = kinematics.inverse_numerical(kinematics.tool_position(q),
                                              kinematics.tool_pitch(q), seed)
        assert solved == pytest.approx(q, abs=1e-9)


def test_numerical_ik_handles_the_azimuth_axis_and_reports_failure(kinematics):
    seed = np.array([0.3, 0.1, -0.5, -0.2])
    solved = kinematics.inverse_numerical((0.0, 0.0, 0.5), 0.2, seed)
    assert kinematics.tool_position(solved) == pytest.approx([0, 0, 0.5], abs=1e-11)
    assert solved[0] == pytest.approx(seed[0])
    with pytest.raises(UnreachableError) as raised:
        kinematics.inverse_numerical((2.0, 0.0, 0.0), 0.0, seed)
    assert raised.value.reason == NOT_CONVERGED
    with pytest.raises(UnreachableError) as raised:
        kinematics.inverse_numerical((0.5, 0.0, 0.0), 0.0, seed[:3])
    assert raised.value.reason == INVALID_INPUT and 'seed' in str(raised.value)


# -- Jacobians and singularities --------------------------------------------------------------

def finite_difference_jacobian(kinematics: Kinematics, q: np.ndarray, step: float = 1e-6
                               ) -> np.ndarray:
    """Central differences of the tool position and of the tool rotation (as a twist)."""
    columns = []
    for direction in np.eye(4) * step:
        ahead, behind = kinematics.tool_pose(q + direction), kinematics.tool_pose(q - direction)
        linear = (ahead[:3, 3] - behind[:3, 3]) / (2 * step)
        spin = (ahead[:3, :3] - behind[:3, :3]) / (2 * step) @ kinematics.tool_pose(q)[:3, :3].T
        columns.append(np.concatenate([linear, [spin[2, 1], spin[0, 2], spin[1, 0]]]))
    return np.array(columns).T


@pytest.mark.parametrize('which', ['default', 'general'])
def test_jacobian_equals_finite_differences_of_fk(request, which):
    kinematics = request.getfixturevalue('kinematics' if which == 'default' else which)
    for q in np.random.default_rng(10).uniform(-3.0, 3.0, (30, 4)):
        expected = finite_difference_jacobian(kinematics, q)
        np.testing.assert_allclose(kinematics.jacobian(q), expected, atol=1e-6)
        rotation = kinematics.tool_pose(q)[:3, :3]
        in_tool_axes = np.vstack([rotation.T @ expected[:3], rotation.T @ expected[3:]])
        np.testing.assert_allclose(kinematics.jacobian(q, 'tool'), in_tool_axes, atol=1e-6)
        pitch_rate = [(kinematics.tool_pitch(q + direction) - kinematics.tool_pitch(q - direction))
                      / 2e-6 for direction in np.eye(4) * 1e-6]
        np.testing.assert_allclose(kinematics.reduced_jacobian(q),
                                   np.vstack([expected[:3], pitch_rate]), atol=1e-6)


@pytest.mark.parametrize('which', ['default', 'general'])
def test_det_of_the_reduced_jacobian_is_reach_times_elbow_sine(request, which):
    """det J_reduced = -L1 L2 U sin(theta_3), U the tool's distance from the azimuth axis."""
    kinematics = request.getfixturevalue('kinematics' if which == 'default' else which)
    rows = [joint.mdh for joint in kinematics.robot.joints]
    azimuth_axis = np.array([rows[0].a, 0.0, rows[0].d])
    for q in np.random.default_rng(11).uniform(-3.0, 3.0, (50, 4)):
        radial = np.array([math.cos(q[0]), math.sin(q[0]), 0.0])
        reach = (kinematics.tool_position(q) - azimuth_axis) @ radial
        expected = -rows[2].a * rows[3].a * reach * math.sin(q[2] + math.pi)
        determinant = np.linalg.det(kinematics.reduced_jacobian(q))
        assert determinant == pytest.approx(expected, abs=1e-14)
        assert kinematics.manipulability(q) == pytest.approx(abs(expected), abs=1e-14)


def report_printed_jacobian(theta: np.ndarray, alpha: float = math.pi / 2) -> np.ndarray:
    """The report's section 4 matrix, transcribed with its q read as theta = q + offset."""
    _, t2, t3, t4 = theta
    upper, fore = 0.44, 0.46
    return np.array([
        [math.cos(alpha) * (upper * math.sin(t3 + t4) + fore * math.sin(t4)),
         upper * math.sin(t3 + t4) + fore * math.sin(t4), fore * math.sin(t4), 0],
        [math.cos(alpha) * (upper * math.cos(t3 + t4) + fore * math.cos(t4)),
         upper * math.cos(t3 + t4) + fore * math.cos(t4), fore * math.cos(t4), 0],
        [-math.sin(alpha) * (fore * math.cos(t2 + t3) + upper * math.cos(t2)), 0, 0, 0],
        [math.sin(t2 + t3 + t4) * math.sin(alpha), 0, 0, 0],
        [math.cos(t2 + t3 + t4) * math.sin(alpha), 0, 0, 0],
        [math.cos(alpha), 1, 1, 1]])


def test_the_reports_jacobian_is_ours_in_tool_axes_with_offsets_folded_in(kinematics):
    for q in np.random.default_rng(13).uniform(-3.0, 3.0, (20, 4)):
        printed = report_printed_jacobian(q + kinematics.offsets)
        np.testing.assert_allclose(kinematics.jacobian(q, 'tool'), printed, atol=1e-14)
        # Its rows vx, vy, vz, wz have the determinant of our reduced Jacobian.
        assert np.linalg.det(printed[[0, 1, 2, 5]]) == pytest.approx(
            np.linalg.det(kinematics.reduced_jacobian(q)), abs=1e-14)


def test_singular_configurations(kinematics):
    stretched = np.array([0.2, 0.3, -math.pi, -0.1])       # theta3 = 0
    folded = np.array([0.2, 0.3, 0.0, -0.1])               # theta3 = 180 deg
    # Tool on the azimuth axis: theta2 = pi/2 - atan2(L2 sin theta3, L1 + L2 cos theta3).
    theta3 = 0.8 + math.pi
    theta2 = math.pi / 2 - math.atan2(0.46 * math.sin(theta3), 0.44 + 0.46 * math.cos(theta3))
    on_axis = np.array([0.4, theta2 - math.pi / 2, 0.8, 0.3])
    assert kinematics.tool_position(on_axis)[:2] == pytest.approx([0, 0], abs=1e-15)
    regular = np.array([0.2, 0.3, 0.8, -0.1])
    for q, expected in [(stretched, (ELBOW_STRETCHED,)), (folded, (ELBOW_FOLDED,)),
                        (on_axis, (TOOL_ON_AZIMUTH_AXIS,)), (regular, ())]:
        assert kinematics.singularities(q) == expected
        assert (kinematics.manipulability(q) < 1e-15) == bool(expected)


def test_jacobian_matches_pinocchio_on_the_generated_urdf(robot, kinematics):
    pinocchio = pytest.importorskip('pinocchio')
    from kapvik_description.urdf import generate_urdf

    model = pinocchio.buildModelFromXML(generate_urdf(robot))
    data = model.createData()
    tool = model.getFrameId(robot.tool_frame)
    frames = [model.getFrameId(name) for name in kinematics.frame_names]
    for q in random_within_limits(robot, 50, seed=12):
        pinocchio.forwardKinematics(model, data, q)
        pinocchio.updateFramePlacements(model, data)
        for index, frame in enumerate(frames):
            np.testing.assert_allclose(data.oMf[frame].homogeneous,
                                       kinematics.frame_poses(q)[index], atol=1e-12)
        np.testing.assert_allclose(
            pinocchio.computeFrameJacobian(model, data, q, tool, pinocchio.LOCAL_WORLD_ALIGNED),
            kinematics.jacobian(q, 'base'), atol=1e-9)
        np.testing.assert_allclose(
            pinocchio.computeFrameJacobian(model, data, q, tool, pinocchio.LOCAL),
            kinematics.jacobian(q, 'tool'), atol=1e-9)


# -- malformed input --------------------------------------------------------------------------

@pytest.mark.parametrize('q, message', [
    ([0.0, math.nan, 0.0, 0.0], r'q\[1\] must be finite'),
    ([0.0, 0.0, 0.0, math.inf], r'q\[3\] must be finite'),
    ([0.0, 0.0, 0.0], r'q must have shape \(4,\) or \(N, 4\), got \(3,\)'),
    (np.zeros((2, 3)), r'got \(2, 3\)'),
    (np.zeros((2, 2, 4)), r'got \(2, 2, 4\)'),
    (['a', 0, 0, 0], 'q must be numeric'),
    ([0.0, 1e308, 1e308, 0.0], r'q\[1\] = 1e\+308 rad is not a joint angle'),
    ([[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, math.nan, 0.0]], r'q\[1, 2\] must be finite'),
])
def test_malformed_configurations_raise_value_errors_naming_q(kinematics, q, message):
    for method in (kinematics.frame_poses, kinematics.tool_pose, kinematics.tool_position,
                   kinematics.tool_pitch, kinematics.jacobian, kinematics.reduced_jacobian,
                   kinematics.manipulability):
        with pytest.raises(ValueError, match=message):
            method(q)


def test_other_malformed_arguments(robot, kinematics):
    with pytest.raises(ValueError, match=r'q must have shape \(4,\)'):
        kinematics.joint_transforms(np.zeros((2, 4)))
    with pytest.raises(ValueError, match=r'q must have shape \(4,\)'):
        kinematics.singularities(np.zeros((2, 4)))
    with pytest.raises(ValueError, match="frame must be 'base' or 'tool'"):
        kinematics.jacobian(np.zeros(4), 'world')
    with pytest.raises(ValueError, match='rotation must have shape'):
        rpy_from_rotation(np.eye(2))
    with pytest.raises(ValueError, match='orthonormal'):
        rpy_from_rotation(2 * np.eye(3))
    with pytest.raises(ValueError, match=r'rotation\[0, 0\] must be finite'):
        rpy_from_rotation(np.full((3, 3), math.nan))
    with pytest.raises(ValueError, match='alpha = 0 deg, but the closed-form kinematics needs'):
        Kinematics(with_joint_rows(robot, shoulder_joint={'alpha': 0.0}))
