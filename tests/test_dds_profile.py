"""The Fast DDS profile the graph's processes start with (kapvik_bringup/fastdds_discovery.xml).

rmw_fastrtps builds each participant from Fast DDS's default profile; this one announces
the participant every second instead of every 3 s, so that processes which missed each
other's first announcements meet before the realtime loop starts (docs/results.md).
"""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

from kapvik_bringup.graph import FASTDDS_PROFILE, FASTDDS_PROFILE_VARIABLE, isolate_ros_environment

NAMESPACE = {'dds': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
# A participant and a node, then their end: what every node process does at its start.
START_A_NODE = """
import rclpy
rclpy.init()
node = rclpy.create_node('profile_check')
node.destroy_node()
rclpy.shutdown()
"""


def test_the_graph_starts_with_the_profile_unless_the_caller_set_one(monkeypatch):
    monkeypatch.delenv(FASTDDS_PROFILE_VARIABLE, raising=False)
    isolate_ros_environment()
    assert os.environ[FASTDDS_PROFILE_VARIABLE] == str(FASTDDS_PROFILE)
    monkeypatch.setenv(FASTDDS_PROFILE_VARIABLE, '/etc/their_own_profile.xml')
    isolate_ros_environment()
    assert os.environ[FASTDDS_PROFILE_VARIABLE] == '/etc/their_own_profile.xml'


def test_the_default_participant_announces_itself_every_second():
    profile = ElementTree.parse(FASTDDS_PROFILE).getroot()
    participant = profile.find('dds:participant', NAMESPACE)
    assert participant is not None and participant.get('is_default_profile') == 'true'
    announcement = participant.find(
        'dds:rtps/dds:builtin/dds:discovery_config/dds:leaseAnnouncement', NAMESPACE)
    assert announcement is not None
    assert announcement.findtext('dds:sec', namespaces=NAMESPACE) == '1'


def start_a_node(profile: str) -> str:
    """What a process that starts a node with this profile prints."""
    completed = subprocess.run([sys.executable, '-c', START_A_NODE], stdin=subprocess.DEVNULL,
                               env=dict(os.environ, **{FASTDDS_PROFILE_VARIABLE: profile}),
                               capture_output=True, text=True, timeout=60, check=False)
    assert completed.returncode == 0, completed.stderr[-2000:]
    return completed.stdout + completed.stderr


def test_fast_dds_reads_the_profile_without_an_error(tmp_path):
    assert 'XMLPARSER' not in start_a_node(str(FASTDDS_PROFILE))
    # the check sees a profile Fast DDS refuses: an element its schema does not have
    broken = tmp_path / 'broken.xml'
    broken.write_text(FASTDDS_PROFILE.read_text().replace('<sec>1</sec>', '<secs>1</secs>'))
    assert 'XMLPARSER' in start_a_node(str(broken))
