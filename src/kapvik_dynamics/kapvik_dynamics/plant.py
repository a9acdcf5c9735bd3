"""The simulated Kapvik arm: forward dynamics integrated at a fixed step (1 kHz default).

Pure Python (no rclpy), SI units, radians. The plant keeps a friction mode: each joint is
either locked at rest (velocity exactly 0) or sliding with the kinetic friction of its
direction (eq. 17: G Tc+ or G Tc-). The mode changes only at events, so that a step in
between is smooth and costs four ABA calls. One step of length h:

1. Breakaway (stick-slip Coulomb friction). For the locked joints, the friction each must
   supply to stay at rest is r = tau - (M qdd + C qd + G) with the locked set held, i.e.
   tau - G - coupling. A joint stays at rest while G Tc- <= r <= G Tc+; beyond, the joint
   with the largest excess breaks away with the kinetic level in the sense of r, and the
   others are checked again. A resting joint therefore keeps velocity exactly 0 and its
   position bit for bit (no drift, no chatter) until the drive exceeds its friction level.
2. RK4 over h with the mode held: locked joints have qdd = 0 exactly, friction is constant,
   the dynamics are smooth within the step and RK4 keeps its 4th order (energy drift of
   ~1e-14 of the total over 10 s at h = 1 ms, tests/test_plant.py).
3. Sticking: a sliding joint whose velocity changed sign during the step has passed through
   rest: its velocity is set to exactly 0, it is locked, and step 1 decides next time
   whether it stays or reverses (a joint without friction has no sign to switch: it simply
   reverses).
4. Hard stops: a joint past a limit is clamped to it, its velocity zeroed, and it is
   locked; resting against a stop, it is held there while the drive pushes into the stop.

Commanded torque is saturated at robot.torque_limits (tau_m G efficiency); set_command
returns which joints were clipped and counts it. brake() holds the arm until the next
command (the plant node brakes when commands stop arriving).

Two shortcuts in advance(), both within one held command:
- Held arm (exact, always on): when every joint is locked and none breaks away, the next
  step would repeat the same breakaway test on the same q, qd = 0 and tau, so nothing can
  move before the command changes: the remaining steps of the advance are counted, not
  integrated (bit for bit what stepping them gives). Likewise while braked.
- Smooth step (opt-in, smooth_step = n h): a block of n steps is integrated by ONE RK4
  step of n h with the mode of its start held (locked joints: qdd = 0 exactly, as in the
  steps of h). The torque is held and the mode cannot change without an event, so the
  dynamics are smooth over the block and RK4 keeps its 4th order. The trial step is kept
  only when it is event-free:
  (a) the breakaway test at the block's start (the first step's own, reused) released no
      locked joint;
  (b) the same test at the trial's end state (its q and qd, the same held torque) still
      releases none;
  (c) no sliding joint with friction changed velocity sign (the sticking test);
  (d) no joint crossed a stop.
  Otherwise it is discarded and the block is integrated by steps of h as ever, so events
  keep the resolution h. Why (b): at held torque the friction a locked joint must supply,
  r = tau - (M qdd + C qd + G) with the locked set held, changes only through the sliding
  joints' q and qd, smoothly, and they change little over a block of this slow arm (the
  rotors, G^2 Jm = 40-100 kg m^2, keep its accelerations below ~1 rad/s^2). So r is
  taken to stay in the friction band over the block when it is in it at both ends, as
  (c) takes one velocity sign at both ends for no stop; a breakaway inside the block
  fails (b), and the fallback releases the joint at the same step of h as without the
  smooth step. The limit, like (c)'s: r leaving the band and coming back within one
  block would go unseen, where steps of h would release the joint.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import numpy as np
import numpy.typing as npt

from kapvik_description.model import RobotDescription
from kapvik_dynamics.dynamics import ArmDynamics, as_vector

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

STOWAGE = 'stowage'   # the named configuration the plant starts in by default


@dataclass(frozen=True)
class PlantStepReport:
    """What happened during one advance()."""

    saturated: BoolArray   # (dof,) the held command was clipped at the torque limit
    at_limit: BoolArray    # (dof,) the joint was against a hard stop at some step


class ArmPlant:
    """The arm's true state, advanced by whole fixed steps with a held torque command.

    dynamics: the model the plant integrates (default ArmDynamics(robot)); pass one with
    mass_scale / friction_scale to run the plant perturbed against the controller's
    nominal model. step: s, default 1 / robot.plant_rate. Integrator: classic RK4.
    smooth_step: s, a whole multiple n of step, or None (off): integrate event-free blocks
    of n steps with one RK4 step of n h (module docstring); with the control period (10 ms)
    a moving arm (every joint sliding, or some held by friction) costs one RK4 step and
    the event tests per tick instead of n steps.
    torque_gains: per joint, delivered / commanded torque (None: 1): a true gearbox
    efficiency other than the described one (kapvik_dynamics.mismatch). The command is
    clipped at the described limit (the motor's rated torque), then scaled.
    """

    def __init__(self, robot: RobotDescription, dynamics: ArmDynamics | None = None, *,
                 step: float | None = None, initial_positions: Any = None,
                 initial_velocities: Any = None, smooth_step: float | None = None,
                 torque_gains: Any = None) -> None:
        self.robot = robot
        self.dof = robot.dof
        self.dynamics = ArmDynamics(robot) if dynamics is None else dynamics
        if self.dynamics.dof != self.dof:
            raise ValueError(f'dynamics has {self.dynamics.dof} joints, the robot {self.dof}')
        self._kernel = self.dynamics.kernel
        step = 1.0 / robot.plant_rate if step is None else step
        if isinstance(step, bool) or not isinstance(step, (int, float)) \
                or not math.isfinite(step) or step <= 0.0:
            raise ValueError(f'step must be a finite number of seconds > 0, got {step!r}')
        self.step = float(step)
        self.lower = np.array(robot.lower_limits)
        self.upper = np.array(robot.upper_limits)
        self.torque_limits = np.array(robot.torque_limits)
        self._torque_gains = None if torque_gains is None else \
            as_vector(torque_gains, 'torque_gains', self.dof).copy()
        if self._torque_gains is not None and not np.all(self._torque_gains > 0.0):
            raise ValueError(f'torque_gains must be > 0, got {self._torque_gains.tolist()}')
        positions = robot.configuration(STOWAGE).positions if initial_positions is None \
            else initial_positions
        self._q = as_vector(positions, 'initial_positions', self.dof).copy()
        if not robot.within_limits(self._q):
            raise ValueError(f'initial_positions {self._q.tolist()} rad are outside the joint '
                             f'limits')
        self._q = np.clip(self._q, self.lower, self.upper)
        self._qd = np.zeros(self.dof) if initial_velocities is None else \
            as_vector(initial_velocities, 'initial_velocities', self.dof).copy()
        self._tau = np.zeros(self.dof)
        self._saturated = np.zeros(self.dof, dtype=bool)
        self._braked = False
        self._steps = 0             # time = _steps * step exactly, no accumulated rounding
        self._requested = 0.0       # s, the sum of the durations asked for
        self.saturation_count = 0   # commands with at least one joint clipped
        self._fine = self._rk4_constants(self.step)
        # the smooth step: blocks of _block steps (0: off), each one RK4 step of _smooth
        self.smooth_step, self._block = self._smooth_block_size(smooth_step)
        self._smooth = self._rk4_constants(self.step if self.smooth_step is None
                                           else self.smooth_step)
        # per-joint scalars for the stick-slip test (Python floats: 4 joints, no numpy calls)
        self._hold_positive = self._kernel.friction_positive.tolist()
        self._hold_negative = self._kernel.friction_negative.tolist()
        self._lower = self.lower.tolist()
        self._upper = self.upper.tolist()
        self._torque_limits = self.torque_limits.tolist()
        # the friction mode, changed only by events (breakaway, stop, hard stop, brake)
        self._set_mode([rate == 0.0 for rate in self._qd.tolist()],
                       self._kernel.coulomb(self._qd))

    # -- state -----------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated time, s."""
        return self._steps * self.step

    @property
    def positions(self) -> FloatArray:
        return self._q.copy()

    @property
    def velocities(self) -> FloatArray:
        return self._qd.copy()

    @property
    def applied_torque(self) -> FloatArray:
        """The torque the motors apply now, N m (the saturated command; 0 while braked)."""
        return self._tau.copy()

    @property
    def braked(self) -> bool:
        return self._braked

    # -- commands --------------------------------------------------------------------------
    def set_command(self, torque: Any) -> BoolArray:
        """Hold this joint torque (N m) from now on; returns which joints were saturated."""
        torque = as_vector(torque, 'torque', self.dof)
        if all(-limit <= value <= limit for value, limit
               in zip(torque.tolist(), self._torque_limits, strict=True)):
            saturated: BoolArray = np.zeros(self.dof, dtype=bool)
            self._tau = torque.copy()
        else:
            saturated = np.abs(torque) > self.torque_limits
            self.saturation_count += 1
            self._tau = np.clip(torque, -self.torque_limits, self.torque_limits)
        if self._torque_gains is not None:
            self._tau = self._tau * self._torque_gains
        self._tau_net = self._tau - self._friction
        self._saturated = saturated
        self._braked = False
        return saturated.copy()

    def set_dynamics(self, dynamics: ArmDynamics) -> None:
        """Integrate this model from the next step on (the tool picked up or let go of a
        payload). State, held command and friction mode are kept; the sliding joints'
        kinetic friction takes the new model's levels."""
        if dynamics.dof != self.dof:
            raise ValueError(f'dynamics has {dynamics.dof} joints, the robot {self.dof}')
        self.dynamics = dynamics
        self._kernel = dynamics.kernel
        self._hold_positive = self._kernel.friction_positive.tolist()
        self._hold_negative = self._kernel.friction_negative.tolist()
        friction = np.where(self._friction > 0.0, self._kernel.friction_positive,
                            np.where(self._friction < 0.0, self._kernel.friction_negative, 0.0))
        self._set_mode(list(self._locked), friction)

    def brake(self) -> None:
        """Hold the current position (velocity 0, motors off) until the next set_command."""
        self._braked = True
        self._qd = np.zeros(self.dof)
        self._tau = np.zeros(self.dof)
        self._saturated = np.zeros(self.dof, dtype=bool)
        self._set_mode([True] * self.dof, np.zeros(self.dof))

    def advance(self, duration: float) -> PlantStepReport:
        """Integrate the whole steps that fit in the time asked for so far, s.

        Durations accumulate: advancing 1.5 steps twice integrates 1 step, then 2.
        """
        if isinstance(duration, bool) or not isinstance(duration, (int, float)) \
                or not math.isfinite(duration) or duration < 0.0:
            raise ValueError(f'duration must be a finite number of seconds >= 0, got '
                             f'{duration!r}')
        self._requested += duration
        ratio = self._requested / self.step
        target = round(ratio) if abs(ratio - round(ratio)) < 1e-6 else math.floor(ratio)
        at_limit = self._at_limit()
        fine_until = self._steps   # a block whose trial step showed an event: fine up to here
        while self._steps < target and not self._braked:
            locked = len(self._locked_joints)
            acceleration = self._first_stage()
            if acceleration is None:
                # every joint locked and none breaks away: each further step would repeat
                # this test on the same q, qd = 0 and tau, so nothing moves before the
                # command changes (the steps are counted below)
                break
            # a block is tried when the breakaway test at its start released no joint
            # (the first stage's own test: no event at the block's start)
            if self._block and len(self._locked_joints) == locked \
                    and self._steps >= fine_until and target - self._steps >= self._block:
                if self._smooth_block(acceleration):
                    self._steps += self._block
                    continue
                # an event within the block: its steps of h resolve it as without the
                # smooth step (the first reuses this first stage: same q, qd, mode)
                fine_until = self._steps + self._block
            clamped = self._integrate_step(acceleration)
            if clamped is not None:
                at_limit |= clamped
            self._steps += 1
        # braked or held at rest: the steps left change nothing, time still passes
        self._steps = max(self._steps, target)
        return PlantStepReport(saturated=self._saturated.copy(), at_limit=at_limit)

    # -- one step --------------------------------------------------------------------------
    def _at_limit(self) -> BoolArray:
        if all(low < value < high for low, value, high
               in zip(self._lower, self._q.tolist(), self._upper, strict=True)):
            return np.zeros(self.dof, dtype=bool)   # the usual case, without array compares
        return (self._q <= self.lower) | (self._q >= self.upper)

    def _set_mode(self, locked: list[bool], friction: FloatArray) -> None:
        """Which joints are locked at rest and the kinetic friction of the sliding ones."""
        self._locked = locked
        self._locked_joints = [index for index, flag in enumerate(locked) if flag]
        self._friction = friction
        self._friction_list = friction.tolist()
        self._tau_net = self._tau - friction
        self._accelerate = self._kernel.accelerator(tuple(locked))

    def _lock(self, joints: BoolArray) -> None:
        friction = self._friction.copy()
        friction[joints] = 0.0
        self._set_mode([old or bool(new)
                        for old, new in zip(self._locked, joints, strict=True)], friction)

    def _rk4_constants(self, h: float) -> tuple[FloatArray, ...]:
        """The RK4 step constants h, h/2, h^2/4, h/6, h^2/6 as (dof,) arrays (array * array
        is cheaper than float * array)."""
        return tuple(np.full(self.dof, value) for value in (
            h, h / 2.0, h ** 2 / 4.0, h / 6.0, h ** 2 / 6.0))

    def _smooth_block_size(self, smooth_step: float | None) -> tuple[float | None, int]:
        """Validate smooth_step: (its length, s, as a whole number of steps; the block in
        steps, 0 when off). smooth_step == step is the fine step itself: no block."""
        if smooth_step is None:
            return None, 0
        if isinstance(smooth_step, bool) or not isinstance(smooth_step, (int, float)) \
                or not math.isfinite(smooth_step) or smooth_step <= 0.0:
            raise ValueError(f'smooth_step must be None or a finite number of seconds > 0, '
                             f'got {smooth_step!r}')
        ratio = smooth_step / self.step
        steps = round(ratio)
        if steps < 1 or abs(ratio - steps) > 1e-9 * ratio:
            raise ValueError(f'smooth_step must be a whole multiple of step = {self.step!r} s, '
                             f'got {smooth_step!r} s ({ratio:.6g} steps)')
        # its length from the whole number of steps: time stays _steps * step exactly
        return steps * self.step, steps if steps > 1 else 0

    def _first_stage(self) -> FloatArray | None:
        """The acceleration at the step's start, after the breakaway test; None when every
        joint is locked and stays locked (nothing moves)."""
        acceleration = self._accelerate(self._q, self._qd, self._tau_net)
        if self._locked_joints:
            acceleration = self._break_away(self._q, self._qd, acceleration)
            if len(self._locked_joints) == self.dof:
                return None
        return acceleration

    def _rk4(self, a1: FloatArray, constants: tuple[FloatArray, ...]
             ) -> tuple[FloatArray, FloatArray]:
        """(q, qd) after one RK4 step from the state, its first stage a1 given, with the
        mode (locked set, friction levels) and the torque held; constants from
        _rk4_constants(h) pick the step length h."""
        q, qd = self._q, self._qd
        accelerate, tau = self._accelerate, self._tau_net
        # classic RK4, its position stages and update multiplied out:
        # q3 = q + h/2 v2 = q + h/2 qd + h^2/4 a1,
        # q' = q + h/6 (qd + 2 v2 + 2 v3 + v4) = q + h qd + h^2/6 (a1 + a2 + a3)
        h, half, quarter_h2, sixth_h, sixth_h2 = constants
        q2 = q + half * qd
        a2 = accelerate(q2, qd + half * a1, tau)
        v3 = qd + half * a2
        a3 = accelerate(q2 + quarter_h2 * a1, v3, tau)
        a4 = accelerate(q + h * v3, qd + h * a3, tau)
        late = a2 + a3
        early = a1 + late
        return q + h * qd + sixth_h2 * early, qd + sixth_h * (early + late + a4)

    def _smooth_block(self, a1: FloatArray) -> bool:
        """Try one RK4 step of smooth_step over a block whose start released no locked
        joint (a1: its first stage, the locked set held); keep it (True) only when it is
        event-free, else leave the state as it was."""
        q_next, qd_next = self._rk4(a1, self._smooth)
        # no sliding joint with friction passed through rest (friction * qd < 0, the test
        # of _integrate_step) and no joint crossed a stop
        if self._passed_rest(qd_next) or not self._within_stops(q_next):
            return False
        # and friction still holds every locked joint at the block's end (their q and qd
        # = 0 are unchanged, bit for bit: qdd = 0 exactly): no breakaway, the mode holds
        if self._locked_joints and self._breaking_joint(
                q_next, qd_next, self._accelerate(q_next, qd_next, self._tau_net))[0] >= 0:
            return False
        self._q, self._qd = q_next, qd_next
        return True

    def _integrate_step(self, a1: FloatArray) -> BoolArray | None:
        """One step of h from its first stage a1 (_first_stage), then the events; returns
        the joints clamped at a stop (None when none was)."""
        q_next, qd_next = self._rk4(a1, self._fine)
        self._q, self._qd = q_next, qd_next
        # a sliding joint whose velocity changed sign passed through rest: it stops there
        # and the next step decides whether it sticks or reverses (friction * qd < 0 only
        # where there is friction to switch sign)
        if self._passed_rest(qd_next):
            stopped = self._friction * qd_next < 0.0
            qd_next[stopped] = 0.0
            self._lock(stopped)
        # hard stops
        if self._within_stops(q_next):
            return None
        outside = (q_next < self.lower) | (q_next > self.upper)
        np.clip(q_next, self.lower, self.upper, out=q_next)
        qd_next[outside] = 0.0
        self._lock(outside)
        return outside

    def _passed_rest(self, qd: FloatArray) -> bool:
        """A sliding joint with friction has velocity against its friction's sense
        (friction * qd < 0: it changed sign over the step). On Python floats: 4 joints."""
        return any(level * rate < 0.0 for level, rate
                   in zip(self._friction_list, qd.tolist(), strict=True))

    def _within_stops(self, q: FloatArray) -> bool:
        return all(low <= value <= high for low, value, high
                   in zip(self._lower, q.tolist(), self._upper, strict=True))

    def _breaking_joint(self, q: FloatArray, qd: FloatArray, acceleration: FloatArray
                        ) -> tuple[int, float]:
        """The breakaway test at (q, qd), acceleration: the one there with the locked set
        held. Returns the locked joint that friction cannot hold (the largest excess) and
        the kinetic level it breaks away with, or (-1, 0.0) when every locked joint holds."""
        # friction each locked joint must supply to stay at rest: tau - G - coupling
        needed = (self._tau - self._kernel.inverse_dynamics(q, qd, acceleration)).tolist()
        joint, worst, level = -1, 0.0, 0.0
        for index in self._locked_joints:
            drive = needed[index]
            positive, negative = self._hold_positive[index], self._hold_negative[index]
            # a joint resting against a stop is held there while pushed into it
            if drive > positive and float(q[index]) < self._upper[index]:
                excess, breakaway = drive - positive, positive
            elif drive < negative and float(q[index]) > self._lower[index]:
                excess, breakaway = negative - drive, negative
            else:
                continue
            if excess > worst:
                joint, worst, level = index, excess, breakaway
        return joint, level

    def _break_away(self, q: FloatArray, qd: FloatArray, acceleration: FloatArray
                    ) -> FloatArray:
        """Release the locked joints that friction cannot hold; the acceleration after."""
        while self._locked_joints:
            joint, level = self._breaking_joint(q, qd, acceleration)
            if joint < 0:
                break
            # the joint breaks away, with kinetic friction in the sense of its drive
            locked = self._locked.copy()
            locked[joint] = False
            friction = self._friction.copy()
            friction[joint] = level
            self._set_mode(locked, friction)
            acceleration = self._accelerate(q, qd, self._tau_net)
        return acceleration
