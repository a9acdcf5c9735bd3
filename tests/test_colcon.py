"""`make colcon` lays the workspace out as `ros2 run` expects, and every node starts from it."""

from __future__ import annotations

import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

from kapvik_bringup.sim import NODES

ROOT = pathlib.Path(__file__).resolve().parent.parent
INSTALL = ROOT / 'install'


@pytest.fixture(scope='module')
def colcon_install() -> pathlib.Path:
    build = subprocess.run(['bash', str(ROOT / 'tools' / 'colcon_build.sh')], cwd=ROOT,
                           capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    assert (INSTALL / 'setup.bash').is_file()
    return INSTALL


def test_every_package_is_built(colcon_install):
    for package in ('kapvik_interfaces', 'kapvik_common', 'kapvik_description',
                    'kapvik_dynamics', 'kapvik_encoder_sim', 'kapvik_planner',
                    'kapvik_controller', 'kapvik_recording', 'kapvik_bringup'):
        index = colcon_install / package / 'share' / 'ament_index' / 'resource_index'
        assert (index / 'packages' / package).is_file(), package
        assert (colcon_install / package / 'share' / package / 'package.xml').is_file()
    share = colcon_install / 'kapvik_description' / 'share' / 'kapvik_description'
    assert (share / 'config' / 'kapvik.yaml').is_file()
    assert (share / 'urdf' / 'kapvik.urdf').is_file()


@pytest.mark.parametrize('role', sorted(NODES))
def test_node_starts_from_the_install_layout(colcon_install, role, tmp_path):
    """What `ros2 run <pkg> <exe>` executes: install/<pkg>/lib/<pkg>/<exe>."""
    package, executable, _, _ = NODES[role]
    path = colcon_install / package / 'lib' / package / executable
    assert path.is_file() and os.access(path, os.X_OK), path
    arguments = ''
    if role == 'recorder':
        arguments = f' --ros-args -p output:={tmp_path / "bag"}'
    # The user's shell: source the workspace, then run the executable.
    script = f'source {colcon_install / "setup.bash"} && exec {path}{arguments}'
    environment = dict(os.environ, PYTHONUNBUFFERED='1',
                       AMENT_PREFIX_PATH=sys.prefix)
    process = subprocess.Popen(['bash', '-c', script], stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True, env=environment,
                               start_new_session=True)
    try:
        time.sleep(3.0)
        assert process.poll() is None, f'{executable} exited early:\n{process.stdout.read()}'
        os.killpg(process.pid, signal.SIGINT)
        output, _ = process.communicate(timeout=20)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    assert process.returncode == 0, output
    assert 'Traceback' not in output, output


def test_sourced_workspace_imports_the_installed_packages(colcon_install):
    script = (f'source {colcon_install / "setup.bash"} && {sys.executable} -c '
              '"import kapvik_dynamics, kapvik_description.model as m; '
              'print(kapvik_dynamics.__file__); print(m.default_description_path())"')
    output = subprocess.run(['bash', '-c', script], capture_output=True, text=True,
                            env=dict(os.environ, AMENT_PREFIX_PATH=sys.prefix), timeout=60)
    module_file, description = output.stdout.split()
    assert module_file.startswith(str(colcon_install)), output
    assert description.startswith(str(colcon_install)), output
