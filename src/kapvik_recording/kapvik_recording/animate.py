"""Animations of a recorded run: the arm, its scene and the tool's trail, as GIF or MP4.

Pure Python (no rclpy). The arm comes from the bag's true joint states
(/plant/joint_states) through the pure forward kinematics (kapvik_dynamics.kinematics);
the scene (deck, ground, sample container) from the description's `scene` record; the
payload in the scoop from /plant/payload when the bag has it (while it is attached).
Frames are drawn with matplotlib's object API on the Agg canvas (no pyplot, no display)
and written with imageio: GIF through Pillow, MP4 through the ffmpeg of imageio-ffmpeg.

Frames are taken at fixed steps of simulated time, `speed / fps` apart (a 110 s motion at
speed 10 and 10 fps is 111 frames), the joint angles interpolated between recorded ticks:
the render costs the same for a 100 Hz or a 1 kHz recording.

What is drawn, in arm_base (m):
- each link tube as a cylinder of its real outer radius between the frame origins it joins,
  with the centre line through every frame origin (the `skeleton`);
- each joint housing as a cylinder along its joint axis (the URDF's visual size);
- the scoop as a bowl at the tool point, open towards the wrist frame's +y, the payload as
  a ball in it;
- the tool point's trail up to the current frame;
- the deck and the container as boxes, the ground as a plane.

On a slope everything is drawn in the world, turned by the rover's attitude (the terrain
under the rover parallel to its deck), with an arrow along gravity above the arm base and
the attitude in the caption. The attitude is the rover frame's on /tf_static (the plant's
world -> base_link), else the `rover_roll` and `rover_pitch` of /sim/run_parameters, else
level; a bag without either is drawn as before.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import math
import pathlib
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import numpy.typing as npt

from kapvik_common.cdr import NANOSECONDS
from kapvik_description import yaml_io
from kapvik_description.attitude import LEVEL, Attitude, attitude_from_specific_force
from kapvik_description.model import Box, RobotDescription, Scene
from kapvik_description.urdf import HOUSING_LENGTH, HOUSING_RADIUS, MATERIALS, TOOL_VISUAL_RADIUS
from kapvik_dynamics.kinematics import Kinematics
from kapvik_recording import bag_reader

if TYPE_CHECKING:
    from mpl_toolkits.mplot3d.art3d import Line3D
    from mpl_toolkits.mplot3d.axes3d import Axes3D

FloatArray = npt.NDArray[np.float64]

TRUE_STATE_TOPIC = '/plant/joint_states'
PAYLOAD_TOPIC = '/plant/payload'
STATUS_TOPIC = '/planner/status'
FRAMES_TOPIC = '/tf_static'
RUN_PARAMETERS_TOPIC = '/sim/run_parameters'
WORLD_FRAME = 'world'
GRAVITY_ARROW = (0.4, 0.2)            # m above the arm base: where the arrow starts and ends
FORMATS = ('.gif', '.mp4')
DEFAULT_FPS = 10.0
DEFAULT_SPEED = 10.0
DEFAULT_VIEW = (-55.0, 22.0)          # deg, azimuth and elevation of the camera
DEFAULT_SIZE = (480, 368)             # px; multiples of 16, as H.264 wants
SIDES = 14                            # facets of a drawn cylinder
GIF_COLORS = 48                       # one palette for every frame: flat colours, no dither
PAYLOAD_RADIUS = 0.55 * TOOL_VISUAL_RADIUS   # m, drawing only
COLORS = {
    'tube': MATERIALS['tube'], 'housing': MATERIALS['housing'], 'scoop': MATERIALS['scoop'],
    'payload': '0.55 0.35 0.2 1', 'deck': '0.55 0.6 0.65 1', 'ground': '0.82 0.62 0.45 0.45',
    'container': '0.25 0.45 0.7 1', 'skeleton': '0.1 0.1 0.1 1', 'trail': '0.84 0.15 0.16 1',
    'gravity': '0.55 0.2 0.75 1',
}


class AnimationError(ValueError):
    """A bag cannot be animated (no true joint states), or a bad option."""


def _rgba(text: str) -> tuple[float, float, float, float]:
    red, green, blue, alpha = (float(value) for value in text.split())
    return red, green, blue, alpha


# -- the run ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class Leg:
    """What the planner was doing from `start` (s of simulated time) on."""

    start: float
    text: str


@dataclass(frozen=True)
class ArmRun:
    """The true joint states of one bag, and what the caption and the payload need."""

    name: str
    joint_names: tuple[str, ...]
    time: FloatArray                  # (N,) s, the states' header stamps (simulated time)
    positions: FloatArray             # (N, dof) rad
    legs: tuple[Leg, ...]             # sorted by start; empty without /planner/status
    payload_time: FloatArray          # (M,) s; empty without /plant/payload
    payload_attached: FloatArray      # (M,) 1.0 while the payload is in the scoop
    attitude: Attitude = LEVEL        # the rover's, on its slope

    @property
    def duration(self) -> float:
        return float(self.time[-1] - self.time[0])

    def positions_at(self, times: FloatArray) -> FloatArray:
        """(len(times), dof) joint angles interpolated at the given times (rad)."""
        return np.stack([np.interp(times, self.time, self.positions[:, joint])
                         for joint in range(self.positions.shape[1])], axis=-1)

    def leg_at(self, moment: float) -> str:
        text = self.name
        for leg in self.legs:
            if leg.start > moment:
                break
            text = leg.text
        return text

    def payload_at(self, moment: float) -> bool:
        if not self.payload_time.size:
            return False
        index = int(np.searchsorted(self.payload_time, moment, side='right')) - 1
        return index >= 0 and bool(self.payload_attached[index] > 0.5)



def _legs(bag: pathlib.Path, name: str, start: str) -> tuple[Leg, ...]:
    """Caption texts from the planner's status: 'start -> goal' while a motion runs."""
    legs: list[Leg] = []
    resting_at = start   # while moving, the status names no current configuration
    for decoded in bag_reader.iter_decoded_messages(bag, [STATUS_TOPIC]):
        message = decoded.message
        stamp = message.header.stamp
        goal = str(message.goal_configuration)
        current = str(message.current_configuration)
        if goal:
            text = f'{name}: {resting_at or "?"} → {goal}'
        else:
            resting_at = current or resting_at
            text = f'{name}: at {current}' if current else name
        if not legs or legs[-1].text != text:
            legs.append(Leg(stamp.sec + stamp.nanosec * 1e-9, text))
    return tuple(legs)


