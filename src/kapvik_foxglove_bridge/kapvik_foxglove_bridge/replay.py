"""`kapvik replay BAG --foxglove [PORT]`: a recorded run, live in Foxglove.

The replay node and the bridge share one process (one Context, one EventsExecutor): the
replayed messages reach the bridge through DDS like any subscriber's, and a Foxglove client
sees the run as it would see the live graph (with /tf derived from the replayed true joint
states). Runs until the bag is done (or forever with the replay's `loop`), or SIGINT.
"""

from __future__ import annotations

from collections.abc import Sequence
import sys
import time
from typing import Any

from rclpy.parameter import Parameter

DRAIN_PERIOD = 0.5   # wall s the bridge keeps forwarding after the last replayed message


def run_replay_with_bridge(replay_overrides: Sequence[Parameter], port: int,
                           bridge_overrides: Sequence[Parameter] = ()) -> int:
    """Replay a bag and serve it to Foxglove on port; the process exit code."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor

    from kapvik_common.node_main import spin_nodes
    from kapvik_foxglove_bridge.bridge_node import FoxgloveBridgeNode
    from kapvik_recording.replay_node import ReplayNode

    rclpy.init()
    nodes: list[Any] = []
    try:
        nodes.append(FoxgloveBridgeNode(parameter_overrides=[
            Parameter('port', value=port), *bridge_overrides]))
        nodes.append(ReplayNode(parameter_overrides=list(replay_overrides)))
    except (ValueError, RuntimeError, KeyError, OSError) as error:  # a bad bag or a busy port
        print(f'replay with foxglove_bridge: error: {error}', file=sys.stderr)
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
        return 1
    bridge, replay = nodes
    executor = EventsExecutor()
    try:
        spin_nodes(executor, nodes, until=lambda: replay.finished)
        replay.wait_for_delivery()
        drained = time.monotonic() + DRAIN_PERIOD
        while rclpy.ok() and time.monotonic() < drained:
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        for node in (replay, bridge):
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
