"""A run holds a ROS domain of its own on this host (domain_coordinator, as ament's isolated
test runner does); conftest claims the test run's, tools/bench.py the benchmark's. A launched
graph holds its domain's lock (kapvik_bringup.domain_lock), so that a second graph on the
domain is refused."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys

import domain_coordinator
import pytest

from kapvik_bringup.domain_lock import (
    DomainBusy,
    DomainLock,
    GraphFreeSelector,
    claim_domain,
    held_by_a_graph,
)


def claim_exactly(domain_id: int) -> contextlib.AbstractContextManager[int]:
    """A claim of this one domain (RuntimeError if it is held)."""
    return domain_coordinator.domain_id(selector=lambda: domain_id)


def test_two_claims_on_one_host_get_different_domains():
    with domain_coordinator.domain_id() as first, domain_coordinator.domain_id() as second:
        assert first != second
        assert {first, second} <= set(range(1, 101))
        assert str(first) != os.environ['ROS_DOMAIN_ID'] != str(second)


def test_a_held_domain_is_refused_and_a_released_one_can_be_claimed_again():
    with domain_coordinator.domain_id() as held:
        with pytest.raises(RuntimeError, match='Failed to get a unique ROS domain ID'):
            with claim_exactly(held):
                pass
    with claim_exactly(held) as again:
        assert again == held


def test_the_test_run_holds_its_domain_for_other_processes_too():
    if os.environ.get('KAPVIK_TEST_DOMAIN_ID'):
        pytest.skip('KAPVIK_TEST_DOMAIN_ID forces the domain: nothing is claimed')
    domain_id = os.environ['ROS_DOMAIN_ID']
    code = ('import domain_coordinator\n'
            'try:\n'
            f'    with domain_coordinator.domain_id(selector=lambda: {domain_id}):\n'
            "        print('claimed')\n"
            'except RuntimeError as error:\n'
            '    print(error)\n')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=60)
    assert result.stdout.strip() == 'Failed to get a unique ROS domain ID', result.stderr


@pytest.fixture
def lock_dir(tmp_path, monkeypatch):
    monkeypatch.setenv('XDG_RUNTIME_DIR', str(tmp_path))
    return tmp_path


def test_one_launched_graph_per_domain_on_this_host(lock_dir):
    with DomainLock({'ROS_DOMAIN_ID': '7'}):
        with pytest.raises(DomainBusy, match=f'ROS domain 7 on this host \\(pid {os.getpid()}\\)'
                           '.*ROS_DOMAIN_ID=8'):
            DomainLock({'ROS_DOMAIN_ID': '7'}).acquire()
        with DomainLock({'ROS_DOMAIN_ID': '8'}), DomainLock({}):   # 0, the default
            pass
    with DomainLock({'ROS_DOMAIN_ID': '7'}):   # released: free again
        pass
    # discovery OFF: graphs on one domain cannot meet, nothing to lock
    with DomainLock({'ROS_DOMAIN_ID': '7', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}), \
            DomainLock({'ROS_DOMAIN_ID': '7', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}):
        pass


def test_a_killed_holder_leaves_the_domain_free(lock_dir):
    code = ('import time\n'
            'from kapvik_bringup.domain_lock import DomainLock\n'
            "lock = DomainLock({'ROS_DOMAIN_ID': '9'})\n"
            'lock.acquire()\n'
            "print('held', flush=True)\n"
            'time.sleep(60)\n')
    holder = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE, text=True,
                              env=dict(os.environ, XDG_RUNTIME_DIR=str(lock_dir)))
    try:
        assert holder.stdout.readline().strip() == 'held'
        with pytest.raises(DomainBusy, match=f'pid {holder.pid}'):
            DomainLock({'ROS_DOMAIN_ID': '9'}).acquire()
    finally:
        holder.kill()    # no goodbye: the kernel drops the flock
        holder.wait()
        holder.stdout.close()
    with DomainLock({'ROS_DOMAIN_ID': '9'}):
        pass


def test_without_a_lock_file_to_be_had_the_graph_runs_unguarded(lock_dir):
    """The lock is a guard, never a reason not to run: here its path is a directory."""
    (lock_dir / 'kapvik-graph-domain-5.lock').mkdir()
    with DomainLock({'ROS_DOMAIN_ID': '5'}), DomainLock({'ROS_DOMAIN_ID': '5'}):
        pass


def test_a_claim_passes_over_the_domains_a_launched_graph_holds(lock_dir):
    """A graph of the user's on domain 1 and 2 (kapvik sim knows no port claim): the tests',
    the bench's and the sweeps' claims start at 3."""
    with DomainLock({'ROS_DOMAIN_ID': '1'}), DomainLock({'ROS_DOMAIN_ID': '2'}):
        assert held_by_a_graph(1) and not held_by_a_graph(3)
        selector = GraphFreeSelector()
        assert [selector(), selector()] == [3, 4]
        with claim_domain() as domain:
            assert domain not in (1, 2)
    assert GraphFreeSelector()() == 1
    assert not held_by_a_graph(1)   # its file is left, unlocked: free
    assert (lock_dir / 'kapvik-graph-domain-1.lock').read_text() == f'pid {os.getpid()}\n'
    assert not (lock_dir / 'kapvik-graph-domain-3.lock').exists()   # a look creates nothing