def _payload(bag: pathlib.Path) -> tuple[FloatArray, FloatArray]:
    """Times and attached flags of /plant/payload: its `attached` field, else mass > 0."""
    times: list[float] = []
    attached: list[float] = []
    for decoded in bag_reader.iter_decoded_messages(bag, [PAYLOAD_TOPIC]):
        message = decoded.message
        header = getattr(message, 'header', None)
        times.append(decoded.log_time_ns / NANOSECONDS if header is None
                     else header.stamp.sec + header.stamp.nanosec * 1e-9)
        if hasattr(message, 'attached'):
            attached.append(float(bool(message.attached)))
        else:
            attached.append(float(float(getattr(message, 'mass', 0.0)) > 0.0))
    return np.array(times), np.array(attached)


def _attitude(bag: pathlib.Path, counts: dict[str, int]) -> Attitude:
    """The rover's attitude: its frame on /tf_static, else /sim/run_parameters, else level."""
    if counts.get(FRAMES_TOPIC):
        for decoded in bag_reader.iter_decoded_messages(bag, [FRAMES_TOPIC]):
            for transform in decoded.message.transforms:
                if transform.header.frame_id == WORLD_FRAME:
                    rotation = transform.transform.rotation
                    x, y, z, w = rotation.x, rotation.y, rotation.z, rotation.w
                    # the world's up in the rover frame: R^T e_z, the third row of R
                    up = (2.0 * (x * z - w * y), 2.0 * (y * z + w * x),
                          1.0 - 2.0 * (x * x + y * y))
                    return attitude_from_specific_force(up)
    if counts.get(RUN_PARAMETERS_TOPIC):
        for decoded in bag_reader.iter_decoded_messages(bag, [RUN_PARAMETERS_TOPIC]):
            parameters = yaml_io.safe_load(decoded.message.data) or {}
            return Attitude(float(parameters.get('rover_roll', 0.0)),
                            float(parameters.get('rover_pitch', 0.0)))
    return LEVEL


