"""Claim a ROS domain of one's own, so that a test or benchmark run never hears another graph.

Two runs of the same stack on one host (two checkouts, or a CI job next to a developer)
share every topic name and type. On the same ROS_DOMAIN_ID they feed each other's
controllers. Deriving the domain from the process id does not avoid that: freshly booted
machines start their jobs with the same pids. A run therefore claims a domain in two
steps:

- it holds an exclusive lock file per domain, which settles it between runs on this host;
- it checks that no participant already answers discovery on the domain, which catches
  any other ROS 2 software there.
"""

from __future__ import annotations

import fcntl
import pathlib
import random
import tempfile
import time
from typing import IO

# Domains whose Fast DDS ports (7400 + 250 * domain + ...) stay clear of Linux's ephemeral
# port range (32768-60999) and of 0, the default every unconfigured ROS 2 program uses.
# https://docs.ros.org/en/jazzy/Concepts/Intermediate/About-Domain-ID.html
CLAIMABLE_DOMAIN_IDS: tuple[int, ...] = tuple(range(1, 102)) + tuple(range(215, 233))

PROBE_NODE_NAME = 'kapvik_domain_probe'

# Locks held for the life of the process: a claim ends when the process does.
_held_locks: list[IO[str]] = []


def other_nodes_on(domain_id: int, listen_seconds: float) -> list[str]:
    """Names of the nodes another process runs on domain_id, listening up to listen_seconds.

    An existing participant answers a new one at once: on this host, in about 0.2-0.5 s."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        node = Node(PROBE_NODE_NAME, context=context, start_parameter_services=False,
                    enable_rosout=False)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + listen_seconds
        others: list[str] = []
        while not others and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            others = [name for name in node.get_node_names() if name != PROBE_NODE_NAME]
        executor.shutdown()
        node.destroy_node()
        return others
    finally:
        rclpy.try_shutdown(context=context)


def _try_lock(domain_id: int, lock_dir: pathlib.Path) -> IO[str] | None:
    lock = open(lock_dir / f'kapvik-ros-domain-{domain_id}.lock', 'w')
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        lock.close()
        return None
    return lock


def claim_domain_id(*, listen_seconds: float = 1.0,
                    lock_dir: pathlib.Path | None = None,
                    candidates: tuple[int, ...] = CLAIMABLE_DOMAIN_IDS) -> int:
    """A domain id no other run on this host holds and no participant answers on.

    The lock stays held until this process exits. Candidates are tried in random order,
    so runs that start at the same moment on different hosts rarely pick the same one.
    Raises RuntimeError when every candidate is taken."""
    lock_dir = pathlib.Path(tempfile.gettempdir()) if lock_dir is None else lock_dir
    order = list(candidates)
    random.SystemRandom().shuffle(order)
    for domain_id in order:
        lock = _try_lock(domain_id, lock_dir)
        if lock is None:
            continue
        if listen_seconds > 0.0 and other_nodes_on(domain_id, listen_seconds):
            lock.close()
            continue
        _held_locks.append(lock)
        return domain_id
    raise RuntimeError(f'no free ROS domain among {len(candidates)} candidates: every one '
                       f'is locked in {lock_dir} or has nodes on it')
