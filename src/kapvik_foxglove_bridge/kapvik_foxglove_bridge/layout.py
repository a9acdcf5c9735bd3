"""The Foxglove layout of the Kapvik arm, built with foxglove-sdk's typed layout model.

config/kapvik.foxglove-layout.json is generated from it (`python -m
kapvik_foxglove_bridge.layout --write`; a test fails when the file is stale) and opened in
Foxglove with Layouts, Import from file. Panels:
- a 3D view of the arm: the URDF from /robot_description posed by /tf, in the world frame
  of the plant's /tf_static (world -> base_link -> arm_base: the rover's tilt on a slope),
  with the gravity arrow of /rover/gravity;
- the tracking error q_d - q_hat per joint and the commanded torque per joint
  (/controller/state), the applied torque (/plant/joint_states effort);
- the planner's state and progress (/planner/status).
Angles are plotted in rad (Foxglove shows what the messages hold; SI on the wire).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import pathlib
import sys

import foxglove.layouts as fl

LAYOUT_FILE = 'kapvik.foxglove-layout.json'
JOINTS = ('azimuth', 'shoulder', 'elbow', 'wrist')
COLORS = ('#1f77b4', '#ff7f0e', '#2ca02c', '#d62728')


def _per_joint(topic: str, field: str, label: str) -> list[fl.PlotSeries]:
    return [fl.PlotSeries(value=f'{topic}.{field}[{index}]', label=f'{joint} {label}',
                          color=color, timestamp_method='headerStamp')
            for index, (joint, color) in enumerate(zip(JOINTS, COLORS, strict=True))]


def _plot(title: str, series: list[fl.PlotSeries]) -> fl.PlotPanel:
    return fl.PlotPanel(title=title, config=fl.PlotConfig(paths=series, show_legend=True,
                                                          legend_display='top'))


def build_layout(base_frame: str = 'arm_base', world_frame: str = 'world') -> fl.Layout:
    arm = fl.ThreeDeePanel(title='arm', config=fl.ThreeDeeConfig(
        fixed_frame=world_frame, follow_tf=base_frame, follow_mode='follow-none',
        topics={'/robot_description': fl.BaseRendererUrdfTopicSettings(
            visible=True, control_mode='transforms'),
            '/rover/gravity': fl.BaseRendererRosMarkerTopicSettings(visible=True)}))
    tracking = _plot('tracking error q_d - q_hat (rad)',
                     _per_joint('/controller/state', 'position_error', 'error'))
    torques = _plot('joint torque (N m)',
                    _per_joint('/controller/state', 'torque_command', 'commanded')
                    + _per_joint('/plant/joint_states', 'effort', 'applied'))
    status = fl.StateTransitionsPanel(title='planner', config=fl.StateTransitionsConfig(
        paths=[fl.StateTransitionsSeries(value='/planner/status.state', label='state'),
               fl.StateTransitionsSeries(value='/planner/status.goal_configuration',
                                         label='goal')]))
    progress = _plot('planner progress (0..1)', [fl.PlotSeries(
        value='/planner/status.progress', label='progress', timestamp_method='headerStamp')])
    plots = fl.SplitContainer(direction='column', items=[
        fl.SplitItem(proportion=2, content=tracking), fl.SplitItem(proportion=2, content=torques),
        fl.SplitItem(proportion=1, content=status), fl.SplitItem(proportion=1, content=progress)])
    return fl.Layout(content=fl.SplitContainer(direction='row', items=[
        fl.SplitItem(proportion=1, content=arm), fl.SplitItem(proportion=1, content=plots)]))


def layout_text() -> str:
    """The layout file's text (deterministic)."""
    return build_layout().to_json() + '\n'


def layout_path() -> pathlib.Path:
    """The committed layout in the source tree (config/ beside the package)."""
    return pathlib.Path(__file__).resolve().parent.parent / 'config' / LAYOUT_FILE


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--write', action='store_true',
                        help=f'write config/{LAYOUT_FILE} (default: print it)')
    args = parser.parse_args(argv)
    if args.write:
        layout_path().write_text(layout_text())
        print(layout_path())
    else:
        sys.stdout.write(layout_text())
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
