"""Cost of one control tick (estimator + computed torque) and of one encoder reading.

The controller runs at 100 Hz, so its budget is 10 ms; the target of 20 us per tick keeps
the whole law a negligible part of a lockstep period next to the messages. Rows:
- the tick in its usual regimes: all joints moving, some stuck at rest (the friction-aware
  modes cost a mass-matrix diagonal and the hold assist), and the worst case just after a
  mode change or a lost reading, when the estimator runs its exact covariance step. Each
  regime is replayed from one period of an arm that tracks a sine exactly (readings = the
  reference plus encoder noise), so that every timed tick is in the regime its row names:
  a fixed reading under a moving reference winds the disturbance up until the torque
  saturates, after ~1400 ticks, and the row would time the saturated path instead;
- the estimator's update alone, next to the finite difference it replaces;
- the encoder model's reading, next to the bare normal draw it is built on.
The baselines are measured in the same run: Pinocchio's rnea is the one Newton-Euler pass
inside a tick, the floor no computed-torque law in Python goes below.
"""

from __future__ import annotations

from collections.abc import Callable
import itertools
import math

import numpy as np

from benchmarks.common import Row, time_per_call
from kapvik_controller.control_law import ComputedTorqueController
from kapvik_controller.estimator import JointMode, JointStateEstimator
from kapvik_controller.reference import Reference
from kapvik_description import RobotDescription, load_description
from kapvik_dynamics.dynamics import ArmDynamics
from kapvik_encoder_sim.encoder_model import EncoderModel

TARGET_US = 20.0
WARM_UP_TICKS = 3000    # the estimator's covariance reaches its steady state
PERIOD_TICKS = 400      # of the replayed sine (4 s at 100 Hz)
AMPLITUDE = 0.05        # rad, of each moving joint's sine (peak speed 0.08 rad/s)


def _row(name: str, value: float, baseline_name: str | None = None,
         baseline: float | None = None, target: bool = True) -> Row:
    return Row(name=name, value=value, unit='us/call', baseline_name=baseline_name,
               baseline_value=baseline, target=f'< {TARGET_US:g} us' if target else None,
               met=value < TARGET_US if target else None)


def _controller(robot: RobotDescription) -> ComputedTorqueController:
    estimator = JointStateEstimator(robot.dof, 1.0 / robot.control.rate,
                                    robot.encoder_noise_stddev)
    return ComputedTorqueController(robot, ArmDynamics(robot), kp=robot.control.kp,
                                    kv=robot.control.kv, estimator=estimator)


def _tracking(controller: ComputedTorqueController, q: np.ndarray, sines: np.ndarray
              ) -> list[tuple[np.ndarray, Reference]]:
    """(reading, reference) at each tick of one period: joint j follows
    q_j + sines_j AMPLITUDE sin(w t) exactly (sines_j = 0: at rest); readings with encoder
    noise."""
    rng = np.random.default_rng(0)
    sigma = controller.estimator.position_noise_stddev
    omega = 2.0 * math.pi / (PERIOD_TICKS * controller.dt)
    amplitude = AMPLITUDE * sines
    ticks = []
    for tick in range(PERIOD_TICKS):
        phase = omega * tick * controller.dt + 0.3   # never exactly at a turning point
        arrays = (q + amplitude * math.sin(phase), amplitude * omega * math.cos(phase),
                  -amplitude * omega ** 2 * math.sin(phase))
        for array in arrays:
            array.setflags(write=False)
        ticks.append((arrays[0] + rng.normal(0.0, sigma, q.size), Reference(*arrays, True)))
    return ticks


def _replay(controller: ComputedTorqueController,
            ticks: list[tuple[np.ndarray, Reference]]) -> Callable[[], object]:
    """One tick per call, the period over and over; warmed up first."""
    cycle = itertools.cycle(ticks)
    for _ in range(WARM_UP_TICKS):
        controller.step(*next(cycle))
    return lambda: controller.step(*next(cycle))


def run() -> list[Row]:
    robot = load_description()
    q = np.array(robot.configuration('sample_transfer').positions)
    reading = q + 1e-5
    rows = []
    dynamics = ArmDynamics(robot)
    work = dynamics.kernel.pinocchio
    rnea_cost = None
    if work is not None:
        qd, qdd = np.full(robot.dof, 0.01), np.full(robot.dof, 1e-3)
        rnea_cost = time_per_call(lambda: work.pin.rnea(work.full, work.full_data, q, qd, qdd))
    baseline_name = None if rnea_cost is None else 'Pinocchio rnea'

    regimes = {   # each joint's sine, times AMPLITUDE (0: at rest)
        'all 4 joints moving': np.array([1.0, 1.0, 1.0, 1.0]),
        '2 moving, 2 stuck at rest': np.array([0.0, 1.0, -1.0, 0.0]),
    }
    for regime, sines in regimes.items():
        controller = _controller(robot)
        tick = _replay(controller, _tracking(controller, q, sines))
        rows.append(_row(f'control tick (estimator + law), {regime}', time_per_call(tick),
                         baseline_name, rnea_cost))

    # worst case: the exact covariance step, as right after a mode change or a dropout
    controller = _controller(robot)
    tick = _replay(controller, _tracking(controller, q, regimes['2 moving, 2 stuck at rest']))
    estimator = controller.estimator

    def exact_tick() -> None:
        estimator._all_converged = False   # what a mode change or a lost reading does
        tick()
    rows.append(_row('control tick, exact covariance step (mode change)',
                     time_per_call(exact_tick), baseline_name, rnea_cost))

    estimator = JointStateEstimator(robot.dof, 1.0 / robot.control.rate,
                                    robot.encoder_noise_stddev)
    modes = [int(JointMode.MOVING), int(JointMode.MOVING), int(JointMode.STUCK),
             int(JointMode.HELD)]
    acceleration = [1e-3] * robot.dof
    for _ in range(WARM_UP_TICKS):
        estimator.update(reading, acceleration, modes)
    previous = q.copy()
    rate = robot.control.rate
    rows.append(_row('estimator update alone (steady state, mixed modes)',
                     time_per_call(lambda: estimator.update(reading, acceleration, modes)),
                     'finite-difference velocity (numpy)',
                     time_per_call(lambda: (reading - previous) * rate)))

    encoder = EncoderModel(robot.encoder_noise_stddev, seed=1)
    generator = np.random.default_rng(1)
    rows.append(_row('encoder model: a reading of 4 joints, 3-sigma truncated',
                     time_per_call(lambda: encoder.measure(q)), 'numpy standard_normal(4)',
                     time_per_call(lambda: generator.standard_normal(4))))
    return rows


if __name__ == '__main__':
    for row in run():
        print(row)
