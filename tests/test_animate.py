"""`kapvik animate` and kapvik_recording.animate: files, frame counts, the drawn arm, the scene."""

from __future__ import annotations

import dataclasses
import math
import pathlib

import numpy as np
import pytest

from kapvik_bringup.cli import main
from kapvik_description import RobotDescription
from kapvik_dynamics.kinematics import Kinematics
from kapvik_recording import animate

BAG = pathlib.Path(__file__).resolve().parent.parent / 'bags' / 'stowage_to_navigation'
FPS, SPEED = 2.0, 40.0     # a few frames: the test is about counts, not looks
SMALL = '160x128'


@pytest.fixture(scope='module')
def run(robot: RobotDescription) -> animate.ArmRun:
    return animate.load_arm_run(BAG, robot)


def expected_frames(run: animate.ArmRun) -> int:
    return math.floor(run.duration * FPS / SPEED + 1e-9) + 1


@pytest.mark.parametrize('suffix', ['.gif', '.mp4'])
def test_animate_writes_a_file_with_one_frame_per_step_of_simulated_time(
        tmp_path: pathlib.Path, run: animate.ArmRun, suffix: str,
        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / f'run{suffix}'
    code = main(['animate', str(BAG), '--out', str(out), '--fps', str(FPS), '--speed',
                 str(SPEED), '--size', SMALL, '--view=-40,30'])
    assert code == 0
    count = expected_frames(run)
    assert count == 6      # 116.5 s of the reference run, a frame every 20 s
    assert f'{count} frames' in capsys.readouterr().out
    if suffix == '.gif':
        import imageio.v3 as iio
        frames = iio.imread(out, index=None)
        assert frames.shape[:3] == (count, 128, 160)
    else:
        import imageio_ffmpeg  # type: ignore[import-untyped]
        frames_read, _ = imageio_ffmpeg.count_frames_and_secs(str(out))
        assert frames_read == count


def test_frames_are_decimated_in_simulated_time() -> None:
    times = animate.frame_times(0.0, 110.0, fps=10.0, speed=10.0)
    assert len(times) == 111       # 110 s at 10x and 10 fps: 11 s of animation
    assert np.allclose(np.diff(times), 1.0)
    assert len(animate.frame_times(0.0, 110.0, fps=10.0, speed=1.0)) == 1101
    with pytest.raises(animate.AnimationError, match='speed'):
        animate.frame_times(0.0, 1.0, fps=10.0, speed=0.0)


def test_a_frame_draws_the_arm_where_forward_kinematics_puts_it(
        robot: RobotDescription, run: animate.ArmRun) -> None:
    moment = float(run.time[0]) + 60.0
    q = run.positions_at(np.array([moment]))[0]
    index = int(np.searchsorted(run.time, moment))
    assert np.allclose(q, run.positions[index], atol=1e-3)   # interpolated between ticks
    poses = Kinematics(robot).frame_poses(q)
    trail = Kinematics(robot).tool_position(np.array([q]))
    figure = animate.ArmFigure(robot, run, size=(160, 128), trail=trail)
    figure.show(moment, q, frame_index=0)
    image = figure.render()
    assert image.shape == (128, 160, 3)

    drawn = np.column_stack(figure.skeleton.get_data_3d())
    assert np.allclose(drawn, poses[:, :3, 3], atol=1e-12)
    assert np.allclose(np.column_stack(figure.trail.get_data_3d())[-1], poses[-1, :3, 3])
    # each tube is a cylinder of the link's outer radius between the frame origins it joins
    tubes = [(index, joint.tube.outer_radius) for index, joint in enumerate(robot.joints)
             if joint.tube is not None]
    assert len(figure.tubes) == len(tubes) == 2
    for collection, (index, radius) in zip(figure.tubes, tubes, strict=True):
        start, end = poses[index, :3, 3], poses[index + 1, :3, 3]
        axis = (end - start) / np.linalg.norm(end - start)
        vertices = np.asarray(collection._faces).reshape(-1, 3)   # what the artist projects
        assert len(vertices) == 4 * animate.SIDES
        relative = vertices - start
        along = relative @ axis
        distance = np.linalg.norm(relative - along[:, None] * axis, axis=1)
        assert np.allclose(distance, radius)
        assert along.min() == pytest.approx(0.0, abs=1e-12)
        assert along.max() == pytest.approx(np.linalg.norm(end - start))
    caption = figure.caption.get_text()
    assert 't =   60.0 s' in caption and 'navigation' in caption
    assert f'{math.degrees(q[2]):.2f}' in caption


def test_the_payload_is_drawn_only_while_attached(robot: RobotDescription,
                                                  run: animate.ArmRun) -> None:
    # the report scenario's bag: /plant/payload says the scoop is empty all along
    assert run.payload_time.size and not run.payload_attached.any()
    start = float(run.time[0])
    empty = animate.ArmFigure(robot, run, size=(160, 128))
    empty.show(start + 15.0, run.positions[0])
    assert not empty.payload.get_visible()
    with_payload = dataclasses.replace(run, payload_time=np.array([start + 10.0, start + 20.0]),
                                       payload_attached=np.array([1.0, 0.0]))
    figure = animate.ArmFigure(robot, with_payload, size=(160, 128))
    q = run.positions[0]
    for moment, visible in ((start + 5.0, False), (start + 15.0, True), (start + 25.0, False)):
        figure.show(moment, q)
        assert figure.payload.get_visible() is visible


def test_bad_bags_and_options_are_clear_errors(tmp_path: pathlib.Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / 'no_such_bag'
    assert main(['animate', str(missing), '--out', str(tmp_path / 'x.gif')]) == 2
    assert f'kapvik animate: error: no bag or folder of bags at {missing}' in \
        capsys.readouterr().err
    broken = tmp_path / 'broken.mcap'
    broken.write_bytes(b'not an mcap file')
    assert main(['animate', str(broken), '--out', str(tmp_path / 'x.gif')]) == 2
    assert 'is not an MCAP file' in capsys.readouterr().err
    assert main(['animate', str(BAG), '--out', str(tmp_path / 'x.avi')]) == 2
    assert 'must end in .gif or .mp4' in capsys.readouterr().err
    assert main(['animate', str(BAG), '--size', '100x100']) == 2
    assert 'multiples of 16' in capsys.readouterr().err
    assert not list(tmp_path.glob('x.*'))


def test_the_scene_agrees_with_the_named_configurations(robot: RobotDescription) -> None:
    scene = robot.scene
    assert scene is not None
    kinematics = Kinematics(robot)
    link_radius = max(joint.tube.outer_radius for joint in robot.joints if joint.tube)
    # stowage lays the arm in z = 0: the deck top is at least a link radius below it
    stowed = kinematics.frame_poses(np.array(robot.configuration('stowage').positions))
    assert scene.deck.upper[2] <= stowed[:, 2, 3].min() - link_radius
    assert scene.deck.size[:2] == pytest.approx((0.85, 0.78))
    # the navigation pose's tip rests over the deck
    navigation = kinematics.tool_position(np.array(robot.configuration('navigation').positions))
    assert scene.deck.lower[0] <= navigation[0] <= scene.deck.upper[0]
    # sample retrieval: the scoop on the ground, in front of the deck
    retrieval = kinematics.tool_position(
        np.array(robot.configuration('sample_retrieval').positions))
    assert retrieval[2] == pytest.approx(scene.ground.height, abs=1e-3)
    assert retrieval[0] > scene.deck.upper[0]
    # sample transfer: the scoop above the container's opening
    transfer = kinematics.tool_position(np.array(robot.configuration('sample_transfer').positions))
    container = scene.container
    assert container.lower[0] < transfer[0] < container.upper[0]
    assert container.lower[1] < transfer[1] < container.upper[1]
    assert transfer[2] > container.upper[2]
    assert scene.ground.height < container.lower[2]


# -- the rover on a slope -----------------------------------------------------------------------

def slope_bag(path: pathlib.Path, robot: RobotDescription, attitude, *, frames: bool
              ) -> pathlib.Path:
    """The reference run's true states, and the rover's attitude on /tf_static (as the plant
    publishes it) or on /sim/run_parameters (as the commander does)."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String
    import yaml

    from bag_helpers import LATCHED, VOLATILE
    from kapvik_common.stamps import time_msg
    from kapvik_dynamics.rover_messages import rover_frames
    from kapvik_recording.bag_reader import iter_raw_messages
    from kapvik_recording.bag_writer import BagWriter

    with BagWriter(path) as writer:
        if frames:
            writer.add_topic('/tf_static', 'tf2_msgs/msg/TFMessage', [LATCHED])
            writer.write('/tf_static', serialize_message(rover_frames(robot, attitude,
                                                                      time_msg(0))), 1)
        else:
            parameters = {'seed': 1, 'rover_roll': attitude.roll, 'rover_pitch': attitude.pitch}
            writer.add_topic('/sim/run_parameters', 'std_msgs/msg/String', [LATCHED])
            writer.write('/sim/run_parameters', serialize_message(String(
                data=yaml.safe_dump(parameters))), 1)
        writer.add_topic(animate.TRUE_STATE_TOPIC, 'sensor_msgs/msg/JointState', [VOLATILE])
        for message in iter_raw_messages(BAG, [animate.TRUE_STATE_TOPIC]):
            writer.write(animate.TRUE_STATE_TOPIC, message.data, message.log_time_ns,
                         message.publish_time_ns)
    return path


@pytest.mark.parametrize('frames', [True, False])
def test_a_run_on_a_slope_is_drawn_tilted_with_gravity_down(
        tmp_path: pathlib.Path, robot: RobotDescription, frames: bool) -> None:
    from kapvik_description import Attitude

    attitude = Attitude.from_degrees(-8.0, 14.0)
    bag = slope_bag(tmp_path / 'slope.mcap', robot, attitude, frames=frames)
    run = animate.load_arm_run(bag, robot)
    assert run.attitude.roll == pytest.approx(attitude.roll, abs=1e-12)
    assert run.attitude.pitch == pytest.approx(attitude.pitch, abs=1e-12)
    figure = animate.ArmFigure(robot, run, size=(160, 128))
    q = run.positions[len(run.positions) // 2]
    figure.show(float(run.time[0]), q)
    # the arm in the world: arm_base turned by the attitude
    poses = Kinematics(robot).frame_poses(q)
    drawn = np.column_stack(figure.skeleton.get_data_3d())
    np.testing.assert_allclose(drawn, poses[:, :3, 3] @ np.array(attitude.rotation).T,
                               atol=1e-12)
    # the ground turned with the deck: its normal is the deck's up
    ground = np.asarray(figure.axes.collections[0]._faces)[0]
    normal = np.cross(ground[1] - ground[0], ground[2] - ground[0])
    np.testing.assert_allclose(normal / np.linalg.norm(normal),
                               np.array(attitude.rotation)[:, 2], atol=1e-12)
    assert 'rover roll -8.0 deg, pitch 14.0 deg' in figure.caption.get_text()
    assert any(text.get_text() == 'g' for text in figure.axes.texts)   # the gravity arrow
    out = animate.animate_bag(bag, tmp_path / 'slope.gif', robot, fps=FPS, speed=SPEED,
                              size=(160, 128))
    assert out.frames == expected_frames(run)


def test_a_level_run_is_drawn_in_the_arm_base_without_an_arrow(
        robot: RobotDescription, run: animate.ArmRun) -> None:
    assert run.attitude.level     # the reference bag has neither /tf_static nor the tilt
    figure = animate.ArmFigure(robot, run, size=(160, 128))
    assert figure.rotation is None and not figure.axes.texts
    assert 'rover roll' not in animate._caption(run, 0.0, run.positions[0])
