"""The Foxglove bridge's cost: nothing without a client, and per message with one.

- The lockstep graph (one process, the bus) with the bridge and no client against the same
  graph without the bridge, in alternating runs (the machine is shared), median of each:
  the bridge must cost less than 5 % of the real-time factor (it only discovers topics).
- The same graph with one client subscribed to every channel: the real-time factor, and
  from it the wall time the bridge adds per forwarded message.
- One forwarded message (a JointState, CDR passed through to a subscribed client) against
  the recorder's work per message (BagWriter.write of the same bytes), in this process.
"""

from __future__ import annotations

import asyncio
from collections.abc import Sequence
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any

from benchmarks.common import Row, time_per_call

PAIRS = 3               # graph runs with and without the bridge, alternating
IDLE_COST_LIMIT = 0.95  # bridge on, no client: at least this fraction of the bridge-off factor
SUBPROTOCOL = 'foxglove.sdk.v1'

GRAPH_PROCESS = """
import json, sys
sys.path.insert(0, {root!r})
from kapvik_bringup.sim import SimOptions, run_scenario
from kapvik_description import load_description
robot = load_description()
result = run_scenario(robot, robot.scenario('stowage_to_navigation'),
                      SimOptions(seed=1, foxglove_port={port!r}))
if not result.success:
    raise SystemExit(result.message)
print(json.dumps({{'rtf': result.metrics.real_time_factor,
                  'sim': result.metrics.sim_duration}}))
"""


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return int(probe.getsockname()[1])


class CountingClient:
    """A Foxglove client in a thread: subscribes to every channel advertised, counts frames."""

    def __init__(self, port: int, topics: Sequence[str] | None = None) -> None:
        self.port = port
        self.topics = topics
        self.frames = 0
        self.subscribed: set[str] = set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=lambda: asyncio.run(self._run()), daemon=True)
        self._thread.start()

    async def _run(self) -> None:
        import websockets
        from websockets.typing import Subprotocol

        deadline = time.monotonic() + 60.0
        while True:
            try:
                connection = await websockets.connect(
                    f'ws://127.0.0.1:{self.port}', subprotocols=[Subprotocol(SUBPROTOCOL)],
                    max_size=None)
                break
            except OSError:
                if self._stop.is_set() or time.monotonic() > deadline:
                    return
                await asyncio.sleep(0.05)
        async with connection:
            while not self._stop.is_set():
                try:
                    frame = await asyncio.wait_for(connection.recv(), 0.1)
                except TimeoutError:
                    continue
                except websockets.ConnectionClosed:
                    return
                if isinstance(frame, bytes):
                    self.frames += 1
                    continue
                message = json.loads(frame)
                if message['op'] != 'advertise':
                    continue
                wanted = [channel for channel in message['channels']
                          if self.topics is None or channel['topic'] in self.topics]
                self.subscribed.update(channel['topic'] for channel in wanted)
                await connection.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                    {'id': channel['id'], 'channelId': channel['id']} for channel in wanted]}))

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=10.0)


def graph_run(port: int | None, client: bool = False) -> tuple[float, float, int]:
    """(real-time factor, simulated s, frames a client received) of one graph run in a
    fresh process, with the bridge on port (None: no bridge)."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    watcher = CountingClient(port) if client and port is not None else None
    try:
        result = subprocess.run([sys.executable, '-c', GRAPH_PROCESS.format(root=root,
                                                                            port=port)],
                                stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                stderr=subprocess.DEVNULL, text=True, timeout=900,
                                check=False)
    finally:
        if watcher is not None:
            watcher.stop()
    lines = result.stdout.split('\n')
    if result.returncode != 0 or not lines:
        raise RuntimeError(f'benchmark run failed (exit {result.returncode})')
    values = json.loads([line for line in lines if line.startswith('{')][-1])
    return values['rtf'], values['sim'], 0 if watcher is None else watcher.frames


def graph_rows(pairs: int = PAIRS) -> list[Row]:
    factors: dict[bool, list[float]] = {True: [], False: []}
    for index in range(pairs):
        for bridge in (True, False) if index % 2 == 0 else (False, True):
            factors[bridge].append(graph_run(free_port() if bridge else None)[0])
    idle, off = statistics.median(factors[True]), statistics.median(factors[False])
    watched, simulated, frames = graph_run(free_port(), client=True)
    # wall s per simulated s is 1 / factor: the difference, spread over the frames sent
    added = simulated * (1.0 / watched - 1.0 / off) / max(frames, 1) * 1e6
    return [
        Row(name=f'lockstep graph, bridge on, no client, median of {pairs}', value=idle,
            unit='x real time', baseline_name='the same graph without the bridge',
            baseline_value=off, target=f'ratio >= {IDLE_COST_LIMIT:g}',
            met=idle >= IDLE_COST_LIMIT * off),
        Row(name=f'lockstep graph, bridge on, one client on every channel ({frames} msgs)',
            value=watched, unit='x real time', baseline_name='the same graph without the bridge',
            baseline_value=off),
        Row(name='  wall time the bridge adds per forwarded message, in the graph',
            value=added, unit='us/msg'),
    ]


def joint_state_bytes(robot: Any) -> bytes:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    return bytes(serialize_message(JointState(
        name=list(robot.joint_names), position=[0.1] * robot.dof, velocity=[0.0] * robot.dof,
        effort=[0.5] * robot.dof)))


def forward_row() -> Row:
    """One forwarded JointState with one subscribed client, vs the recorder's bag write."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from kapvik_description import load_description
    from kapvik_foxglove_bridge.bridge_node import FoxgloveBridgeNode
    from kapvik_recording.bag_writer import BagWriter, QosProfile

    robot = load_description()
    data = joint_state_bytes(robot)
    context = Context()
    rclpy.init(context=context)
    bridge = FoxgloveBridgeNode(context=context, parameter_overrides=[
        Parameter('port', value=0)])
    try:
        from sensor_msgs.msg import JointState

        publisher = rclpy.create_node('bench_source', context=context).create_publisher(
            JointState, '/joint_states', 10)
        bridge.discover()
        client = CountingClient(bridge.port, topics=['/joint_states'])
        deadline = time.monotonic() + 30.0
        while not bridge.subscribers.count('/joint_states'):
            bridge.apply_requests()
            time.sleep(0.01)
            if time.monotonic() > deadline:
                raise RuntimeError('the client did not subscribe')
        channel = bridge._channels['/joint_states']
        ours = time_per_call(lambda: bridge._forward(channel, True, None, data))
        client.stop()
        del publisher
    finally:
        bridge.destroy_node()
        rclpy.try_shutdown(context=context)
    with tempfile.TemporaryDirectory() as folder:
        writer = BagWriter(os.path.join(folder, 'bench'))
        writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState', [QosProfile()])
        stamp = [0]

        def write() -> None:
            stamp[0] += 1
            writer.write('/joint_states', data, stamp[0], stamp[0])

        baseline = time_per_call(write)
        writer.close()
    return Row(name='bridge: forward one JointState to one client', value=ours,
               unit='us/msg', baseline_name='recorder: BagWriter.write of the same bytes',
               baseline_value=baseline)


def run() -> list[Row]:
    return [forward_row(), *graph_rows()]


if __name__ == '__main__':
    for row in run():
        print(row)
