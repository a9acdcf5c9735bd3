"""Clearance of the arm against its scene along a sampled path (brief sec. 8).

Pure Python and numpy, SI units, the arm base frame. The bodies checked:

- each link with a structural tube, as a capsule of the tube's outer radius along the
  segment between its frame origin and the next one (points every `sample_spacing` along
  it, each a ball of the tube radius);
- the scoop, as a ball of `scoop_radius` about the tool point. The last tube ends in the
  scoop (the tool point is the wrist axis here): its points inside the scoop's ball count
  as the scoop.

The obstacles: the ground plane, the deck box and the sample container box (the scoop
tips the sample out from above its opening, it does not enter it). A body collides when it
reaches into an obstacle deeper than CONTACT_TOLERANCE: resting on it is contact, not
collision (stowage lays the scoop on the deck plane, sample_retrieval puts it on the
ground). Only the scoop may touch the ground, and only on a leg from or to a
configuration listed in clearance.scoop_on_ground (the retrieval and scoop legs).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

import numpy as np
import numpy.typing as npt

from kapvik_description.model import Box, RobotDescription
from kapvik_dynamics.kinematics import Kinematics

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

SCOOP = 'scoop'
GROUND, DECK, CONTAINER = 'ground', 'deck', 'container'
# m: penetration below this is contact (the report's poses reproduce its targets to 0.1 mm)
CONTACT_TOLERANCE = 1e-4


class ClearanceError(ValueError):
    """A path runs a body into an obstacle; the message names body, time and obstacle."""

    def __init__(self, collision: Collision) -> None:
        super().__init__(collision.message)
        self.collision = collision


@dataclass(frozen=True)
class Collision:
    """The first sample at which a body reaches into an obstacle, and how deep it gets."""

    body: str            # a link name, or 'scoop'
    obstacle: str        # 'ground', 'deck' or 'container'
    time: float          # s, first sample in collision
    depth: float         # m, deepest penetration along the path
    point: tuple[float, float, float]   # m, the body's deepest point at `time`

    @property
    def message(self) -> str:
        x, y, z = self.point
        return (f'{self.body} hits the {self.obstacle} at t = {self.time:.2f} s, at '
                f'({x:.3f}, {y:.3f}, {z:.3f}) m, up to {1000.0 * self.depth:.1f} mm deep')


@dataclass(frozen=True)
class ClearanceReport:
    """Smallest clearance per (body, obstacle) over the path, and the collisions."""

    clearances: dict[tuple[str, str], float]   # m, negative: penetration
    collisions: tuple[Collision, ...]

    @property
    def clear(self) -> bool:
        return not self.collisions

    @property
    def minimum(self) -> float:
        """m, the smallest clearance of any body to any obstacle it must keep off."""
        return min(self.clearances.values())


@dataclass(frozen=True)
class _Tube:
    link: str
    frame: int      # index into Kinematics.frame_poses: the tube starts at this frame's origin
    radius: float   # m
    fractions: FloatArray   # (P,) positions along the segment, 0 at the start, 1 at the end


def _box_distance(points: FloatArray, box: Box) -> FloatArray:
    """Signed distance (..., 3) -> (...) of points to an axis-aligned box: < 0 inside."""
    squared = np.zeros(points.shape[:-1])
    depth = np.full(points.shape[:-1], np.inf)
    for axis in range(3):
        coordinate = points[..., axis]
        below, above = box.lower[axis] - coordinate, coordinate - box.upper[axis]
        gap = np.maximum(np.maximum(below, above), 0.0)
        squared += gap * gap
        np.minimum(depth, -np.maximum(below, above), out=depth)   # > 0 on every axis: inside
    return np.where(depth > 0.0, -depth, np.sqrt(squared))


def _near_box(start: FloatArray, end: FloatArray, box: Box, reach: float) -> BoolArray:
    """(N,) True where the segments' bounding boxes grown by reach overlap the box."""
    low, high = np.minimum(start, end) - reach, np.maximum(start, end) + reach
    overlap: BoolArray = np.all((low <= np.array(box.upper)) & (high >= np.array(box.lower)),
                                axis=-1)
    return overlap


