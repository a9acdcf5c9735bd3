"""run_node, every node's main(): a SIGINT at any point of start-up ends the process cleanly.

Each case runs in a fresh interpreter, since run_node owns the process's rclpy context, with
the SIGINT raised at a chosen point instead of sent at a chosen time: as a KeyboardInterrupt,
or as what rclpy's own SIGINT handler does, a shutdown of the context, so that the executor
made next fails on it (RCLError).
"""

from __future__ import annotations

import subprocess
import sys

import pytest

PROBE = """
import sys
import rclpy
import rclpy.executors
import rclpy.experimental
from rclpy.node import Node
from kapvik_common.node_main import run_node

def interrupted(*args, **kwargs):
    raise KeyboardInterrupt

point = sys.argv[1]
destroyed = []

class Probe(Node):
    def __init__(self):
        if point == 'constructor':
            interrupted()
        super().__init__('node_main_probe')
        if point == 'wall_clock_loop':   # runs on the SingleThreadedExecutor, then stops
            self.create_timer(0.05, self.stop_after_a_tick)
        # the nodes that run on the SingleThreadedExecutor
        self.wall_clock_loop = point in ('wall_clock_loop', 'single_threaded_executor_shut_down')

    def stop_after_a_tick(self):
        print('spun by', type(self.executor).__mro__[1].__name__)
        self.context.shutdown()

    def destroy_node(self):
        destroyed.append(True)
        return super().destroy_node()

def made_on_a_shut_down_context(make_executor):
    def make(*args, **kwargs):
        rclpy.get_default_context().handle.shutdown()   # what rclpy's SIGINT handler does
        return make_executor(*args, **kwargs)
    return make

if point in ('executor', 'wall_clock_loop'):
    rclpy.experimental.EventsExecutor = interrupted
if point == 'events_executor_shut_down':
    rclpy.experimental.EventsExecutor = made_on_a_shut_down_context(
        rclpy.experimental.EventsExecutor)
if point == 'single_threaded_executor_shut_down':
    rclpy.executors.Executor.__init__ = made_on_a_shut_down_context(
        rclpy.executors.Executor.__init__)
code = run_node(Probe, [])
print('exit', code, 'destroyed', bool(destroyed))
sys.exit(code)
"""


@pytest.mark.parametrize(('point', 'destroyed'), [
    ('constructor', False), ('executor', True), ('events_executor_shut_down', True),
    ('single_threaded_executor_shut_down', True)])
def test_a_sigint_during_start_up_exits_cleanly(point: str, destroyed: bool) -> None:
    result = subprocess.run([sys.executable, '-c', PROBE, point], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert 'Traceback' not in result.stderr, result.stderr
    assert result.stdout.split()[-4:] == ['exit', '0', 'destroyed', str(destroyed)]


def test_a_node_with_a_wall_clock_loop_spins_on_the_single_threaded_executor() -> None:
    result = subprocess.run([sys.executable, '-c', PROBE, 'wall_clock_loop'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ['spun', 'by', 'SingleThreadedExecutor', 'exit', '0',
                                     'destroyed', 'True']


SIGNALLED = """
import os, signal, sys, threading, time
from rclpy.node import Node
from std_msgs.msg import Float64
from kapvik_common.node_main import run_node

class Busy(Node):
    # its subscription callback is in Python code most of the time, where a SIGINT lands
    def __init__(self):
        super().__init__('node_main_busy')
        self.publisher = self.create_publisher(Float64, 'node_main_busy', 10)
        self.create_subscription(Float64, 'node_main_busy', self.on_message, 10)
        self.create_timer(0.02, lambda: self.publisher.publish(Float64(data=1.0)))
        threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGINT)).start()

    def on_message(self, msg):
        started = time.monotonic()
        while time.monotonic() - started < 0.015:
            pass

code = run_node(Busy, [])
print('exit', code)
sys.exit(code)
"""


def test_a_sigint_in_a_callback_is_a_clean_stop() -> None:
    """A real SIGINT, landing in a subscription callback: rclpy shuts the context down and
    the node stops, with no KeyboardInterrupt in the callback (the EventsExecutor logged
    that one as FATAL)."""
    result = subprocess.run([sys.executable, '-c', SIGNALLED], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ['exit', '0']
    for problem in ('FATAL', 'Traceback', 'KeyboardInterrupt'):
        assert problem not in result.stderr, result.stderr
