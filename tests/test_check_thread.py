"""kapvik_controller.check_thread: checks beside the loop, outcomes back on its thread, in
order (pure: no ROS)."""

from __future__ import annotations

import os
import queue
import threading
import time

import pytest

from kapvik_controller.check_thread import CheckThread, InlineChecks


class Loop:
    """The loop's thread stand-in: what post() hands over waits until run_next()."""

    def __init__(self) -> None:
        self.posted: queue.SimpleQueue = queue.SimpleQueue()

    def post(self, run) -> None:
        self.posted.put(run)

    def run_next(self, timeout: float = 10.0) -> None:
        self.posted.get(timeout=timeout)()


def test_inline_checks_run_at_once_in_the_caller():
    outcomes = []
    checks = InlineChecks()
    checks.submit(lambda: threading.get_ident(), outcomes.append)
    checks.submit(lambda: int('x'), outcomes.append)
    assert outcomes[0] == threading.get_ident()
    assert isinstance(outcomes[1], ValueError) and not checks.deferred


def test_checks_run_on_their_thread_and_continue_on_the_loops_in_order():
    loop = Loop()
    checks = CheckThread(loop.post)
    release = threading.Event()
    outcomes: list = []

    def first():
        assert release.wait(10.0)
        return threading.get_ident()

    checks.submit(first, lambda outcome: outcomes.append(('first', outcome)))
    checks.submit(lambda: int('x'), lambda outcome: outcomes.append(('second', outcome)))
    assert checks.pending == 2 and outcomes == []     # nothing continues before its turn
    release.set()
    loop.run_next()
    loop.run_next()
    assert [name for name, _ in outcomes] == ['first', 'second'] and checks.pending == 0
    assert outcomes[0][1] != threading.get_ident()
    assert isinstance(outcomes[1][1], ValueError)
    checks.close()


def test_a_bug_in_a_check_is_raised_on_the_loops_thread():
    loop = Loop()
    checks = CheckThread(loop.post)
    checks.submit(lambda: [][0], lambda outcome: pytest.fail('continued after a bug'))
    with pytest.raises(IndexError):
        loop.run_next()
    checks.submit(lambda: 1, lambda outcome: None)   # the thread goes on
    loop.run_next()
    checks.close()


def test_close_ends_the_thread_and_drops_what_waits():
    loop = Loop()
    checks = CheckThread(loop.post)
    release = threading.Event()
    checks.submit(lambda: release.wait(10.0), lambda outcome: None)
    checks.submit(lambda: pytest.fail('a dropped check ran'), lambda outcome: None)
    thread = checks._thread
    release.set()
    checks.close()
    assert thread is not None and not thread.is_alive()


def test_the_checks_leave_the_loops_sched_fifo():
    """The thread inherits the creator's policy; it runs its checks on SCHED_OTHER."""
    policies: queue.SimpleQueue = queue.SimpleQueue()

    def realtime_creator() -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        except PermissionError:
            policies.put(None)
            return
        loop = Loop()
        checks = CheckThread(loop.post)
        checks.submit(lambda: os.sched_getscheduler(0), policies.put)
        loop.run_next()
        checks.close()
        policies.put(os.sched_getscheduler(0))

    creator = threading.Thread(target=realtime_creator)
    creator.start()
    creator.join(20.0)
    check_policy = policies.get(timeout=1.0)
    if check_policy is None:
        pytest.skip('this process may not use SCHED_FIFO')
    assert check_policy == os.SCHED_OTHER
    assert policies.get(timeout=1.0) == os.SCHED_FIFO   # the creator kept its own


def test_an_outcome_the_going_loop_cannot_take_ends_the_thread_quietly(monkeypatch):
    """close() while a check runs: its outcome's post fails (the executor is going) and the
    thread ends without an error; the same failure before close() is one."""
    raised: list[BaseException] = []
    monkeypatch.setattr(threading, 'excepthook', lambda args: raised.append(args.exc_value))

    def gone(run) -> None:
        raise RuntimeError('the executor is shut down')

    release = threading.Event()
    checks = CheckThread(gone)
    checks.submit(lambda: release.wait(10.0), lambda outcome: None)
    thread = checks._thread
    closer = threading.Thread(target=checks.close)
    closer.start()
    deadline = time.monotonic() + 10.0
    while not checks._closing and time.monotonic() < deadline:
        time.sleep(0.001)
    release.set()
    closer.join(10.0)
    assert thread is not None and not thread.is_alive() and raised == []
    checks = CheckThread(gone)
    checks.submit(lambda: 1, lambda outcome: None)
    checks._thread.join(10.0)
    assert [str(error) for error in raised] == ['the executor is shut down']
