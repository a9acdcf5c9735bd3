"""The report's figures (8-17) from a bag alone: tracking error, joint trajectories, torque.

Pure Python (no rclpy); matplotlib's object API with the Agg canvas (no pyplot, no
display, no global state). Angles are plotted in degrees, torques in N m, time in s of
the recording's clock (simulation time in lockstep runs) from the first control tick.

Figures of one bag named <bag>:
- <bag>_tracking_error.png (report Figures 8, 11, 14): per joint, the true error
  q_d - q_true (plant) and the measured error q_d - q_measured (encoder), with the
  encoder's +-3 sigma band;
- <bag>_<joint>.png for each joint that moves (Figures 9, 10, 12, 13, 15, 16, 17):
  position, velocity and acceleration against time, desired (reference) vs measured
  (encoder reading, the controller's velocity estimate and its finite difference) vs true
  (plant state; acceleration by finite difference of the true velocity);
- <bag>_torque.png: per joint, the commanded torque and the applied torque (plant effort)
  with the joint-side limits +-tau_m G and a mark at every saturated step;
- <bag>_loads.png, when the bag has /plant/power: mechanical power tau qd and the
  cumulative positive and net work per joint, the force and the moment the arm exerts on
  the deck (/arm/base_wrench), and the manipulability |det J_reduced| of the true pose
  with the planner's warning threshold; the payload's time in the scoop (/plant/payload)
  shaded on every panel.

Topics read: /controller/state (reference, estimate, command) or else /planned_trajectory
(reference only), /plant/joint_states (true), /joint_states (measured), /plant/status
(saturation), /plant/power, /arm/base_wrench, /plant/payload (loads). A window (start, end)
s on the figures' time axis plots that part of the run alone, read from the bag's chunks in
it (the time axis still counts from the whole run's first control tick).
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
import math
import pathlib

import numpy as np
import numpy.typing as npt

from kapvik_common.cdr import NANOSECONDS
from kapvik_controller.reference import InterpolatedTrajectory
from kapvik_description import RobotDescription, load_description
from kapvik_recording import bag_reader

FloatArray = npt.NDArray[np.float64]
MOVING_THRESHOLD = 1e-4       # rad of reference travel below which a joint "holds"
DPI = 110
# the base wrench's components, as read_topics_series names nested fields
WRENCH_FIELDS = tuple(f'wrench.{part}.{axis}' for part in ('force', 'torque') for axis in 'xyz')
COLORS = {'desired': '#1f77b4', 'measured': '#ff7f0e', 'true': '#2ca02c', 'limit': '#d62728'}


# (start, end) s on the figures' time axis: a part of the run to plot
Window = tuple[float, float]
# s read beyond a window's ends in log time, which the recorder's clock may put some
# milliseconds after the stamps the window is cut by
WINDOW_MARGIN = 1.0


@dataclass(frozen=True)
class Curve:
    """One quantity per joint against time: time (N,), values (N, dof)."""

    time: FloatArray
    values: FloatArray


@dataclass(frozen=True)
class RunData:
    """Everything one bag holds for the figures, on a common time origin (s)."""

    name: str
    joint_names: tuple[str, ...]
    reference_position: Curve | None
    reference_velocity: Curve | None
    reference_acceleration: Curve | None
    true_position: Curve | None
    true_velocity: Curve | None
    true_effort: Curve | None
    measured_position: Curve | None
    estimated_velocity: Curve | None
    torque_command: Curve | None
    saturated: Curve | None
    origin: float = 0.0   # s of the recording's clock at time 0 of the curves
    window: Window | None = None   # the span read (s from the origin), else the whole bag

    def moving_joints(self) -> list[int]:
        reference = self.reference_position or self.true_position
        if reference is None:
            return []
        travel = np.nanmax(reference.values, axis=0) - np.nanmin(reference.values, axis=0)
        return [index for index, value in enumerate(travel) if value > MOVING_THRESHOLD]


# The topics a run's figures plot and their fields
PLOTTED_FIELDS: dict[str, tuple[str, ...]] = {
    '/controller/state': ('reference_position', 'reference_velocity',
                          'reference_acceleration', 'measured_position',
                          'estimated_velocity', 'torque_command'),
    '/plant/joint_states': ('position', 'velocity', 'effort'),
    '/joint_states': ('position',),
    '/plant/status': ('saturated',),
}


def load_run(bag: str | pathlib.Path, robot: RobotDescription,
             wanted: Collection[str] = tuple(PLOTTED_FIELDS),
             window: Window | None = None) -> RunData:
    """Read the plotted topics of a bag (those of `wanted` only: a figure that needs fewer
    curves reads less); missing topics leave their curves None. window: only the messages
    stamped in that span (s from the run's time 0, which stays where the whole run has it);
    the chunks of the bag outside it are not read."""
    bag = pathlib.Path(bag)
    info = bag_reader.bag_info(bag)
    topics = {topic.name for topic in info.topics if topic.message_count}
    names = robot.joint_names
    requests = {topic: fields for topic, fields in PLOTTED_FIELDS.items()
                if topic in topics and topic in wanted}
    pieces = []
    if '/controller/state' not in requests and '/planned_trajectory' in topics \
            and '/controller/state' in wanted:
        pieces = [_followed(item, robot.control.rate) for item in
                  bag_reader.read_trajectories(bag) if tuple(item.joint_names) == names]
    origin = _origin(bag, requests, pieces)   # before the reading: a window counts from it
    if origin is None:
        raise bag_reader.BagReadError(
            f'{bag}: nothing to plot (no /controller/state, /planned_trajectory, '
            '/plant/joint_states or /joint_states)')
    read = _read_window(bag, requests, names, origin, window)
    controller, plant, measured, status = (read.get(topic) for topic in PLOTTED_FIELDS)

    reference: dict[str, Curve | None] = {'position': None, 'velocity': None,
                                          'acceleration': None}
    if controller is not None:
        for key in reference:
            reference[key] = Curve(controller.stamp, controller[f'reference_{key}'])
    elif pieces:
        time = np.concatenate([piece[0] for piece in pieces])
        rows = np.ones(len(time), dtype=bool) if window is None else \
            (time >= origin + window[0]) & (time <= origin + window[1])
        for offset, key in enumerate(reference, start=1):
            if rows.any():
                reference[key] = Curve(time[rows], np.concatenate(
                    [piece[offset] for piece in pieces])[rows])
    if window is not None and not read and reference['position'] is None:
        raise bag_reader.BagReadError(
            f'{bag}: nothing to plot between {window[0]:g} s and {window[1]:g} s')

    def curve(series: bag_reader.TopicSeries | None, field: str) -> Curve | None:
        if series is None:
            return None
        return Curve(series.stamp - origin, series[field])

    def shifted(value: Curve | None) -> Curve | None:
        return None if value is None else Curve(value.time - origin, value.values)

    return RunData(
        name=bag.stem if bag.is_file() else bag.name, joint_names=names,
        reference_position=shifted(reference['position']),
        reference_velocity=shifted(reference['velocity']),
        reference_acceleration=shifted(reference['acceleration']),
        true_position=curve(plant, 'position'), true_velocity=curve(plant, 'velocity'),
        true_effort=curve(plant, 'effort'),
        measured_position=curve(measured, 'position') if measured is not None
        else curve(controller, 'measured_position'),
        estimated_velocity=curve(controller, 'estimated_velocity'),
        torque_command=curve(controller, 'torque_command'),
        saturated=curve(status, 'saturated'), origin=float(origin), window=window)


def _origin(bag: pathlib.Path, requests: Collection[str],
            pieces: Sequence[tuple[FloatArray, ...]]) -> float | None:
    """The run's time 0 (s), from the first message of each topic alone: the reference's
    start, else the first true or measured state (None: none of them)."""
    if '/controller/state' in requests:
        return bag_reader.first_stamp(bag, '/controller/state')
    if pieces:
        return float(pieces[0][0][0])
    starts = [bag_reader.first_stamp(bag, topic) for topic in
              ('/plant/joint_states', '/joint_states') if topic in requests]
    found = [start for start in starts if start is not None]
    return min(found) if found else None


def _read_window(bag: pathlib.Path, requests: Mapping[str, Sequence[str]],
                names: Sequence[str], origin: float, window: Window | None
                ) -> dict[str, bag_reader.TopicSeries]:
    """read_topics_series(), of the messages stamped within the window (s from origin)
    only, when there is one."""
    if window is None:
        return bag_reader.read_topics_series(bag, requests, names)
    start, end = origin + window[0], origin + window[1]     # either may be infinite
    low, high = start - WINDOW_MARGIN, end + WINDOW_MARGIN
    window_ns = (max(0, round(low * NANOSECONDS)) if math.isfinite(low) else 0,
                 max(0, round(high * NANOSECONDS)) if math.isfinite(high) else 2 ** 64)
    read = bag_reader.read_topics_series(bag, requests, names, window_ns)
    within = {topic: series.stamped_within(start, end) for topic, series in read.items()}
    return {topic: series for topic, series in within.items() if len(series)}


def _followed(trajectory: bag_reader.TrajectorySample, rate: float
              ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Time, position, velocity, acceleration of a published trajectory at the control
    rate, interpolated as the controller follows it (its points are only the knots)."""
    def given(values: FloatArray) -> FloatArray | None:
        return None if np.isnan(values).any() else values

    start = float(trajectory.time[0])
    follower = InterpolatedTrajectory(start, trajectory.time - start, trajectory.positions,
                                      given(trajectory.velocities),
                                      given(trajectory.accelerations))
    ticks = math.floor((trajectory.time[-1] - start) * rate + 1e-6)   # 0.19 * 100 = 18.99...
    time = start + np.arange(ticks + 1) / rate
    samples = [follower.sample(float(instant)) for instant in time]
    return (time, np.array([sample.positions for sample in samples]),
            np.array([sample.velocities for sample in samples]),
            np.array([sample.accelerations for sample in samples]))


def _at(curve: Curve, time: FloatArray, joint: int) -> FloatArray:
    """A curve's joint column interpolated at the given times (NaN outside its span)."""
    return np.interp(time, curve.time, curve.values[:, joint], left=np.nan, right=np.nan)


def _derivative(curve: Curve, joint: int) -> tuple[FloatArray, FloatArray]:
    """Finite-difference rate of one joint column (central differences)."""
    if len(curve.time) < 3:
        return curve.time, np.full(len(curve.time), np.nan)
    return curve.time, np.gradient(curve.values[:, joint], curve.time)


def _figure(rows: int, title: str, height_per_row: float = 2.1):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(10.0, 1.2 + height_per_row * rows), dpi=DPI,
                    layout='constrained')
    FigureCanvasAgg(figure)
    axes = figure.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    figure.suptitle(title, fontsize=13)
    for axis in axes:
        axis.grid(True, alpha=0.3)
    axes[-1].set_xlabel('time (s)')
    return figure, axes


