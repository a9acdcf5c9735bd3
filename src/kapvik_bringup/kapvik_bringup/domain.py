"""Claim a ROS domain of one's own, so that a test or benchmark run never hears another graph.

Two runs of the same stack on one host (two checkouts, or a CI job next to a developer)
share every topic name and type. On the same ROS_DOMAIN_ID they feed each other's
controllers. Deriving the domain from the process id does not avoid that: freshly booted
machines start their jobs with the same pids. A run therefore claims a domain in three
steps:

- it holds an exclusive lock file per domain, which settles it between runs on this host;
- it listens for a second: a domain where any node answers discovery is taken;
- it keeps a beacon node on the domain it claimed, so that a later run hears it even while
  this one has no other node alive (between tests, say).
"""

from __future__ import annotations

import atexit
import fcntl
import os
import pathlib
import random
import tempfile
import time
from typing import IO

# Domains whose Fast DDS ports (7400 + 250 * domain + ...) stay clear of Linux's ephemeral
# port range (32768-60999), and not 0, which every unconfigured ROS 2 program uses.
# https://docs.ros.org/en/jazzy/Concepts/Intermediate/About-Domain-ID.html
CLAIMABLE_DOMAIN_IDS: tuple[int, ...] = tuple(range(1, 102)) + tuple(range(215, 233))


class DomainBeacon:
    """A node of its own context on one domain: it hears the other nodes there, and they
    hear it. It needs no spinning to be discovered: DDS answers from its own threads."""

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        # unique, so that two runs probing one domain at the same moment hear each other
        token = random.SystemRandom().getrandbits(32)
        self.name = f'kapvik_domain_claim_{os.getpid()}_{token:08x}'
        self._context = Context()
        rclpy.init(context=self._context, domain_id=domain_id)
        self._node = Node(self.name, context=self._context, start_parameter_services=False,
                          enable_rosout=False)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)

    def other_nodes(self, listen_seconds: float) -> list[str]:
        """Names of the other nodes on the domain, listening up to listen_seconds. An
        existing participant answers a new one at once: on one host in about 0.2-0.5 s."""
        deadline = time.monotonic() + listen_seconds
        while True:
            others = [name for name in self._node.get_node_names() if name != self.name]
            if others or time.monotonic() >= deadline:
                return others
            self._executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        import rclpy

        if self._context.ok():
            self._executor.shutdown()
            self._node.destroy_node()
            rclpy.try_shutdown(context=self._context)


def other_nodes_on(domain_id: int, listen_seconds: float) -> list[str]:
    """Names of the nodes on domain_id, listening up to listen_seconds."""
    beacon = DomainBeacon(domain_id)
    try:
        return beacon.other_nodes(listen_seconds)
    finally:
        beacon.close()


# Held for the life of the process: a claim ends when the process does.
_claims: list[tuple[IO[str], DomainBeacon | None]] = []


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
    """A domain id that no other run on this host holds and no node answers on.

    The lock and the beacon stay until this process exits (listen_seconds 0: no listening
    and no beacon). Candidates are tried in random order, so runs that start at the same
    moment on hosts sharing a network rarely probe the same one. Raises RuntimeError when
    every candidate is taken."""
    lock_dir = pathlib.Path(tempfile.gettempdir()) if lock_dir is None else lock_dir
    order = list(candidates)
    random.SystemRandom().shuffle(order)
    for domain_id in order:
        lock = _try_lock(domain_id, lock_dir)
        if lock is None:
            continue
        beacon = DomainBeacon(domain_id) if listen_seconds > 0.0 else None
        if beacon is not None and beacon.other_nodes(listen_seconds):
            beacon.close()
            lock.close()
            continue
        if beacon is not None:
            atexit.register(beacon.close)
        _claims.append((lock, beacon))
        return domain_id
    raise RuntimeError(f'no free ROS domain among {len(candidates)} candidates: every one '
                       f'is locked in {lock_dir} or has nodes on it')
