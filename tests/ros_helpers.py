"""Helpers for in-process rclpy tests: executors that end with their test, spinning until
something holds; and the guard that keeps the tests of the pure cores free of ROS contexts."""

from __future__ import annotations

from collections.abc import Callable, Iterator
import contextlib
import functools
from typing import Any

from kapvik_common import executors

# Test modules of the pure cores (and of the bag format): their tests, except those that ask
# for the ros_context fixture (test_encoder's node tests, say), must run without any rclpy
# Context, so that they stay what they claim to be. conftest enforces it.
PURE_TEST_MODULES: frozenset[str] = frozenset({
    'test_bag_writer', 'test_base_wrench', 'test_cdr', 'test_check_thread', 'test_clearance',
    'test_code_shape',
    'test_control_law', 'test_control_msgs', 'test_description', 'test_docs', 'test_domain',
    'test_dynamics', 'test_encoder', 'test_estimator', 'test_foxglove_commands', 'test_goals',
    'test_graph_parameters',
    'test_imu_model', 'test_joint_state_io', 'test_kinematics', 'test_lspb',
    'test_manipulability', 'test_mass_model_urdf', 'test_mismatch', 'test_mission_sequencer',
    'test_mission_slope', 'test_motion_monitor', 'test_motions', 'test_moveit_config',
    'test_package_layout', 'test_path_planning', 'test_planning', 'test_plant', 'test_plot',
    'test_power', 'test_slope', 'test_sortie', 'test_sparse_trajectory', 'test_sweep_envelope',
    'test_sweep_report', 'test_sweep_spec', 'test_tf2_msgs', 'test_time_optimal',
    'test_timing', 'test_trajectory_files', 'test_trajectory_follower', 'test_trajectory_io',
    'test_trajectory_validation', 'test_workspace', 'test_yaml_io',
})


class RosContextInPureTest(AssertionError):
    """A test of a pure module created or initialised an rclpy Context."""


_forbidding: list[str] = []      # what forbids contexts now (a test id), innermost last


def ros_contexts_forbidden() -> bool:
    return bool(_forbidding)


@contextlib.contextmanager
def no_ros_context(reason: str) -> Iterator[None]:
    """Inside the block, creating or initialising an rclpy Context raises
    RosContextInPureTest (once install_context_guard has run)."""
    _forbidding.append(reason)
    try:
        yield
    finally:
        _forbidding.pop()


def install_context_guard() -> None:
    """Make rclpy's Context refuse to be created or initialised inside no_ros_context.

    Both are guarded: rclpy.init() without a context initialises the default one, which a
    node test may have created already."""
    from rclpy.context import Context

    if getattr(Context, '_kapvik_guarded', False):
        return

    def refusing(method: Callable[..., Any], verb: str) -> Callable[..., Any]:
        @functools.wraps(method)
        def guarded(self: Any, *args: Any, **kwargs: Any) -> Any:
            if _forbidding:
                raise RosContextInPureTest(
                    f'{_forbidding[-1]} {verb} an rclpy Context: tests of pure modules run '
                    'without ROS (ask for the ros_context fixture in a node test)')
            return method(self, *args, **kwargs)
        return guarded

    Context.__init__ = refusing(Context.__init__, 'created')   # type: ignore[method-assign]
    Context.init = refusing(Context.init, 'initialised')       # type: ignore[method-assign]
    Context._kapvik_guarded = True                             # type: ignore[attr-defined]

# The EventsExecutors of each context (by id), shut down when the ros_context fixture ends.
_executors: dict[int, list[Any]] = {}


def events_executor(context: Any) -> Any:
    """An EventsExecutor on context, shut down with the test's context at the latest.

    Until an EventsExecutor is shut down (or collected), it keeps every node it ever
    spun alive underneath, even after remove_node() and destroy_node(): the node stays in
    the DDS graph and serves its latched messages to later tests."""
    from rclpy.experimental import EventsExecutor

    executor = EventsExecutor(context=context)
    _executors.setdefault(id(context), []).append(executor)
    return executor


def executors_of(context: Any) -> list[Any]:
    """The EventsExecutors made on context by events_executor, forgotten here."""
    return _executors.pop(id(context), [])


def spin_until(executor: Any, condition: Callable[[], bool], timeout: float = 10.0,
               step: float = 0.01) -> bool:
    """kapvik_common.executors.spin_until with the tests' defaults (10 s, 10 ms steps)."""
    return executors.spin_until(executor, condition, timeout, step)


def spin_until_future(executor: Any, future: Any, timeout: float = 10.0) -> Any:
    """Spin until the future is done; return its result or raise TimeoutError."""
    if not spin_until(executor, future.done, timeout):
        raise TimeoutError(f'future not done after {timeout} s')
    return future.result()
