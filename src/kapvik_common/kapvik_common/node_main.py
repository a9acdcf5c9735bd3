"""The `main()` of every Kapvik node, shaped like ros2/demos' demo_nodes_py talker.

init, create the node, spin, handle KeyboardInterrupt and ExternalShutdownException,
destroy, try_shutdown. Spinning uses the EventsExecutor (several times the throughput of
the SingleThreadedExecutor in this rclpy) in a spin_once loop with a timeout
(kapvik_common.executors.spin_until): its spin() without a timeout never runs timers or
messages from other processes and ignores SIGINT.

A SIGINT (Ctrl-C, or the commander ending a graph of processes) stops the node through
rclpy's handler, which shuts the context down; the Python handler under it only takes
note, so no KeyboardInterrupt is raised inside a callback.

Two kinds of node spin on the SingleThreadedExecutor instead:
- a node that keeps coroutines waiting (an action server's execute callback awaiting the
  end of a motion): the EventsExecutor of this rclpy resumes a waiting task again at once,
  so it spins at 100 % CPU for as long as the task waits (rclpy issue #1405), taking a
  core from the rest of the graph;
- a node whose loop runs on a wall timer (`wall_clock_loop`: the realtime plant, the
  loop's only clock): the SingleThreadedExecutor waits on the timer itself, where the
  EventsExecutor hands each timer event from its timer thread to the spinning one, which
  adds jitter to every period. The subscription-driven encoder and controller answer
  faster on the EventsExecutor.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import signal
import sys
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


def run_node(node_factory: Callable[[], Any], args: Sequence[str] | None = None, *,
             waits_on_tasks: bool = False) -> int:
    """Run one node until SIGINT or an external shutdown; the process exit code.

    waits_on_tasks: the node keeps coroutines waiting (see the module docstring).

    A SIGINT may come at any point, also while the executor is made: rclpy's SIGINT handler
    shuts the context down (no KeyboardInterrupt), and whatever is made on it then fails
    with RCLError ("the given context is not valid"). Such a failure is a stop, not an error.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor

    # rclpy's SIGINT handler shuts the context down and then calls the handler it found: with
    # Python's default that raises KeyboardInterrupt in whatever callback runs, which the
    # EventsExecutor logs as FATAL. Ours only notes it; the context's shutdown is the stop.
    signalled: list[int] = []
    signal.signal(signal.SIGINT, lambda signum, frame: signalled.append(signum))
    rclpy.init(args=None if args is None else list(args))  # rclpy wants a list
    if signalled:   # before rclpy had a handler: nobody else saw it
        rclpy.try_shutdown()
        return 0
    # The SingleThreadedExecutor is made before the node, so that it stands by the time the
    # node logs that it is up (when a caller may send SIGINT). The EventsExecutor is made
    # after it: made before the node, it crashed the process at exit.
    executor: Any = None
    try:
        if waits_on_tasks:
            executor = _single_threaded_executor()
        node = node_factory()
    except (KeyboardInterrupt, ExternalShutdownException):   # stopped while starting up
        _shutdown(executor)
        rclpy.try_shutdown()
        return 0
    except (ValueError, RuntimeError, KeyError, OSError) as error:  # a bad parameter or file
        _shutdown(executor)
        if not rclpy.ok():   # rclpy's SIGINT handler shut the context down under it: a stop
            rclpy.try_shutdown()
            return 0
        print(f'{getattr(node_factory, "__name__", "node")}: error: {error}', file=sys.stderr)
        rclpy.try_shutdown()
        return 1
    try:
        if executor is None:
            if not rclpy.ok():
                raise ExternalShutdownException()
            executor = _single_threaded_executor() if getattr(node, 'wall_clock_loop', False) \
                else EventsExecutor()
        start_realtime(node)
        spin_nodes(executor, [node])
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


def _shutdown(executor: Any) -> None:
    if executor is not None:
        executor.shutdown()