def load_arm_run(bag: str | pathlib.Path, robot: RobotDescription) -> ArmRun:
    """The true joint states (and status, payload) of a bag; AnimationError without them."""
    bag = pathlib.Path(bag)
    info = bag_reader.bag_info(bag)
    counts = {topic.name: topic.message_count for topic in info.topics}
    name = bag.stem if bag.is_file() else bag.name
    if not counts.get(TRUE_STATE_TOPIC):
        raise AnimationError(f'{bag}: no {TRUE_STATE_TOPIC} (the true joint states) to '
                             f'animate; it has {", ".join(sorted(counts)) or "no topics"}')
    series = bag_reader.read_topic_series(bag, TRUE_STATE_TOPIC, ('position',),
                                          robot.joint_names)
    positions = series['position']
    keep = np.all(np.isfinite(positions), axis=1)
    if not np.any(keep):
        raise AnimationError(f'{bag}: {TRUE_STATE_TOPIC} has no complete joint vector')
    time, positions = series.stamp[keep], positions[keep]
    order = np.argsort(time, kind='stable')
    # a bag of `kapvik sim` is named after its scenario: its start names the first leg
    start = robot.scenario(name).start if name in robot.scenario_names else ''
    payload_time, attached = _payload(bag) if counts.get(PAYLOAD_TOPIC) else (np.empty(0),
                                                                             np.empty(0))
    return ArmRun(name=name, joint_names=robot.joint_names, time=time[order],
                  positions=positions[order],
                  legs=_legs(bag, name, start) if counts.get(STATUS_TOPIC) else (),
                  payload_time=payload_time, payload_attached=attached,
                  attitude=_attitude(bag, counts))


def frame_times(start: float, end: float, fps: float, speed: float) -> FloatArray:
    """Simulated times of the frames: from start, every speed / fps s, to end at most."""
    if not (fps > 0.0 and math.isfinite(fps)):
        raise AnimationError(f'fps must be a positive number, got {fps}')
    if not (speed > 0.0 and math.isfinite(speed)):
        raise AnimationError(f'speed must be a positive number, got {speed}')
    step = speed / fps
    count = int(math.floor((end - start) / step + 1e-9)) + 1
    return start + step * np.arange(count, dtype=np.float64)


# -- geometry --------------------------------------------------------------------------------

