"""run_node, every node's main(): a SIGINT at any point of start-up ends the process cleanly.

Each case runs in a fresh interpreter, since run_node owns the process's rclpy context, with
the SIGINT (KeyboardInterrupt) raised at a chosen point instead of sent at a chosen time.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

PROBE = """
import sys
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

    def destroy_node(self):
        destroyed.append(True)
        return super().destroy_node()

if point == 'executor':
    rclpy.experimental.EventsExecutor = interrupted
code = run_node(Probe, [])
print('exit', code, 'destroyed', bool(destroyed))
sys.exit(code)
"""


@pytest.mark.parametrize(('point', 'destroyed'), [('constructor', False), ('executor', True)])
def test_a_sigint_during_start_up_exits_cleanly(point: str, destroyed: bool) -> None:
    result = subprocess.run([sys.executable, '-c', PROBE, point], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert 'Traceback' not in result.stderr, result.stderr
    assert result.stdout.split() == ['exit', '0', 'destroyed', str(destroyed)]