class ClearanceChecker:
    """Checks sampled joint paths of one robot against its scene."""

    def __init__(self, robot: RobotDescription, kinematics: Kinematics | None = None) -> None:
        if robot.scene is None or robot.clearance is None:
            raise ValueError('the description has no `scene` or no `clearance` record: '
                             'there is nothing to check clearance against')
        self.robot = robot
        self.scene = robot.scene
        self.settings = robot.clearance
        self.kinematics = Kinematics(robot) if kinematics is None else kinematics
        self.tubes: list[_Tube] = []
        for index, joint in enumerate(robot.joints[:-1]):
            if joint.tube is None:
                continue
            length = robot.joints[index + 1].mdh.a
            count = max(2, math.ceil(length / self.settings.sample_spacing) + 1)
            self.tubes.append(_Tube(link=joint.child_link, frame=index,
                                    radius=joint.tube.outer_radius,
                                    fractions=np.linspace(0.0, 1.0, count)))
        self.obstacles: dict[str, Box] = {DECK: self.scene.deck,
                                          CONTAINER: self.scene.container}

    def scoop_may_touch_ground(self, start: str, goal: str) -> bool:
        """True on a leg from or to a configuration with the scoop on the ground."""
        return start in self.settings.scoop_on_ground or goal in self.settings.scoop_on_ground

    def check(self, times: Sequence[float] | FloatArray, positions: FloatArray, *,
              scoop_may_touch_ground: bool = False) -> ClearanceReport:
        """Clearance of every body along the path positions (N, dof) at times (N,) s."""
        times = np.asarray(times, dtype=float)
        positions = np.asarray(positions, dtype=float)
        if positions.ndim != 2 or positions.shape[1] != self.robot.dof \
                or times.shape != (positions.shape[0],) or times.size == 0:
            raise ValueError(f'positions must be (N, {self.robot.dof}) and times (N,), got '
                             f'{positions.shape} and {times.shape}')
        if not (np.all(np.isfinite(positions)) and np.all(np.isfinite(times))):
            raise ValueError('times and positions must be finite')
        poses = self.kinematics.frame_poses(positions)        # (N, 5, 4, 4)
        origins = poses[:, :, :3, 3]
        scoop_centre = origins[:, -1]                          # (N, 3) the tool point
        scoop_radius = self.settings.scoop_radius
        clearances: dict[tuple[str, str], float] = {}
        collisions: list[Collision] = []

        def record(body: str, obstacle: str, points: FloatArray, clearance: FloatArray) -> None:
            """points (N, P, 3) and their clearance (N, P); NaN marks points not checked."""
            if np.all(np.isnan(clearance)):
                return
            worst_per_sample = np.nanmin(clearance, axis=1)
            clearances[(body, obstacle)] = float(np.nanmin(worst_per_sample))
            bad = np.flatnonzero(worst_per_sample < -CONTACT_TOLERANCE)
            if bad.size:
                first = int(bad[0])
                deepest = int(np.nanargmin(clearance[first]))
                point = points[first, deepest]
                collisions.append(Collision(
                    body=body, obstacle=obstacle, time=float(times[first]),
                    depth=float(-worst_per_sample.min()),
                    point=(float(point[0]), float(point[1]), float(point[2]))))

        ground = self.scene.ground.height
        for tube in self.tubes:
            start, end = origins[:, tube.frame], origins[:, tube.frame + 1]
            points = start[:, None, :] + tube.fractions[None, :, None] \
                * (end - start)[:, None, :]                    # (N, P, 3)
            # the tube's end inside the scoop's ball is the scoop's
            # (the distance by einsum: np.linalg.norm's general path is several times slower)
            offset = points - scoop_centre[:, None, :]
            in_scoop = np.sqrt(np.einsum('npk,npk->np', offset, offset)) < scoop_radius
            ground_clearance = points[..., 2] - tube.radius - ground
            record(tube.link, GROUND, points, np.where(in_scoop, np.nan, ground_clearance))
            for name, box in self.obstacles.items():
                # only the samples whose tube comes near the box need its points measured
                near = _near_box(start, end, box, tube.radius + CONTACT_TOLERANCE)
                box_clearance = np.full(in_scoop.shape, np.inf)
                box_clearance[near] = _box_distance(points[near], box) - tube.radius
                record(tube.link, name, points, np.where(in_scoop, np.nan, box_clearance))
        scoop_points = scoop_centre[:, None, :]
        if not scoop_may_touch_ground:
            record(SCOOP, GROUND, scoop_points, scoop_points[..., 2] - scoop_radius - ground)
        for name, box in self.obstacles.items():
            record(SCOOP, name, scoop_points, _box_distance(scoop_points, box) - scoop_radius)
        collisions.sort(key=lambda collision: collision.time)
        return ClearanceReport(clearances=clearances, collisions=tuple(collisions))

    def require_clear(self, times: Sequence[float] | FloatArray, positions: FloatArray, *,
                      scoop_may_touch_ground: bool = False, what: str = '') -> ClearanceReport:
        """check(), raising ClearanceError for the earliest collision (message prefixed by
        `what`, e.g. the route's name)."""
        report = self.check(times, positions, scoop_may_touch_ground=scoop_may_touch_ground)
        if report.collisions:
            first = report.collisions[0]
            error = ClearanceError(first)
            if what:
                error.args = (f'{what}: {first.message}',)
            raise error
        return report
