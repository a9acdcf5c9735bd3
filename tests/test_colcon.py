"""`make colcon` lays the workspace out as `ros2 run` expects, and every node starts from it."""

from __future__ import annotations

import os
import pathlib
import re
import signal
import subprocess
import sys
import threading

import pytest

from kapvik_bringup.graph import NODES

ROOT = pathlib.Path(__file__).resolve().parent.parent
INSTALL = ROOT / 'install'
# What each node logs once its constructor is through: it has started.
STARTED = {
    'description': re.compile(r'publishing .* on /robot_description'),
    'plant': re.compile(r'\w+ plant at '),
    'encoder': re.compile(r'\w+ encoder: sigma '),
    'controller': re.compile(r'\w+ computed torque at '),
    'planner': re.compile(r'planning between '),
    'recorder': re.compile(r'recording to '),
    'foxglove_bridge': re.compile(r'Foxglove WebSocket server on ws://'),
}
START_TIMEOUT = 120.0    # s: generous, the machines are shared


class OutputWatcher:
    """Collects a process's output lines on a thread; tells when one matches."""

    def __init__(self, process: subprocess.Popen[str], pattern: re.Pattern[str]) -> None:
        self.lines: list[str] = []
        self.matched = False
        self._settled = threading.Event()     # a line matched, or the output ended
        self._thread = threading.Thread(target=self._read, args=(process, pattern),
                                        daemon=True)
        self._thread.start()

    def _read(self, process: subprocess.Popen[str], pattern: re.Pattern[str]) -> None:
        assert process.stdout is not None
        for line in process.stdout:
            self.lines.append(line)
            if not self.matched and pattern.search(line):
                self.matched = True
                self._settled.set()
        self._settled.set()

    def wait(self, timeout: float) -> bool:
        """True once a line matched; False if the output ended first or timeout s passed."""
        self._settled.wait(timeout)
        return self.matched

    def output(self, timeout: float = 20.0) -> str:
        self._thread.join(timeout)
        return ''.join(self.lines)


@pytest.fixture(scope='module')
def colcon_install() -> pathlib.Path:
    # A -j in MAKEFLAGS: colcon then gives ninja no -l<cores>, which on a machine busy with
    # the rest of a parallel suite would run one compile at a time.
    build = subprocess.run(['bash', str(ROOT / 'tools' / 'colcon_build.sh')], cwd=ROOT,
                           env=dict(os.environ, MAKEFLAGS='-j4'),
                           capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    assert (INSTALL / 'setup.bash').is_file()
    return INSTALL


def test_every_package_is_built(colcon_install):
    for package in ('kapvik_interfaces', 'kapvik_common', 'kapvik_description',
                    'kapvik_dynamics', 'kapvik_encoder_sim', 'kapvik_planner',
                    'kapvik_controller', 'kapvik_recording', 'kapvik_foxglove_bridge',
                    'kapvik_bringup'):
        index = colcon_install / package / 'share' / 'ament_index' / 'resource_index'
        assert (index / 'packages' / package).is_file(), package
        assert (colcon_install / package / 'share' / package / 'package.xml').is_file()
    share = colcon_install / 'kapvik_description' / 'share' / 'kapvik_description'
    assert (share / 'config' / 'kapvik.yaml').is_file()
    assert (share / 'urdf' / 'kapvik.urdf').is_file()
    for name in ('kapvik.srdf', 'moveit_controllers.yaml', 'joint_limits.yaml'):
        assert (share / 'config' / name).is_file(), name
    # control_msgs is the underlay's (the venv's, from make setup), never built here
    assert not (colcon_install / 'control_msgs').exists()


@pytest.mark.parametrize('role', sorted(NODES))
def test_node_starts_from_the_install_layout(colcon_install, role, tmp_path):
    """What `ros2 run <pkg> <exe>` executes: install/<pkg>/lib/<pkg>/<exe>."""
    package, executable, _, _ = NODES[role]
    assert role in STARTED, f'no start-up line known for {role}: add it to STARTED'
    path = colcon_install / package / 'lib' / package / executable
    assert path.is_file() and os.access(path, os.X_OK), path
    arguments = ''
    if role == 'recorder':
        arguments = f' --ros-args -p output:={tmp_path / "bag"}'
    elif role == 'foxglove_bridge':
        arguments = ' --ros-args -p port:=0'   # a free port: 8765 may be taken here
    # The user's shell: source the workspace, then run the executable.
    script = f'source {colcon_install / "setup.bash"} && exec {path}{arguments}'
    environment = dict(os.environ, PYTHONUNBUFFERED='1',
                       AMENT_PREFIX_PATH=sys.prefix)
    process = subprocess.Popen(['bash', '-c', script], stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True, env=environment,
                               start_new_session=True)
    watcher = OutputWatcher(process, STARTED[role])
    try:
        started = watcher.wait(START_TIMEOUT)
        assert process.poll() is None, f'{executable} exited early:\n{watcher.output()}'
        assert started, f'{executable} logged no start-up line:\n{"".join(watcher.lines)}'
        os.killpg(process.pid, signal.SIGINT)
        process.wait(timeout=60)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    output = watcher.output()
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


def test_build_stops_without_control_msgs_on_the_underlay(tmp_path):
    """src/control_msgs is never built by colcon: an underlay without one is an error."""
    build = subprocess.run(['bash', str(ROOT / 'tools' / 'colcon_build.sh')], cwd=ROOT,
                           env=dict(os.environ, KAPVIK_VENV=str(tmp_path)),
                           capture_output=True, text=True, timeout=60)
    assert build.returncode == 1
    assert f'no control_msgs in {tmp_path}: run make setup' in build.stderr
