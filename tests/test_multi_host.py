"""The graph across two hosts: two network namespaces joined by a veth pair.

Host A runs the plant and the encoder, host B the controller, the planner, the recorder
and a driver that sends one goal, all in realtime mode, each node its own process started
from its console script (`ip netns exec NS .venv/bin/<node> --ros-args ...`). Discovery
crosses the link: ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET and the run's ROS_DOMAIN_ID (the
domain conftest claimed with domain_coordinator); Fast DDS finds its peer by multicast on
the veth. The motion is short (a 3 deg azimuth nudge of a description written for the
test), is recorded on host B, and when the link is cut the plant on host A brakes. The
goal comes from `kapvik move` on host B: the commander joining a running graph.

Namespaces need root (CAP_SYS_ADMIN, CAP_NET_ADMIN); the test skips with the reason where
they cannot be made. Every wait is bounded and waits on an event (a log line, the driver's
result line, the bag's contents); nothing asserts on timing.
"""

from __future__ import annotations

import collections
from collections.abc import Iterator
import contextlib
import dataclasses
import json
import os
import pathlib
import re
import shutil
import subprocess
import sys
import time

import pytest

from description_helpers import NUDGE, nudge_description

BIN = pathlib.Path(sys.prefix) / 'bin'
WAIT = 40.0              # s: the bound of any one wait (never reached when things work)
PRIORITY = {'realtime_priority': 50}   # ros2_control's; refused without root: a warning

def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    return subprocess.run(['ip', *args], capture_output=True, text=True, check=check,
                          timeout=10)


@dataclasses.dataclass(frozen=True)
class Link:
    """Two namespaces and the veth pair between them."""

    host_a: str
    host_b: str
    veth_a: str
    address_a: str
    address_b: str

    def cut(self) -> None:
        _ip('-n', self.host_a, 'link', 'set', self.veth_a, 'down')


@contextlib.contextmanager
def two_hosts() -> Iterator[Link]:
    """Namespaces kvPID{a,b} with 10.X.Y.1/24 and .2 on a veth pair, loopback up; removed
    afterwards (removing a namespace removes its end of the pair, and the pair with it)."""
    if shutil.which('ip') is None:
        pytest.skip('no `ip` command (iproute2) to make network namespaces')
    if os.geteuid() != 0:
        pytest.skip('network namespaces need root')
    tag = f'kv{os.getpid()}'
    # a /24 of its own per pytest process: two runs on the host use different subnets
    subnet = f'10.{200 + os.getpid() % 50}.{os.getpid() // 50 % 250}'
    link = Link(f'{tag}a', f'{tag}b', f'{tag}a', f'{subnet}.1', f'{subnet}.2')
    made: list[str] = []
    try:
        for host in (link.host_a, link.host_b):
            result = _ip('netns', 'add', host, check=False)
            if result.returncode != 0:
                pytest.skip(f'cannot make a network namespace: {result.stderr.strip()}')
            made.append(host)
        _ip('link', 'add', link.veth_a, 'type', 'veth', 'peer', 'name', f'{tag}b')
        for host, veth, address in ((link.host_a, f'{tag}a', link.address_a),
                                    (link.host_b, f'{tag}b', link.address_b)):
            _ip('link', 'set', veth, 'netns', host)
            _ip('-n', host, 'addr', 'add', f'{address}/24', 'dev', veth)
            _ip('-n', host, 'link', 'set', veth, 'up')
            _ip('-n', host, 'link', 'set', 'lo', 'up')   # DDS also talks over loopback
        yield link
    finally:
        for host in made:
            _ip('netns', 'delete', host, check=False)
        _ip('link', 'delete', link.veth_a, check=False)   # left in the root namespace?