def _save(figure, path: pathlib.Path) -> pathlib.Path:
    figure.savefig(path)
    return path


def plot_tracking_error(run: RunData, robot: RobotDescription, out_dir: pathlib.Path
                        ) -> pathlib.Path | None:
    if run.reference_position is None or (run.true_position is None
                                          and run.measured_position is None):
        return None
    reference = run.reference_position
    three_sigma = math.degrees(3.0 * robot.encoder_noise_stddev)
    figure, axes = _figure(len(run.joint_names), f'{run.name}: tracking error per joint')
    for joint, (axis, name) in enumerate(zip(axes, run.joint_names, strict=True)):
        if run.measured_position is not None:
            error = reference.values[:, joint] - _at(run.measured_position, reference.time,
                                                     joint)
            axis.plot(reference.time, np.degrees(error), color=COLORS['measured'], lw=0.6,
                      alpha=0.7, label='measured  q_d - q_enc')
        if run.true_position is not None:
            error = reference.values[:, joint] - _at(run.true_position, reference.time, joint)
            axis.plot(reference.time, np.degrees(error), color=COLORS['true'], lw=1.4,
                      label='true  q_d - q')
        for sign in (1.0, -1.0):
            axis.axhline(sign * three_sigma, color='0.4', ls='--', lw=0.8,
                         label='encoder ±3σ' if sign > 0 else None)
        axis.set_ylabel(f'{name}\nerror (deg)')
    axes[0].legend(loc='upper right', fontsize=8, ncol=3)
    return _save(figure, out_dir / f'{run.name}_tracking_error.png')


