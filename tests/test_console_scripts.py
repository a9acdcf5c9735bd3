"""Every console script is installed in the venv where `ros2 run` and a shell find it."""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys

import pytest

from kapvik_bringup.graph import NODES

VENV = pathlib.Path(sys.prefix)


@pytest.mark.parametrize('role', sorted(NODES))
def test_node_executable_is_in_the_ros_layout_and_on_path(role):
    package, executable, _, _ = NODES[role]
    installed = VENV / 'lib' / package / executable   # what `ros2 run` would execute
    assert installed.is_file() and os.access(installed, os.X_OK), installed
    assert (VENV / 'bin' / executable).resolve() == installed.resolve()


def test_kapvik_cli_runs_and_lists_its_commands():
    output = subprocess.run([str(VENV / 'bin' / 'kapvik'), '--help'], capture_output=True,
                            text=True, timeout=60)
    assert output.returncode == 0, output.stderr
    for command in ('describe', 'fk', 'ik', 'jacobian', 'dynamics', 'plan', 'sim', 'bag',
                    'replay', 'plot'):
        assert command in output.stdout, command


def test_packages_import_in_a_fresh_interpreter():
    code = ('import kapvik_description, kapvik_dynamics.kinematics, kapvik_dynamics.dynamics, '
            'kapvik_planner.planning, kapvik_controller.control_law, '
            'kapvik_encoder_sim.encoder_model, kapvik_bringup.cli, kapvik_interfaces.srv')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=60, env={k: v for k, v in os.environ.items()
                                             if k != 'AMENT_PREFIX_PATH'})
    assert result.returncode == 0, result.stderr


PURE_MODULES = (
    'kapvik_description.model', 'kapvik_description.arrays', 'kapvik_description.mass_model',
    'kapvik_description.urdf',
    'kapvik_dynamics.kinematics', 'kapvik_dynamics.dynamics', 'kapvik_dynamics.plant',
    'kapvik_dynamics.pinocchio_model', 'kapvik_encoder_sim.encoder_model',
    'kapvik_planner.lspb', 'kapvik_planner.trajectory', 'kapvik_planner.planning',
    'kapvik_controller.control_law', 'kapvik_controller.estimator',
    'kapvik_controller.reference', 'kapvik_bringup.tracking_metrics',
    'kapvik_recording.mcap_schema', 'kapvik_recording.bag_writer', 'kapvik_recording.bag_reader',
    'kapvik_recording.plot', 'kapvik_recording.tf_cdr',
)


def test_the_core_never_imports_rclpy():
    """Pure core, thin nodes: the math is usable (and testable) without ROS."""
    code = ('import sys\n'
            f'for name in {PURE_MODULES!r}:\n'
            '    __import__(name)\n'
            "    assert 'rclpy' not in sys.modules, name\n")
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