class Process:
    """A node (or the driver) in a namespace, its output to a file that waits read."""

    def __init__(self, name: str, host: str, command: list[str], env: dict[str, str],
                 log_dir: pathlib.Path) -> None:
        self.name = name
        self.log = log_dir / f'{name}.log'
        self._file = self.log.open('wb')
        self.popen = subprocess.Popen(['ip', 'netns', 'exec', host, *command], env=env,
                                      stdin=subprocess.DEVNULL, stdout=self._file,
                                      stderr=subprocess.STDOUT)

    def text(self) -> str:
        return self.log.read_text(errors='replace')

    def wait_for(self, pattern: str, timeout: float = WAIT) -> re.Match[str]:
        deadline = time.monotonic() + timeout
        while True:
            match = re.search(pattern, self.text())
            if match is not None:
                return match
            if self.popen.poll() is not None:
                match = re.search(pattern, self.text())   # its last words
                if match is not None:
                    return match
                pytest.fail(f'{self.name} exited ({self.popen.returncode}) before '
                            f'{pattern!r}:\n{self.text()[-3000:]}')
            if time.monotonic() > deadline:
                pytest.fail(f'no {pattern!r} from {self.name} within {timeout:.0f} s:\n'
                            f'{self.text()[-3000:]}')
            time.sleep(0.1)

    def stop(self) -> None:
        if self.popen.poll() is None:
            self.popen.send_signal(subprocess.signal.SIGINT)
            try:
                self.popen.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(timeout=10)
        self._file.close()


def _node(executable: str, **parameters: object) -> list[str]:
    command = [str(BIN / executable), '--ros-args']
    for name, value in parameters.items():
        text = str(value).lower() if isinstance(value, bool) else str(value)
        command += ['-p', f'{name}:={text}']
    return command


def test_graph_across_two_hosts_moves_records_and_brakes_when_cut(tmp_path):
    from kapvik_recording import bag_reader

    description = nudge_description(tmp_path / 'kapvik.yaml')
    bag = tmp_path / 'bag'
    env = dict(os.environ,
               ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET',       # beyond the host, on its subnet
               ROS_DOMAIN_ID=os.environ['ROS_DOMAIN_ID'],    # the run's claimed domain
               KAPVIK_DESCRIPTION=str(description),
               ROS_LOG_DIR=str(tmp_path / 'ros_log'),
               RCUTILS_LOGGING_BUFFERED_STREAM='0', PYTHONUNBUFFERED='1')
    env.pop('ROS_STATIC_PEERS', None)
    processes: list[Process] = []
    with two_hosts() as link:
        def start(name: str, host: str, command: list[str]) -> Process:
            process = Process(name, host, command, env, tmp_path)
            processes.append(process)
            return process

        try:
            # the loop on SCHED_FIFO, as on a robot: this machine is shared and busy
            plant = start('plant', link.host_a, _node(
                'plant_node', mode='realtime', exclusive_command=True, **PRIORITY))
            start('encoder', link.host_a, _node('encoder_node', mode='realtime', seed=3,
                                                **PRIORITY))
            controller = start('controller', link.host_b,
                               _node('controller_node', mode='realtime', **PRIORITY))
            start('planner', link.host_b, _node('planner_node', settle_timeout=30.0))
            recorder = start('recorder', link.host_b, _node('recorder_node', output=bag))
            # the first command crossed the link: the plant on host A releases its brakes
            plant.wait_for('brakes released')
            controller.wait_for('computed torque')
            # the driver: `kapvik move`, the commander joining the graph from host B
            driver = start('driver', link.host_b, [str(BIN / 'kapvik'), 'move', '--to', NUDGE,
                                                   '--json', '--timeout', str(WAIT)])
            result = json.loads(driver.wait_for(r'\{"event": "result".*\}').group(0))
            assert result['success'], result['message']
            assert 'exclusive' not in plant.text()   # one controller: no conflict reported

            link.cut()
            # commands stop arriving on host A: the watchdog brakes the arm
            plant.wait_for(r'no valid /effort_command for .* braking')
            recorder.stop()
        finally:
            for process in reversed(processes):
                process.stop()

    info = bag_reader.bag_info(bag)
    counts = {topic.name: topic.message_count for topic in info.topics}
    for topic in ('/effort_command', '/joint_states', '/plant/joint_states',
                  '/planned_trajectory', '/controller/state'):
        assert counts.get(topic, 0) > 0, f'{topic} not recorded on host B: {counts}'
    # the command answers the readings that crossed the link, stamp for stamp, from the
    # first reading the recorder has: it joined the running loop, and matches the readings
    # from host A (discovery across the link) seconds after the commands of its own host
    def stamps(topic: str) -> list[tuple[int, int]]:
        return [(message.message.header.stamp.sec, message.message.header.stamp.nanosec)
                for message in bag_reader.iter_decoded_messages(bag, [topic])]

    readings = stamps('/joint_states')
    commands = [stamp for stamp in stamps('/effort_command') if stamp >= readings[0]]
    recorded = set(readings)
    answered = collections.Counter(stamp in recorded for stamp in commands)
    assert answered[True] > 0.9 * len(commands) > 100, answered