def plot_joint(run: RunData, joint: int, out_dir: pathlib.Path) -> pathlib.Path:
    name = run.joint_names[joint]
    figure, axes = _figure(3, f'{run.name}: {name} (joint {joint + 1}) trajectory')
    position_axis, velocity_axis, acceleration_axis = axes

    def desired(axis, curve: Curve | None) -> None:
        if curve is not None:
            axis.plot(curve.time, np.degrees(curve.values[:, joint]), color=COLORS['desired'],
                      lw=1.6, ls='--', label='desired')

    desired(position_axis, run.reference_position)
    if run.measured_position is not None:
        position_axis.plot(run.measured_position.time,
                           np.degrees(run.measured_position.values[:, joint]),
                           color=COLORS['measured'], lw=0.6, alpha=0.8, label='measured')
    if run.true_position is not None:
        position_axis.plot(run.true_position.time, np.degrees(run.true_position.values[:, joint]),
                           color=COLORS['true'], lw=1.0, label='true')
    position_axis.set_ylabel('position (deg)')

    desired(velocity_axis, run.reference_velocity)
    if run.estimated_velocity is not None:
        velocity_axis.plot(run.estimated_velocity.time,
                           np.degrees(run.estimated_velocity.values[:, joint]),
                           color=COLORS['measured'], lw=0.6, alpha=0.8, label='estimated')
    if run.true_velocity is not None:
        velocity_axis.plot(run.true_velocity.time, np.degrees(run.true_velocity.values[:, joint]),
                           color=COLORS['true'], lw=1.0, label='true')
    velocity_axis.set_ylabel('velocity (deg/s)')

    desired(acceleration_axis, run.reference_acceleration)
    scale_curves = []
    if run.reference_acceleration is not None:
        scale_curves.append(run.reference_acceleration.values[:, joint])
    if run.estimated_velocity is not None:
        time, rate = _derivative(run.estimated_velocity, joint)
        acceleration_axis.plot(time, np.degrees(rate), color=COLORS['measured'], lw=0.4,
                               alpha=0.4, label='d/dt estimated')
    if run.true_velocity is not None:
        time, rate = _derivative(run.true_velocity, joint)
        acceleration_axis.plot(time, np.degrees(rate), color=COLORS['true'], lw=1.0,
                               label='true (d/dt q̇)')
        scale_curves.append(rate)
    _limit_to(acceleration_axis, scale_curves)
    acceleration_axis.set_ylabel('acceleration (deg/s²)')
    for axis in axes:
        axis.legend(loc='upper right', fontsize=8, ncol=3)
    return _save(figure, out_dir / f'{run.name}_{name}.png')


