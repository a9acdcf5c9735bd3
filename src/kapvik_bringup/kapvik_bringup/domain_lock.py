"""One launched graph per ROS domain on this host.

Two graphs on one domain answer each other: a plant serves the other commander's /plant/run
(a lockstep run then waits forever at a pause point it never asked for), a controller
follows the other planner's trajectories. Nothing in DDS refuses the second graph, so a
commander that launches one holds the domain's lock file (flock: the kernel drops it when
the process ends, however it ends) and a second one on this host is refused before it
starts a node. A graph on another host of the same domain (ROS_AUTOMATIC_DISCOVERY_RANGE
SUBNET) is not seen; with discovery OFF graphs cannot meet, and nothing is locked.

The runs that claim a domain of their own (the tests' workers, `make bench`, a sweep's runs,
the stress script: domain_coordinator's port claim) pass over the domains a graph holds
(claim_domain): a `kapvik sim` of the user's on domain 5 knows no port claim, and a test
there would meet it.
"""

from __future__ import annotations

from collections.abc import Iterator
import contextlib
import fcntl
import os
import pathlib
import tempfile
from typing import IO

CLAIMED_DOMAINS = range(1, 101)   # what domain_coordinator hands out


class DomainBusy(RuntimeError):
    """Another launched graph holds this ROS domain on this host."""


def lock_path(domain: str) -> pathlib.Path:
    """The domain's lock file: in the user's runtime directory, else the temporary one."""
    folder = pathlib.Path(os.environ.get('XDG_RUNTIME_DIR') or tempfile.gettempdir())
    return folder / f'kapvik-graph-domain-{domain}.lock'


class DomainLock:
    """The host-wide lock of the ROS domain this process's environment selects."""

    def __init__(self, environment: dict[str, str] | None = None) -> None:
        environment = dict(os.environ) if environment is None else environment
        self.domain = environment.get('ROS_DOMAIN_ID', '').strip() or '0'
        self.needed = environment.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '').upper() != 'OFF'
        self.path = lock_path(self.domain)
        self._file: IO[str] | None = None

    def acquire(self) -> None:
        """Hold the lock; DomainBusy, naming the holder, if another process holds it."""
        if not self.needed or self._file is not None:
            return
        file = self._open()
        if file is None:
            return   # no lock file to be had here: run unguarded, as any ROS 2 program
        try:
            fcntl.flock(file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            file.seek(0)
            holder = file.read().strip() or 'another process'
            file.close()
            raise DomainBusy(
                f'another Kapvik graph runs on ROS domain {self.domain} on this host '
                f'({holder}); run this one on a domain of its own, e.g. '
                f'ROS_DOMAIN_ID={self._suggestion()} (0-101)') from None
        if file.writable():
            file.seek(0)
            file.truncate()
            file.write(f'pid {os.getpid()}\n')
            file.flush()
        self._file = file

    def _open(self) -> IO[str] | None:
        """The lock file, created if need be; read-only if another user made it (flock
        needs no write access), None if it cannot be opened at all."""
        for mode in ('a+', 'r'):
            try:
                return open(self.path, mode, encoding='utf-8')  # noqa: SIM115 (held until release)
            except OSError:
                continue
        return None

    def release(self) -> None:
        if self._file is not None:
            self._file.close()   # closing the only descriptor drops the flock
            self._file = None

    def _suggestion(self) -> int:
        domain = int(self.domain) if self.domain.isdigit() else 0
        return domain + 1 if domain < 101 else 1

    def __enter__(self) -> DomainLock:
        self.acquire()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.release()


def held_by_a_graph(domain: int) -> bool:
    """A launched graph on this host holds the domain's lock now. A shared lock for the
    look, neither written nor created: the file of a graph that ran says nothing."""
    try:
        file = open(lock_path(str(domain)), encoding='utf-8')  # noqa: SIM115 (closed below)
    except OSError:
        return False   # no lock file: no graph ever held it here
    with file:
        try:
            fcntl.flock(file, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        return False   # closing drops the shared lock


class GraphFreeSelector:
    """domain_coordinator's selector, in its order (1, 2, ... 100), passing over the domains
    a launched graph holds; if every one is held, domain_coordinator's own claim decides."""

    def __init__(self) -> None:
        self._tried = 0

    def __call__(self) -> int:
        domain = CLAIMED_DOMAINS[0]
        for _ in CLAIMED_DOMAINS:
            domain = CLAIMED_DOMAINS[self._tried % len(CLAIMED_DOMAINS)]
            self._tried += 1
            if not held_by_a_graph(domain):
                break
        return domain


@contextlib.contextmanager
def claim_domain() -> Iterator[int]:
    """A ROS domain of this run's own: domain_coordinator's claim (held until the block
    ends), of a domain no launched graph on this host holds."""
    import domain_coordinator

    with domain_coordinator.domain_id(selector=GraphFreeSelector()) as domain:
        yield domain
