"""kapvik_bringup.domain: a run claims a ROS domain that no other run holds or talks on."""

from __future__ import annotations

import os

import pytest
from rclpy.node import Node

from kapvik_bringup.domain import claim_domain_id, other_nodes_on


def test_a_locked_domain_is_skipped_and_all_locked_is_an_error(tmp_path):
    first = claim_domain_id(candidates=(5,), lock_dir=tmp_path, listen_seconds=0.0)
    assert first == 5
    # the lock is per open file, so this process's own second claim is refused too
    assert claim_domain_id(candidates=(5, 6), lock_dir=tmp_path, listen_seconds=0.0) == 6
    with pytest.raises(RuntimeError, match='no free ROS domain among 2 candidates'):
        claim_domain_id(candidates=(5, 6), lock_dir=tmp_path, listen_seconds=0.0)


def test_a_domain_with_nodes_on_it_is_not_claimed(ros_context, tmp_path):
    own_domain = int(os.environ['ROS_DOMAIN_ID'])
    squatter = Node('squatter', context=ros_context)
    assert 'squatter' in other_nodes_on(own_domain, 3.0)
    with pytest.raises(RuntimeError, match='has nodes on it'):
        claim_domain_id(candidates=(own_domain,), lock_dir=tmp_path, listen_seconds=3.0)
    squatter.destroy_node()
