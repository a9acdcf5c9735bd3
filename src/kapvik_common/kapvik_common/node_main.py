"""The `main()` of every Kapvik node, shaped like ros2/demos' demo_nodes_py talker.

init, create the node, spin, handle KeyboardInterrupt and ExternalShutdownException,
destroy, try_shutdown. Spinning uses the EventsExecutor (several times the throughput of
the SingleThreadedExecutor in this rclpy) in a spin_once loop with a timeout
(kapvik_common.executors.spin_until): its spin() without a timeout never runs timers or
messages from other processes and ignores SIGINT.

A SIGINT (Ctrl-C, or the commander ending a graph of processes) only sets a flag, which
the spin loop sees between two spin steps (at most SPIN_TIMEOUT later): no
KeyboardInterrupt inside a callback, and the context is shut down by end_nodes after the
executor is. rclpy's own SIGINT handler is not installed: it shuts the context down at
once, from another thread, and an EventsExecutor in the middle of registering a node's
callbacks then (the first spin step after the node is up) is left holding some it never
removes, and aborts the process at exit ("Destroying callback manager with callbacks
remaining": its entity update fails half-way on the shut-down context).

A node whose loop runs on a wall timer (`wall_clock_loop`: the realtime plant, the loop's
only clock) spins on the SingleThreadedExecutor instead: it waits on the timer itself, where
the EventsExecutor hands each timer event from its timer thread to the spinning one, which
adds jitter to every period. The subscription-driven encoder and controller answer faster
on the EventsExecutor. No node keeps a coroutine waiting, which this EventsExecutor would
resume again at once, a core busy for as long as it waits (rclpy issue #1405): their action
servers are kapvik_planner.action_server's.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import signal
import sys
import threading
from typing import Any

from kapvik_common.executors import destroy_waitables, end_nodes, spin_until

__all__ = ['destroy_waitables', 'run_node', 'spin_nodes', 'start_realtime']

SPIN_TIMEOUT = 0.1  # s: how quickly the loop notices a shutdown


def spin_nodes(executor: Any, nodes: Sequence[Any], until: Callable[[], bool] | None = None
               ) -> None:
    """Spin the nodes on executor until the context shuts down (or until() is true)."""
    import rclpy

    for node in nodes:
        executor.add_node(node)
    context = nodes[0].context
    spin_until(executor, lambda: not rclpy.ok(context=context)
               or (until is not None and until()), step=SPIN_TIMEOUT)


def start_realtime(node: Any) -> None:
    """For a node in realtime mode that declares kapvik_common.realtime's parameters: its
    process's scheduling (SCHED_FIFO, CPUs, locked memory; a warning where refused) and
    the heap kept out of the loop (frozen, no automatic collection)."""
    from kapvik_common.realtime import HEAP, REALTIME_PARAMETERS, RealtimeSettings, apply_realtime

    names = [spec.name for spec in REALTIME_PARAMETERS]
    if not (all(node.has_parameter(name) for name in names) and node.has_parameter('mode')
            and node.get_parameter('mode').value == 'realtime'):
        return
    from rclpy.exceptions import ParameterUninitializedException

    values = {}
    for spec in REALTIME_PARAMETERS:
        try:
            values[spec.name] = node.get_parameter(spec.name).value
        except ParameterUninitializedException:   # an empty array, declared by its type
            values[spec.name] = spec.resolve_default()
    settings = RealtimeSettings.from_values(values)
    report = apply_realtime(settings)
    for warning in report.warnings:
        node.get_logger().warning(warning)
    if report.fifo_threads:
        node.get_logger().info(f'SCHED_FIFO priority {settings.priority} on '
                               f'{report.fifo_threads} threads')
    HEAP.start()


def run_node(node_factory: Callable[[], Any], args: Sequence[str] | None = None) -> int:
    """Run one node until SIGINT or an external shutdown; the process exit code.

    A SIGINT may come at any point of start-up: before rclpy.init, while the node is made
    (the node is made in full, then ended), while it spins. A shutdown of the context by
    someone else (ExternalShutdownException, an RCLError on the shut-down context) is a
    stop too, not an error.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda signum, frame: stop.set())
    rclpy.init(args=None if args is None else list(args),  # rclpy wants a list
               signal_handler_options=SignalHandlerOptions.NO)
    if stop.is_set():
        rclpy.try_shutdown()
        return 0
    # The executor is made after the node: an EventsExecutor made before it crashed the
    # process at exit.
    executor: Any = None
    try:
        node = node_factory()
    except (KeyboardInterrupt, ExternalShutdownException):   # stopped while starting up
        rclpy.try_shutdown()
        return 0
    except (ValueError, RuntimeError, KeyError, OSError) as error:  # a bad parameter or file
        if not rclpy.ok():   # the context was shut down under it: a stop
            rclpy.try_shutdown()
            return 0
        print(f'{getattr(node_factory, "__name__", "node")}: error: {error}', file=sys.stderr)
        rclpy.try_shutdown()
        return 1
    try:
        if not rclpy.ok():
            raise ExternalShutdownException()
        executor = _single_threaded_executor() if getattr(node, 'wall_clock_loop', False) \
            else EventsExecutor()
        start_realtime(node)
        spin_nodes(executor, [node], until=stop.is_set)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:   # RCLError included
        if rclpy.ok():
            raise
    finally:
        end_nodes([] if executor is None else [executor], [node], node.context)
    return 0


def _single_threaded_executor() -> Any:
    from rclpy.executors import SingleThreadedExecutor

    class StartUpSafeExecutor(SingleThreadedExecutor):
        # rclpy's Executor.__del__ reads _sigint_gc, which its __init__ sets only after it
        # has used the context: made on a shut-down one, it printed a traceback when collected
        _sigint_gc: Any = None

    return StartUpSafeExecutor()