def _perpendiculars(axis: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Two unit vectors perpendicular to the unit axis and to each other."""
    helper = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    first = np.cross(axis, helper)
    first /= np.linalg.norm(first)
    return first, np.cross(axis, first)


_ANGLES = np.linspace(0.0, 2.0 * math.pi, SIDES, endpoint=False)


def cylinder_faces(start: FloatArray, end: FloatArray, radius: float, caps: bool = False
                   ) -> list[FloatArray]:
    """The side quads (and end polygons) of a cylinder from start to end (m)."""
    axis = end - start
    length = float(np.linalg.norm(axis))
    if length < 1e-12:
        return []
    first, second = _perpendiculars(axis / length)
    ring = radius * (np.cos(_ANGLES)[:, None] * first + np.sin(_ANGLES)[:, None] * second)
    bottom, top = start + ring, end + ring
    following = np.roll(np.arange(SIDES), -1)
    faces = [np.array([bottom[index], bottom[after], top[after], top[index]])
             for index, after in enumerate(following)]
    if caps:
        faces += [bottom, top[::-1]]
    return faces


def bowl_faces(center: FloatArray, opening: FloatArray, radius: float) -> list[FloatArray]:
    """A hemispherical shell at center, open towards the unit vector opening."""
    first, second = _perpendiculars(opening)
    polar = np.linspace(0.5 * math.pi, math.pi, 5)     # from the rim to the bottom
    azimuth = np.linspace(0.0, 2.0 * math.pi, SIDES + 1)
    points = (radius * (np.sin(polar)[:, None, None]
                        * (np.cos(azimuth)[None, :, None] * first
                           + np.sin(azimuth)[None, :, None] * second)
                        + np.cos(polar)[:, None, None] * opening) + center)
    return [np.array([points[row, column], points[row, column + 1],
                      points[row + 1, column + 1], points[row + 1, column]])
            for row in range(len(polar) - 1) for column in range(SIDES)]


def ball_faces(center: FloatArray, radius: float) -> list[FloatArray]:
    return bowl_faces(center, np.array([0.0, 0.0, 1.0]), radius) + \
        bowl_faces(center, np.array([0.0, 0.0, -1.0]), radius)


def box_faces(box: Box, open_top: bool = False) -> list[FloatArray]:
    (x0, y0, z0), (x1, y1, z1) = box.lower, box.upper
    faces = [[(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0)],   # bottom
             [(x0, y0, z0), (x1, y0, z0), (x1, y0, z1), (x0, y0, z1)],
             [(x1, y0, z0), (x1, y1, z0), (x1, y1, z1), (x1, y0, z1)],
             [(x1, y1, z0), (x0, y1, z0), (x0, y1, z1), (x1, y1, z1)],
             [(x0, y1, z0), (x0, y0, z0), (x0, y0, z1), (x0, y1, z1)]]
    if not open_top:
        faces.append([(x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)])
    return [np.array(face, dtype=float) for face in faces]


@dataclass(frozen=True)
class ArmGeometry:
    """Where everything of the arm is for one joint vector (m, arm_base)."""

    origins: FloatArray                 # (dof + 1, 3) frames 1..dof and the tool point
    tubes: tuple[list[FloatArray], ...]
    housings: tuple[list[FloatArray], ...]
    scoop: list[FloatArray]
    payload: list[FloatArray]


class ArmModel:
    """The drawn shapes of the arm, from the description and the forward kinematics."""

    def __init__(self, robot: RobotDescription) -> None:
        self.robot = robot
        self.kinematics = Kinematics(robot)
        # joint i's tube joins frame i+1 and frame i+2 (pose indices i and i+1)
        self.tube_links = tuple((index, joint.tube.outer_radius)
                                for index, joint in enumerate(robot.joints)
                                if joint.tube is not None)

    def geometry(self, q: FloatArray) -> ArmGeometry:
        poses = self.kinematics.frame_poses(np.asarray(q, dtype=float))
        origins = poses[:, :3, 3]
        tubes = tuple(cylinder_faces(origins[index], origins[index + 1], radius)
                      for index, radius in self.tube_links)
        housings = []
        for index in range(self.robot.dof):
            axis = poses[index, :3, 2]
            half = 0.5 * HOUSING_LENGTH * axis
            housings.append(cylinder_faces(origins[index] - half, origins[index] + half,
                                           HOUSING_RADIUS, caps=True))
        tool, opening = origins[-1], poses[-1, :3, 1]
        return ArmGeometry(
            origins=origins, tubes=tuple(tubes), housings=tuple(housings),
            scoop=bowl_faces(tool, opening, TOOL_VISUAL_RADIUS),
            payload=ball_faces(tool - 0.35 * TOOL_VISUAL_RADIUS * opening, PAYLOAD_RADIUS))


# -- the figure ------------------------------------------------------------------------------

def _caption(run: ArmRun, moment: float, q: FloatArray) -> str:
    angles = ', '.join(f'{value:7.2f}' for value in np.degrees(q))
    slope = '' if run.attitude.level else (
        f'\nrover roll {math.degrees(run.attitude.roll):.1f} deg, pitch '
        f'{math.degrees(run.attitude.pitch):.1f} deg')
    return f'{run.leg_at(moment)}\nt = {moment:6.1f} s   q = [{angles}] deg{slope}'


def _turned(faces: list[FloatArray], rotation: FloatArray | None) -> list[FloatArray]:
    """Faces in arm_base to the world (rotation None: the level deck, unchanged)."""
    return faces if rotation is None else [face @ rotation.T for face in faces]


class ArmFigure:
    """One matplotlib figure, its static scene, and the arm artists updated per frame."""

    def __init__(self, robot: RobotDescription, run: ArmRun, *,
                 size: tuple[int, int] = DEFAULT_SIZE,
                 view: tuple[float, float] = DEFAULT_VIEW, trail: FloatArray | None = None,
                 dpi: float = 80.0) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection

        self.robot = robot
        self.run = run
        self.model = ArmModel(robot)
        self.scene: Scene | None = robot.scene
        # on a slope the drawing is in the world: arm_base turned by the attitude
        self.rotation = None if run.attitude.level else np.array(run.attitude.rotation)
        self.figure = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.figure)
        # drawn in a fixed order (ground, deck, container, arm): the camera looks down on
        # the deck, and matplotlib's per-polygon depth sort would mix the large faces
        self.axes = cast('Axes3D', self.figure.add_axes(
            (0.0, 0.0, 1.0, 0.88), projection='3d', computed_zorder=False))
        self.axes.view_init(elev=view[1], azim=view[0])
        self.caption = self.figure.text(0.02, 0.985, '', va='top', ha='left', fontsize=8,
                                        family='monospace')
        self.trail_points = np.empty((0, 3)) if trail is None \
            else _turned([np.asarray(trail)], self.rotation)[0]

        order = iter(range(1, 100))

        def polygons(color: str, **style: Any) -> Any:
            collection = Poly3DCollection([], facecolors=[_rgba(COLORS[color])],
                                          edgecolors='none', zorder=next(order), **style)
            self.axes.add_collection3d(collection)
            return collection

        self.arm_limits = self._limits(run)   # in arm_base
        self.limits = self.arm_limits if self.rotation is None else self._world_limits()
        self._draw_scene(polygons)
        self.tubes = [polygons('tube') for _ in self.model.tube_links]
        self.housings = [polygons('housing') for _ in range(robot.dof)]
        self.scoop = polygons('scoop')
        self.payload = polygons('payload')
        self.skeleton = cast('Line3D', self.axes.plot(
            [], [], [], color=_rgba(COLORS['skeleton']), lw=0.8, marker='o', ms=2.0,
            zorder=next(order))[0])
        self.trail = cast('Line3D', self.axes.plot(
            [], [], [], color=_rgba(COLORS['trail']), lw=1.0, zorder=next(order))[0])
        self._set_limits()
        # Only these change from frame to frame: the rest (axes, grid, ticks, the scene) is
        # drawn once and copied back for each frame (blitting: 3x faster per frame).
        self.moving: tuple[Any, ...] = (*self.tubes, *self.housings, self.scoop, self.payload,
                                        self.skeleton, self.trail, self.caption)
        for artist in self.moving:
            artist.set_animated(True)
        self._background: Any = None

    def _draw_scene(self, polygons: Callable[..., Any]) -> None:
        scene = self.scene
        if scene is None:
            return
        deck, container = scene.deck, scene.container
        (x0, y0, _), (x1, y1, _) = self.arm_limits
        height = scene.ground.height
        ground = polygons('ground')
        ground.set_verts(_turned([np.array([(x0, y0, height), (x1, y0, height),
                                            (x1, y1, height), (x0, y1, height)])],
                                 self.rotation))
        polygons('deck').set_verts(_turned(box_faces(deck), self.rotation))
        polygons('container').set_verts(_turned(box_faces(container, open_top=True),
                                                self.rotation))
        if self.rotation is not None:   # gravity, straight down in the world
            top, bottom = GRAVITY_ARROW
            self.axes.quiver(0.0, 0.0, top, 0.0, 0.0, bottom - top, color=_rgba(
                COLORS['gravity']), arrow_length_ratio=0.35, linewidth=1.5)
            self.axes.text(0.0, 0.0, top + 0.02, 'g', color=_rgba(COLORS['gravity']),
                           fontsize=8)

    def _world_limits(self) -> FloatArray:
        """(2, 3) the world box around the arm_base box turned by the attitude (m), with
        the gravity arrow."""
        assert self.rotation is not None
        corners = np.array([[x, y, z] for x in self.arm_limits[:, 0]
                            for y in self.arm_limits[:, 1] for z in self.arm_limits[:, 2]])
        turned = corners @ self.rotation.T
        low, high = turned.min(axis=0), turned.max(axis=0)
        high[2] = max(high[2], GRAVITY_ARROW[0] + 0.06)
        return np.array([low, high])

    def _limits(self, run: ArmRun) -> FloatArray:
        """(2, 3) lower and upper corner spanning the scene and the arm's whole run (m)."""
        stride = max(1, len(run.time) // 400)
        points = [self.model.kinematics.frame_poses(run.positions[::stride])[:, :, :3, 3]
                  .reshape(-1, 3)]
        if self.scene is not None:
            points.append(np.array([self.scene.deck.lower, self.scene.deck.upper,
                                    self.scene.container.lower, self.scene.container.upper]))
        stacked = np.concatenate(points)
        low, high = stacked.min(axis=0) - 0.06, stacked.max(axis=0) + 0.06
        if self.scene is not None:
            low[2] = min(low[2], self.scene.ground.height)
        return np.array([low, high])

    def _set_limits(self) -> None:
        """Equal scale on the three axes."""
        low, high = self.limits
        self.axes.set_xlim(low[0], high[0])
        self.axes.set_ylim(low[1], high[1])
        self.axes.set_zlim(low[2], high[2])
        self.axes.set_box_aspect(tuple(high - low), zoom=1.3)
        for set_label, label in ((self.axes.set_xlabel, 'x'), (self.axes.set_ylabel, 'y'),
                                 (self.axes.set_zlabel, 'z')):
            set_label(f'{label} (m)', fontsize=7, labelpad=-8)
        self.axes.tick_params(labelsize=6, pad=-2)

    def show(self, moment: float, q: FloatArray, frame_index: int | None = None) -> ArmGeometry:
        """Put the arm at q (rad), caption it with the time (s); the geometry drawn."""
        geometry = self.model.geometry(q)
        rotation = self.rotation
        for collection, faces in zip(self.tubes, geometry.tubes, strict=True):
            collection.set_verts(_turned(faces, rotation))
        for collection, faces in zip(self.housings, geometry.housings, strict=True):
            collection.set_verts(_turned(faces, rotation))
        self.scoop.set_verts(_turned(geometry.scoop, rotation))
        self.payload.set_verts(_turned(geometry.payload, rotation))
        self.payload.set_visible(self.run.payload_at(moment))
        origins = _turned([geometry.origins], rotation)[0]
        self.skeleton.set_data_3d(origins[:, 0], origins[:, 1], origins[:, 2])
        if frame_index is not None and len(self.trail_points):
            trail = self.trail_points[:frame_index + 1]
            self.trail.set_data_3d(trail[:, 0], trail[:, 1], trail[:, 2])
        self.caption.set_text(_caption(self.run, moment, q))
        return geometry

    def render(self) -> npt.NDArray[np.uint8]:
        """The current frame as (height, width, 3) RGB bytes."""
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection

        if self._background is None:   # the animated artists are left out of a full draw
            self.canvas.draw()
            self._background = self.canvas.copy_from_bbox(self.figure.bbox)
        self.canvas.restore_region(self._background)
        renderer = self.canvas.get_renderer()
        for artist in self.moving:      # in their drawing order (the zorder given)
            if isinstance(artist, Poly3DCollection):
                artist.do_3d_projection()   # what Axes3D.draw does before drawing one
            artist.draw(renderer)
        return np.asarray(self.canvas.buffer_rgba())[:, :, :3].copy()


# -- writing ---------------------------------------------------------------------------------

def _writer(path: pathlib.Path, fps: float) -> Any:
    import imageio.v2 as imageio

    if path.suffix == '.gif':
        # Pillow's GIF: duration per frame in ms, loop forever
        return imageio.get_writer(path, mode='I', duration=1000.0 / fps, loop=0)
    return imageio.get_writer(path, fps=fps, codec='libx264', quality=6,
                              pixelformat='yuv420p', macro_block_size=16, ffmpeg_log_level='error')


def _unchanged(frame: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
    return frame


class GifPalette:
    """One fixed palette for all frames of a GIF, without dithering.

    The drawing has a few flat colours and their anti-aliased edges. Quantized frame by frame
    with dithering (what the writer does by itself) every frame differs from the last in
    noise, and the file is four times larger; mapped to one palette without dithering, the
    unchanged parts of consecutive frames are identical and compress well.
    """

    def __init__(self, samples: list[npt.NDArray[np.uint8]]) -> None:
        from PIL import Image

        self._image = Image
        self.palette = Image.fromarray(np.concatenate(samples, axis=0)).quantize(
            colors=GIF_COLORS, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)

    def __call__(self, frame: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
        mapped = self._image.fromarray(frame).quantize(palette=self.palette,
                                                       dither=self._image.Dither.NONE)
        return np.asarray(mapped.convert('RGB'))


@dataclass(frozen=True)
class Animation:
    path: pathlib.Path
    frames: int
    duration: float           # s of simulated time covered
    size: tuple[int, int]     # px, width and height


def animate_bag(bag: str | pathlib.Path, out: str | pathlib.Path, robot: RobotDescription, *,
                fps: float = DEFAULT_FPS, speed: float = DEFAULT_SPEED,
                view: tuple[float, float] = DEFAULT_VIEW, size: tuple[int, int] = DEFAULT_SIZE,
                progress: Callable[[int, int], None] | None = None) -> Animation:
    """Render a bag's run to out (.gif or .mp4); progress(done, total) after each frame."""
    out = pathlib.Path(out)
    if out.suffix.lower() not in FORMATS:
        raise AnimationError(f'{out}: the file must end in {" or ".join(FORMATS)}')
    if any(value <= 0 or value % 16 for value in size):
        raise AnimationError(f'size must be positive multiples of 16 px, got {size}')
    run = load_arm_run(bag, robot)
    times = frame_times(float(run.time[0]), float(run.time[-1]), fps, speed)
    positions = run.positions_at(times)
    trail = ArmModel(robot).kinematics.tool_position(positions)
    figure = ArmFigure(robot, run, size=size, view=view, trail=trail)
    palette: Callable[[npt.NDArray[np.uint8]], npt.NDArray[np.uint8]] = _unchanged
    if out.suffix.lower() == '.gif':   # the palette of the first and the last frame
        samples = []
        for index in (0, len(times) - 1):
            figure.show(float(times[index]), positions[index], index)
            samples.append(figure.render())
        palette = GifPalette(samples)
    out.parent.mkdir(parents=True, exist_ok=True)
    writer = _writer(out, fps)
    try:
        for index, (moment, q) in enumerate(zip(times, positions, strict=True)):
            figure.show(float(moment), q, index)
            writer.append_data(palette(figure.render()))
            if progress is not None:
                progress(index + 1, len(times))
    finally:
        writer.close()
    return Animation(path=out, frames=len(times), duration=run.duration, size=size)


def parse_view(text: str) -> tuple[float, float]:
    """'azimuth,elevation' in degrees (the human edge) -> (azimuth, elevation) deg."""
    parts = text.split(',')
    try:
        azimuth, elevation = (float(part) for part in parts)
    except ValueError:
        raise AnimationError(f'view must be azimuth,elevation in degrees, got {text!r}') from None
    if not all(map(math.isfinite, (azimuth, elevation))) or not -90.0 <= elevation <= 90.0:
        raise AnimationError(f'view: elevation must be in [-90, 90] deg, got {text!r}')
    return azimuth, elevation


def output_path(bag: pathlib.Path, out: pathlib.Path | None, several: bool) -> pathlib.Path:
    """out itself when it names a .gif/.mp4 file, else <out or .>/<bag name>.gif."""
    name = bag.stem if bag.is_file() else bag.name
    if out is None:
        return pathlib.Path(f'{name}.gif')
    if out.suffix.lower() in FORMATS:
        if several:
            raise AnimationError(f'{out} is one file; several bags need an output folder')
        return out
    if out.suffix and not out.is_dir():
        raise AnimationError(f'{out}: the file must end in {" or ".join(FORMATS)}')
    return out / f'{name}.gif'

