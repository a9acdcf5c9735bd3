"""Spinning and ending nodes: the one spin-until and the one teardown of the project.

Every place that waits on a graph (a node's main(), the commander, the tests) spins with
spin_until: a spin_once loop with a timeout, never spin() without one (this rclpy's
EventsExecutor never runs timers or other processes' messages in spin() and ignores
SIGINT there). Every place that ends nodes ends them with end_nodes, in the order that
takes them out of the DDS graph:

1. each node leaves its executor and the executor is shut down: an EventsExecutor that is
   collected while it still holds a node's callbacks aborts the process ("Destroying
   callback manager with callbacks remaining"), and one left standing keeps every node it
   ever spun alive underneath, in the DDS graph, serving its latched messages;
2. each node's action servers and clients are destroyed (destroy_waitables), which
   rclpy's destroy_node leaves standing: one left keeps its node in the DDS graph, a
   phantom action server that a later client finds ready and is never answered by;
3. each node is destroyed;
4. the context is shut down, when one is given.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
import math
import time
from typing import Any

SPIN_STEP = 0.05   # s: one spin_once's wait, how quickly a condition is seen to hold


def spin_until(executor: Any, condition: Callable[[], bool], timeout: float = math.inf,
               step: float = SPIN_STEP) -> bool:
    """Spin executor until condition() holds or timeout wall seconds pass; condition()."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return condition()
        executor.spin_once(timeout_sec=step)
    return True


def destroy_waitables(node: Any) -> None:
    """Destroy the node's action servers and clients (see the module docstring). Call it
    before destroy_node(); a second call finds nothing to do."""
    for waitable in list(node.waitables):
        destroy = getattr(waitable, 'destroy', None)
        if destroy is not None:
            destroy()    # also removes it from node.waitables


def end_nodes(executors: Iterable[Any], nodes: Iterable[Any], context: Any = None) -> None:
    """End nodes and the executors that spun them, in the order of the module docstring;
    then shut context down (None: leave it)."""
    import rclpy

    for executor in executors:
        for node in list(executor.get_nodes()):
            executor.remove_node(node)
        executor.shutdown()
    for node in nodes:
        destroy_waitables(node)
        node.destroy_node()          # a second destroy_node() is harmless
    if context is not None:
        rclpy.try_shutdown(context=context)