def _limit_to(axis, curves: Sequence[FloatArray]) -> None:
    """Scale the y axis to the desired and true curves; the noisy estimate may clip."""
    finite = [np.degrees(values[np.isfinite(values)]) for values in curves]
    finite = [values for values in finite if values.size]
    if not finite:
        return
    low = min(float(np.percentile(values, 0.5)) for values in finite)
    high = max(float(np.percentile(values, 99.5)) for values in finite)
    # A constant acceleration (a blend) still gets a readable axis around it.
    span = max(high - low, 0.2 * max(abs(low), abs(high)), 1e-3)
    axis.set_ylim(low - 0.25 * span, high + 0.25 * span)
    axis.ticklabel_format(axis='y', useOffset=False)


def plot_torque(run: RunData, robot: RobotDescription, out_dir: pathlib.Path
                ) -> pathlib.Path | None:
    if run.torque_command is None and run.true_effort is None:
        return None
    figure, axes = _figure(len(run.joint_names), f'{run.name}: joint torques')
    for joint, (axis, name) in enumerate(zip(axes, run.joint_names, strict=True)):
        limit = float(robot.torque_limits[joint])
        if run.torque_command is not None:
            axis.plot(run.torque_command.time, run.torque_command.values[:, joint],
                      color=COLORS['desired'], lw=0.8, label='commanded')
        if run.true_effort is not None:
            axis.plot(run.true_effort.time, run.true_effort.values[:, joint],
                      color=COLORS['true'], lw=1.0, label='applied')
        for sign in (1.0, -1.0):
            axis.axhline(sign * limit, color=COLORS['limit'], ls='--', lw=0.9,
                         label=f'limit ±{limit:.1f} N m' if sign > 0 else None)
        if run.saturated is not None:
            hits = run.saturated.values[:, joint] > 0.5
            if np.any(hits) and run.true_effort is not None:
                marks = _at(run.true_effort, run.saturated.time[hits], joint)
                axis.plot(run.saturated.time[hits], marks, 'x', color=COLORS['limit'], ms=4,
                          label=f'saturated ({int(np.sum(hits))} steps)')
        axis.set_ylabel(f'{name}\ntorque (N m)')
        axis.legend(loc='upper right', fontsize=8, ncol=4)
    return _save(figure, out_dir / f'{run.name}_torque.png')


def _payload_spans(bag: pathlib.Path, origin: float) -> list[tuple[float, float]]:
    """(start, end) s of each stretch with the payload attached (end: inf while it stays)."""
    spans: list[tuple[float, float]] = []
    since: float | None = None
    for decoded in bag_reader.iter_decoded_messages(bag, ['/plant/payload']):
        message = decoded.message
        stamp = message.header.stamp.sec + message.header.stamp.nanosec / NANOSECONDS - origin
        if message.attached and since is None:
            since = stamp
        elif not message.attached and since is not None:
            spans.append((since, stamp))
            since = None
    if since is not None:
        spans.append((since, math.inf))
    return spans


