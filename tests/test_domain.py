"""kapvik_bringup.domain: a run claims a ROS domain that no other run holds or talks on."""

from __future__ import annotations

import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node

from kapvik_bringup.domain import DomainBeacon, claim_domain_id, other_nodes_on


def hears(beacon: DomainBeacon, name: str, seconds: float = 5.0) -> bool:
    # other_nodes returns at the first node heard; the name sought may come later
    deadline = time.monotonic() + seconds
    while name not in beacon.other_nodes(0.05):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def test_a_locked_domain_is_skipped_and_all_locked_is_an_error(tmp_path):
    first = claim_domain_id(candidates=(5,), lock_dir=tmp_path, listen_seconds=0.0)
    assert first == 5
    # the lock is per open file, so this process's own second claim is refused too
    assert claim_domain_id(candidates=(5, 6), lock_dir=tmp_path, listen_seconds=0.0) == 6
    with pytest.raises(RuntimeError, match='no free ROS domain among 2 candidates'):
        claim_domain_id(candidates=(5, 6), lock_dir=tmp_path, listen_seconds=0.0)


def test_a_domain_with_nodes_on_it_is_not_claimed(tmp_path):
    # a domain nobody on this host holds (lock only), with a node of ours put on it
    other_locks = tmp_path / 'other_run'
    other_locks.mkdir()
    domain = claim_domain_id(lock_dir=tmp_path, listen_seconds=0.0)
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    squatter = Node('squatter', context=context)
    beacon = DomainBeacon(domain)
    try:
        assert hears(beacon, 'squatter')
        with pytest.raises(RuntimeError, match='has nodes on it'):
            claim_domain_id(candidates=(domain,), lock_dir=other_locks, listen_seconds=3.0)
    finally:
        beacon.close()
        squatter.destroy_node()
        rclpy.try_shutdown(context=context)


def test_the_claiming_run_stays_audible_on_its_domain(tmp_path):
    # the claim keeps its beacon (until this process exits): a later run hears it even
    # when the claiming run has no other node alive
    domain = claim_domain_id(lock_dir=tmp_path)
    others = other_nodes_on(domain, 3.0)
    assert [name for name in others if name.startswith('kapvik_domain_claim_')], others
    # two runs probing one domain at the same moment hear each other
    first, second = DomainBeacon(domain), DomainBeacon(domain)
    try:
        assert hears(first, second.name) and hears(second, first.name)
    finally:
        first.close()
        second.close()
