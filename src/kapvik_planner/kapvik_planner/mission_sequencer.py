"""The decisions of running a planned mission, one leg after another.

The planner node's run_mission action holds the ROS side (the goal handle, the wait for
the arm to rest, the motions, the plant's payload service); a MissionSequencer decides the
rest: whether a mission may start (check_mission_start), which leg is next, when it may
start (the arm at rest at its start), the payload event after it, the progress of the leg
and of the mission for the feedback, what each leg's end means for the mission, and every
message the result and the log carry.

Pure Python and numpy (no rclpy); seconds and radians.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
import numpy.typing as npt

from kapvik_description import RobotDescription
from kapvik_description.model import Mission
from kapvik_planner.missions import MissionPlan, PlannedLeg

FloatArray = npt.NDArray[np.float64]

SAME_POSITIONS = 1e-9   # rad: an arm held this close to a leg's start is at it

__all__ = ['LegRecord', 'MissionSequencer', 'check_mission_start']


def check_mission_start(robot: RobotDescription, name: str, duration_scale: float, *,
                        moving_to: str | None, resting_at: str | None, resting_reason: str,
                        payload_service_ready: bool) -> Mission:
    """The described mission, when it may start: nothing moving (moving_to: the goal of the
    running motion), the arm resting at the mission's start (resting_at, or why it is not
    at rest: resting_reason) and, for payload events, a sample to attach and the plant's
    payload service. Raises ValueError with the reason otherwise."""
    names = robot.mission_names
    if name not in names:
        raise ValueError(f'unknown mission {name!r}; known: {", ".join(names) or "none"}')
    if not (math.isfinite(duration_scale) and duration_scale > 0.0):
        raise ValueError(f'duration_scale must be a positive finite number, got '
                         f'{duration_scale}')
    if moving_to is not None:
        raise ValueError(f'busy: moving to {moving_to!r}')
    mission = robot.mission(name)
    if resting_at != mission.start:
        raise ValueError(f'the mission starts at {mission.start!r}; the arm is '
                         + (f'at {resting_at!r}' if resting_at
                            else f'not at rest there ({resting_reason})'))
    if any(leg.payload_event for leg in mission.legs):
        if robot.sample is None:
            raise ValueError('the mission has payload events but the description no '
                             '`payload` record')
        if not payload_service_ready:
            raise ValueError('no /plant/set_payload service for the payload events')
    return mission


@dataclass(frozen=True)
class LegRecord:
    """A leg that ran: its name, how long it took, its largest final error."""

    name: str
    duration: float       # s, from the start of its motion to its end
    final_error: float    # rad, largest |goal - mean reading| (inf: none measured)


class MissionSequencer:
    """One run of a planned mission: the current leg and the legs that have run."""

    def __init__(self, plan: MissionPlan) -> None:
        if not plan.legs:
            raise ValueError(f'mission {plan.mission.name!r} has no legs')
        self.plan = plan
        self.planned = plan.durations           # s per leg
        self.index = -1                         # the current leg; -1 before the first
        self.records: list[LegRecord] = []
        self.final_error: FloatArray | None = None   # rad per joint, of the last leg run

    @property
    def count(self) -> int:
        return len(self.plan.legs)

    @property
    def leg(self) -> PlannedLeg:
        """The current leg."""
        return self.plan.legs[max(self.index, 0)]

    def next_leg(self) -> PlannedLeg | None:
        """Make the next leg current and return it; None once every leg has run."""
        if self.index + 1 >= self.count:
            return None
        self.index += 1
        return self.leg

    @property
    def where(self) -> str:
        return f'leg {self.index + 1}/{self.count} ({self.leg.goal.label})'

    def may_start(self, resting_at: FloatArray | None) -> bool:
        """Whether the current leg may start with the arm resting at resting_at (rad; None:
        not at rest): at the leg's start positions."""
        return resting_at is not None and bool(np.allclose(
            resting_at, self.leg.goal.start_positions, rtol=0.0, atol=SAME_POSITIONS))

    def progress(self, elapsed: float) -> tuple[float, float]:
        """(leg, mission) progress, 0..1, elapsed s into the current leg's motion."""
        planned = self.planned[self.index]
        leg_progress = min(max(elapsed / planned, 0.0), 1.0) if planned > 0.0 else 1.0
        done = sum(self.planned[:self.index]) + leg_progress * planned
        total = sum(self.planned)
        return leg_progress, (min(done / total, 1.0) if total > 0.0 else 1.0)

    def canceled_before(self) -> str:
        return f'canceled before {self.where}'

    def not_at_start(self, reason: str) -> str:
        """The mission's end when the arm did not come to rest at the leg's start."""
        return (f'{self.where} failed: the arm is not at rest at {self.leg.goal.start!r} '
                f'({reason or "not at rest there"})')

    def start_failed(self, message: str) -> str:
        """The mission's end when the leg's motion was refused (message: why)."""
        return f'{self.where} failed: {message}'

    def leg_ended(self, *, success: bool, message: str, duration: float, error: FloatArray,
                  canceled: bool) -> str | None:
        """Record the current leg's end (message: its motion's, error: its final error per
        joint); the mission's end message, or None when the mission goes on."""
        self.records.append(LegRecord(
            name=self.leg.name, duration=duration,
            final_error=float(np.abs(error).max()) if error.size else math.inf))
        self.final_error = error
        if canceled:
            return f'canceled during {self.where}: {message}'
        if not success:
            return f'{self.where} failed: {message}'
        return None

    @property
    def payload_event(self) -> str | None:
        """'attach' or 'release' once the current leg has ended, else None."""
        return self.leg.goal.payload_event

    def payload_failed(self, failure: str) -> str:
        return f'{self.where}: payload {self.payload_event} failed: {failure}'

    def final_message(self) -> str:
        """The message of a mission whose every leg has run."""
        return (f'{self.count} legs done in {sum(record.duration for record in self.records):.1f}'
                f' s, largest final error {max(record.final_error for record in self.records):.3g}'
                ' rad')