def plot_loads(bag_path: str | pathlib.Path, run: RunData, robot: RobotDescription,
               out_dir: pathlib.Path) -> pathlib.Path | None:
    """Power and energy per joint, the loads on the deck, the manipulability."""
    from kapvik_dynamics.kinematics import Kinematics

    bag = pathlib.Path(bag_path)
    info = bag_reader.bag_info(bag)
    topics = {topic.name for topic in info.topics if topic.message_count}
    if '/plant/power' not in topics:
        return None
    names = robot.joint_names
    requests: dict[str, tuple[str, ...]] = {
        '/plant/power': ('power', 'positive_work', 'net_work')}
    if '/arm/base_wrench' in topics:
        requests['/arm/base_wrench'] = WRENCH_FIELDS
    series = _read_window(bag, requests, names, run.origin, run.window)   # one pass
    if '/plant/power' not in series:
        return None      # none in the window
    power = series['/plant/power']
    origin = run.origin
    time = power.stamp - origin
    rows = 5 if run.true_position is not None else 4
    figure, axes = _figure(rows, f'{run.name}: power, energy, loads on the deck')
    for joint, name in enumerate(names):
        color = f'C{joint}'
        axes[0].plot(time, power['power'][:, joint], color=color, lw=0.9, label=name)
        axes[1].plot(time, power['positive_work'][:, joint], color=color, lw=1.2,
                     label=f'{name} positive')
        axes[1].plot(time, power['net_work'][:, joint], color=color, lw=0.8, ls='--',
                     label=f'{name} net')
    axes[0].set_ylabel('power τ·q̇ (W)')
    axes[1].set_ylabel('work (J)')
    if '/arm/base_wrench' in series:
        wrench = series['/arm/base_wrench']
        wrench_time = wrench.stamp - origin
        force, moment = (np.column_stack([wrench[f'wrench.{part}.{axis}'] for axis in 'xyz'])
                         for part in ('force', 'torque'))
        for axis, values, unit in ((axes[2], force, 'force (N)'),
                                   (axes[3], moment, 'moment (N m)')):
            for index, component in enumerate('xyz'):
                axis.plot(wrench_time, values[:, index], color=f'C{index}', lw=0.9,
                          label=component)
            axis.plot(wrench_time, np.linalg.norm(values, axis=1), color='k', lw=1.2,
                      label='magnitude')
            axis.set_ylabel(f'on the deck\n{unit}')
    if run.true_position is not None:
        kinematics = Kinematics(robot)
        measure = np.asarray(kinematics.manipulability(run.true_position.values))
        axes[4].plot(run.true_position.time, measure, color='k', lw=1.0, label='|det J|')
        axes[4].axhline(robot.planning.manipulability_warning, color=COLORS['limit'], ls='--',
                        lw=0.9, label='warning threshold')
        axes[4].set_ylabel('manipulability (m³)')
    spans = _payload_spans(bag, origin) if '/plant/payload' in topics else []
    begin, end = float(time[0]), float(time[-1])
    shown = [(max(start, begin), min(stop, end)) for start, stop in spans
             if start < end and stop > begin]   # within what is plotted
    for axis in axes:
        for index, (start, stop) in enumerate(shown):
            axis.axvspan(start, stop, color='#8c564b', alpha=0.12,
                         label='payload in the scoop' if index == 0 else None)
        axis.legend(loc='upper right', fontsize=7, ncol=4)
    return _save(figure, out_dir / f'{run.name}_loads.png')


def plot_bag(bag_path: str | pathlib.Path, out_dir: str | pathlib.Path,
             robot: RobotDescription | None = None, window: Window | None = None
             ) -> list[pathlib.Path]:
    """Write the figure set of one bag into out_dir (window: of that span of the run
    alone, s on the figures' time axis); the PNG paths written."""
    robot = robot or load_description()
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    run = load_run(bag_path, robot, window=window)
    written = [plot_tracking_error(run, robot, out)]
    written += [plot_joint(run, joint, out) for joint in run.moving_joints()]
    written.append(plot_torque(run, robot, out))
    written.append(plot_loads(bag_path, run, robot, out))
    return [path for path in written if path is not None]
