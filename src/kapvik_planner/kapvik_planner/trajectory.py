"""Multi-segment joint trajectories through via points (report section 6.1).

Every segment moves every joint with its own LSPB profile (lspb.py) from one via point to
the next in the segment's time; each joint starts and ends every segment at rest, as in
the report, so the arm stops at every via point and the joints of a segment start and stop
together. Sampling is exact (closed form) at any time and vectorised over arrays of times.

Knots (the sparse form /planned_trajectory carries): the via points and every blend start
and blend end of any joint. Between two consecutive knots every joint moves with a constant
acceleration (a quadratic in time), and a cubic Hermite through the positions and
velocities at both ends reproduces a quadratic exactly; so knot_points (positions and
velocities, no accelerations) is the whole trajectory for a follower that interpolates
cubically, as ros2_controllers' joint_trajectory_controller does when points give positions
and velocities. Accelerations are left out on purpose: an LSPB's acceleration jumps AT the
knots, so one acceleration per point cannot describe both sides, and a quintic through
(q, qd, qdd) would bend away from the LSPB. The follower's acceleration is the cubic's
second derivative: the interval's constant acceleration; at a knot time, that of the
interval that starts there (at the end: zero, at rest). sample() agrees at via points (the
next segment's first blend) and at blend ends (the cruise); at the instant a decelerating
blend starts, lspb's profile still reports the cruise (0), the follower the blend.

Pure Python and numpy; SI units and radians. Joint vectors are ordered as the joint names.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Protocol

import numpy as np
import numpy.typing as npt

from kapvik_description.arrays import read_only_array
from kapvik_planner.lspb import ArrayLike, InfeasibleSegment, blend_time, sample_profile

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
NanosecondArray = npt.NDArray[np.int64]
Samples = tuple[FloatArray, FloatArray, FloatArray]

UNITS = {'position': 'rad', 'velocity': 'rad/s', 'acceleration': 'rad/s^2', 'torque': 'N m'}
CONTINUITY_TOLERANCE = 1e-9   # rad: a splice must join at the same via point
# Knots closer than this (s) are one: a cubic over a shorter interval has the rounding of its
# positions divided by the interval squared as acceleration. Dropping a knot moves an
# acceleration switch by at most this much: an error of about jump * spacing * interval / 7
# (< 1e-7 rad for the arm's blends of ~0.01 rad/s^2 over tens of seconds).
MIN_KNOT_SPACING = 1e-6


class InfeasibleTrajectory(ValueError):
    """A trajectory that must not be run: which joint, which segment, needed vs available.

    quantity is 'acceleration' (eq. 18), 'position' (joint limits), 'velocity' (speed limit)
    or 'torque' (inverse dynamics against the actuator limit); needed and available are in
    the SI unit of the quantity (for a position: the value reached and the limit crossed).
    """

    def __init__(self, joint: str, segment: int, quantity: str, needed: float,
                 available: float, detail: str = ''):
        self.joint = joint
        self.segment = segment
        self.quantity = quantity
        self.needed = needed
        self.available = available
        unit = UNITS.get(quantity, '')
        super().__init__(
            f'infeasible trajectory: joint {joint}, segment {segment}: {quantity} needed '
            f'{needed:.6g} {unit}, available {available:.6g} {unit}'
            + (f' ({detail})' if detail else ''))


class Trajectory(Protocol):
    """What the planner node and the validation need of a reference trajectory."""

    @property
    def joint_names(self) -> tuple[str, ...]: ...

    @property
    def duration(self) -> float: ...

    @property
    def segment_boundaries(self) -> FloatArray: ...

    @property
    def knot_times(self) -> FloatArray: ...

    def sample(self, t: ArrayLike) -> Samples: ...


class SegmentedTrajectory(Trajectory, Protocol):
    """A trajectory at rest at each via point, with the peak speeds planning.check_feasibility
    checks (LspbTrajectory, time_optimal.TimeOptimalTrajectory)."""

    @property
    def dof(self) -> int: ...

    @property
    def segment_peak_velocities(self) -> FloatArray: ...

    def segment_index(self, t: ArrayLike) -> IntArray: ...


class ViaPointSegments:
    """The shape and timing of a trajectory through via points (n_points, dof), one segment
    between each two, from its segment boundaries (n_points,) s from 0: what LspbTrajectory
    and time_optimal.TimeOptimalTrajectory share."""

    via_points: FloatArray
    segment_boundaries: FloatArray

    @property
    def dof(self) -> int:
        return int(self.via_points.shape[1])

    @property
    def segment_count(self) -> int:
        return int(self.segment_boundaries.shape[0]) - 1

    @property
    def duration(self) -> float:
        """Total time, s."""
        return float(self.segment_boundaries[-1])

    @property
    def start(self) -> FloatArray:
        first: FloatArray = self.via_points[0]
        return first

    @property
    def goal(self) -> FloatArray:
        last: FloatArray = self.via_points[-1]
        return last

    def segment_index(self, t: ArrayLike) -> IntArray:
        """Segment of each time; a boundary belongs to the segment it starts."""
        index = np.searchsorted(self.segment_boundaries, np.asarray(t, dtype=float),
                                side='right') - 1
        return np.clip(index, 0, self.segment_count - 1)


@dataclass(frozen=True, eq=False)
class LspbTrajectory(ViaPointSegments):
    """Joint via points (n_points, dof) joined by LSPB segments of the given times.

    accelerations: magnitudes in rad/s^2, one per joint (dof,) for every segment, or one
    row per segment (n_segments, dof). Construction validates shapes, finiteness and eq. 18
    for every joint and segment (raising InfeasibleTrajectory naming both).
    """

    via_points: FloatArray        # rad, (n_points, dof)
    segment_times: FloatArray     # s, (n_segments,)
    accelerations: FloatArray     # rad/s^2, (n_segments, dof) after construction
    joint_names: tuple[str, ...] = ()
    blend_times: FloatArray = field(init=False)            # tc, s, (n_segments, dof)
    signed_accelerations: FloatArray = field(init=False)   # first blend of each, rad/s^2
    segment_boundaries: FloatArray = field(init=False)     # s, (n_segments + 1,), from 0

    def __post_init__(self) -> None:
        via_points = read_only_array(self.via_points)
        if via_points.ndim != 2 or via_points.shape[0] < 2 or via_points.shape[1] < 1:
            raise ValueError(f'via points must be an (n >= 2, dof) array, got shape '
                             f'{via_points.shape}')
        count, dof = via_points.shape
        times = read_only_array(self.segment_times)
        if times.shape != (count - 1,):
            raise ValueError(f'{count} via points need {count - 1} segment times, got shape '
                             f'{times.shape}')
        accelerations = np.array(self.accelerations, dtype=float)
        if accelerations.shape == (dof,):
            accelerations = np.tile(accelerations, (count - 1, 1))
        if accelerations.shape != (count - 1, dof):
            raise ValueError(f'accelerations must have shape ({dof},) or ({count - 1}, {dof}), '
                             f'got {accelerations.shape}')
        names = tuple(self.joint_names) or tuple(f'joint{index}' for index in range(dof))
        if len(names) != dof:
            raise ValueError(f'{dof} joints need {dof} joint names, got {len(names)}')
        if not np.all(np.isfinite(via_points)):
            raise ValueError('via points must be finite')
        for index, value in enumerate(times):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'segment time {index} must be a positive finite number, '
                                 f'got {value}')
        for (segment, joint), value in np.ndenumerate(accelerations):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'acceleration of joint {names[joint]} in segment {segment} '
                                 f'must be a positive finite number, got {value}')
        distances = np.diff(via_points, axis=0)
        blends = np.empty_like(distances)
        for (segment, joint), distance in np.ndenumerate(distances):
            try:
                blends[segment, joint] = blend_time(float(distance), float(times[segment]),
                                                    float(accelerations[segment, joint]))
            except InfeasibleSegment as error:
                raise InfeasibleTrajectory(
                    names[joint], segment, 'acceleration', error.needed, error.available,
                    f'eq. 18: moving {abs(distance):.6g} rad from via point {segment} to '
                    f'{segment + 1} in tf = {times[segment]:.6g} s') from None
        object.__setattr__(self, 'via_points', via_points)
        object.__setattr__(self, 'segment_times', times)
        object.__setattr__(self, 'accelerations', read_only_array(accelerations))
        object.__setattr__(self, 'joint_names', names)
        object.__setattr__(self, 'blend_times', read_only_array(blends))
        object.__setattr__(self, 'signed_accelerations',
                           read_only_array(np.sign(distances) * accelerations))
        object.__setattr__(self, 'segment_boundaries',
                           read_only_array(np.concatenate(([0.0], np.cumsum(times)))))

    # -- shape and timing ------------------------------------------------------------------
    @property
    def knot_times(self) -> FloatArray:
        """s: the via points and every blend start and end of any joint, sorted and unique.

        Between two consecutive knots every joint has a constant acceleration.
        """
        starts = self.segment_boundaries[:-1, None]
        blends = self.blend_times
        # a joint that holds (tc = 0) adds nothing but the boundaries themselves
        blend_ends = starts + blends
        blend_starts = starts + self.segment_times[:, None] - blends
        return read_only_array(np.unique(np.concatenate(
            (self.segment_boundaries, blend_ends.ravel(), blend_starts.ravel()))))

    # -- peaks -----------------------------------------------------------------------------
    @property
    def segment_peak_velocities(self) -> FloatArray:
        """Cruise speed |a| tc of each joint in each segment, rad/s, (n_segments, dof)."""
        return read_only_array(np.abs(self.signed_accelerations) * self.blend_times)

    @property
    def peak_velocities(self) -> FloatArray:
        """Largest speed of each joint over the trajectory, rad/s."""
        return read_only_array(self.segment_peak_velocities.max(axis=0))

    @property
    def peak_accelerations(self) -> FloatArray:
        """Largest |qdd| of each joint (its blend acceleration, 0 if it never moves), rad/s^2."""
        return read_only_array(np.abs(self.signed_accelerations).max(axis=0))

    # -- sampling --------------------------------------------------------------------------
    def sample(self, t: ArrayLike) -> Samples:
        """(q, qd, qdd) at time(s) t in s: (dof,) each for a scalar, (n, dof) for n times.

        Clamped: before 0 the start at rest, after the end the goal at rest.
        """
        times = _finite_times(t)
        flat = times.ravel()
        index = self.segment_index(flat)
        local = flat - self.segment_boundaries[index]
        q, qd, qdd = sample_profile(
            local[:, None], self.via_points[index], self.via_points[index + 1],
            self.segment_times[index][:, None], self.blend_times[index],
            self.signed_accelerations[index])
        before = flat < 0.0
        qdd[before] = 0.0   # sample_profile holds q0 with qd = 0 already
        shape = times.shape + (self.dof,)
        return q.reshape(shape), qd.reshape(shape), qdd.reshape(shape)


@dataclass(frozen=True, eq=False)
class SplicedTrajectory:
    """`lead` from its time lead_start up to lead_end, then `follow` (or rest if None).

    Used to replace a running motion cleanly: up to lead_end the values are lead's own;
    lead_end is a via point of lead, where it is at rest, and follow starts there at rest,
    so position and velocity stay continuous. Local time 0 is lead's time lead_start.
    """

    lead: Trajectory
    lead_start: float   # s, in lead's time
    lead_end: float     # s, in lead's time: one of its segment boundaries
    follow: Trajectory | None = None

    def __post_init__(self) -> None:
        if not (0.0 <= self.lead_start <= self.lead_end <= self.lead.duration):
            raise ValueError(f'splice times must satisfy 0 <= lead_start ({self.lead_start}) '
                             f'<= lead_end ({self.lead_end}) <= {self.lead.duration}')
        boundaries = self.lead.segment_boundaries
        if not np.any(np.isclose(boundaries, self.lead_end, rtol=0.0, atol=1e-9)):
            raise ValueError(f'lead_end {self.lead_end} s is not a via point of the lead '
                             f'trajectory (boundaries {boundaries.tolist()})')
        if self.follow is not None:
            if tuple(self.follow.joint_names) != tuple(self.lead.joint_names):
                raise ValueError('lead and follow trajectories must have the same joints')
            joint_at, _, _ = self.lead.sample(self.lead_end)
            follow_start, _, _ = self.follow.sample(0.0)
            gap = float(np.max(np.abs(joint_at - follow_start)))
            if gap > CONTINUITY_TOLERANCE:
                raise ValueError(f'follow must start where lead rests at {self.lead_end} s; '
                                 f'they are {gap:.3g} rad apart')

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(self.lead.joint_names)

    @property
    def lead_duration(self) -> float:
        return self.lead_end - self.lead_start

    @property
    def duration(self) -> float:
        return self.lead_duration + (0.0 if self.follow is None else self.follow.duration)

    @property
    def goal(self) -> FloatArray:
        return self.sample(self.duration)[0]

    @property
    def segment_boundaries(self) -> FloatArray:
        """0, the lead's via points still ahead, then the follow's (all in local time)."""
        lead = self.lead.segment_boundaries
        ahead = lead[(lead > self.lead_start) & (lead <= self.lead_end)] - self.lead_start
        parts = [np.array([0.0]), ahead]
        if self.follow is not None:
            parts.append(self.follow.segment_boundaries[1:] + self.lead_duration)
        return read_only_array(np.unique(np.concatenate(parts)))

    @property
    def knot_times(self) -> FloatArray:
        """0, the lead's knots still ahead, then the follow's (all in local time)."""
        lead = self.lead.knot_times
        ahead = lead[(lead > self.lead_start) & (lead <= self.lead_end)] - self.lead_start
        parts = [np.array([0.0]), ahead, np.array([self.lead_duration])]
        if self.follow is not None:
            parts.append(self.follow.knot_times[1:] + self.lead_duration)
        return read_only_array(np.unique(np.concatenate(parts)))

    def sample(self, t: ArrayLike) -> Samples:
        """(q, qd, qdd) at local time(s) t in s; before 0 the state at 0, after the end rest."""
        times = np.maximum(_finite_times(t), 0.0)
        in_lead = times < self.lead_duration
        lead = self.lead.sample(self.lead_start + np.minimum(times, self.lead_duration))
        if self.follow is None:
            # after lead_end the lead trajectory rests at its via point
            via_point = np.broadcast_to(self.lead.sample(self.lead_end)[0], lead[0].shape)
            rest = (via_point, np.zeros_like(via_point), np.zeros_like(via_point))
        else:
            rest = self.follow.sample(np.maximum(times - self.lead_duration, 0.0))
        mask = in_lead[..., None]
        q, qd, qdd = (np.where(mask, before, after)
                      for before, after in zip(lead, rest, strict=True))
        return q, qd, qdd


def knot_points(trajectory: Trajectory
                ) -> tuple[NanosecondArray, FloatArray, FloatArray]:
    """The sparse form of a trajectory: (times in ns, q, qd) at its knots.

    Times are whole nanoseconds from the start, as a JointTrajectoryPoint's time_from_start
    carries them, and q, qd are sampled at exactly those times: the point a follower reads
    is the trajectory's own state at the time it reads, not at a time up to 0.5 ns away
    (which would put the velocity times 0.5 ns into every position). A joint at rest at a
    knot's exact time is published exactly at rest there (its exact position, velocity 0):
    the control law tells a resting joint by a reference velocity of exactly zero, so a
    hold must stay exactly still between its knots, not creep at 1e-17 rad/s. Knots closer
    than MIN_KNOT_SPACING to the one before are left out; the end is always kept.
    """
    exact = np.unique(np.asarray(trajectory.knot_times, dtype=float))
    rounded = np.round(exact * 1e9).astype(np.int64).tolist()
    spacing = round(MIN_KNOT_SPACING * 1e9)
    kept = [0]
    for index in range(1, len(rounded) - 1):
        if rounded[index] - rounded[kept[-1]] >= spacing:
            kept.append(index)
    if len(rounded) > 1:
        if rounded[-1] - rounded[kept[-1]] < spacing and len(kept) > 1:
            kept.pop()   # the end replaces a knot just before it
        kept.append(len(rounded) - 1)
    times_ns = np.array([rounded[index] for index in kept], dtype=np.int64)
    q, qd, _ = trajectory.sample(times_ns / 1e9)   # / 1e9: 31e9 ns is 31.0 s exactly
    q_exact, qd_exact, _ = trajectory.sample(exact[kept])
    at_rest = qd_exact == 0.0
    return times_ns, np.where(at_rest, q_exact, q), np.where(at_rest, 0.0, qd)


def sample_times(duration: float, rate: float) -> FloatArray:
    """0, 1/rate, 2/rate, ... and the end itself (appended when it is off the grid), s."""
    if not (math.isfinite(rate) and rate > 0.0):
        raise ValueError(f'sample rate must be a positive finite number, got {rate}')
    count = int(math.floor(duration * rate + 1e-9))
    times = np.arange(count + 1) / rate
    if times[-1] < duration - 1e-12:
        times = np.append(times, duration)
    return times


def sample_at_rate(trajectory: Trajectory, rate: float) -> tuple[FloatArray, Samples]:
    """sample_times(duration, rate) and (q, qd, qdd) at them."""
    times = sample_times(trajectory.duration, rate)
    return times, trajectory.sample(times)


def _finite_times(t: ArrayLike) -> FloatArray:
    times = np.asarray(t, dtype=float)
    if not np.all(np.isfinite(times)):
        raise ValueError('sample times must be finite')
    return times
