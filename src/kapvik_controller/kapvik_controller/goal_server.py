"""An rclpy ActionServer whose goals are finished by a call, not by an execute coroutine.

rclpy runs an accepted goal as a task awaiting the server's execute callback until it
returns the result. The EventsExecutor of this rclpy resumes a waiting task again at once,
so a goal that waits for the arm keeps a core busy for as long as it runs (rclpy #1405,
kapvik_common.node_main); the controller has to stay on that executor for its loop. Here
no task runs a goal: the handle_accepted callback (on_goal) takes the goal handle, calls
its execute() to mark it EXECUTING, and the owner ends it later from its tick or a timer
with finish(), which does what rclpy's _execute_goal does after the coroutine: the
terminal state, then the result response of every result request of the goal. Cancel
requests are answered as kapvik_planner.action_server.CancellableActionServer does.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rclpy.action.server import ServerGoalHandle

from kapvik_controller.trajectory_follower import ABORTED, CANCELED, SUCCEEDED
from kapvik_planner.action_server import CancellableActionServer


class DeferredActionServer(CancellableActionServer):
    """on_goal(goal_handle) gets every accepted goal; finish() ends it."""

    def __init__(self, node: Any, action_type: Any, action_name: str, *,
                 on_goal: Callable[[ServerGoalHandle], None],
                 cancel_callback: Callable[[ServerGoalHandle], Any], **kwargs: Any) -> None:
        super().__init__(node, action_type, action_name, _no_execute_callback,
                         handle_accepted_callback=on_goal, cancel_callback=cancel_callback,
                         **kwargs)

    def notify_execute(self, goal_handle: ServerGoalHandle, execute_callback: Any) -> None:
        """goal_handle.execute() has marked the goal EXECUTING: no task runs it."""

    def finish(self, goal_handle: ServerGoalHandle, status: str, result: Any) -> None:
        """End the goal SUCCEEDED, ABORTED or CANCELED with result (action_type.Result)."""
        transitions = {SUCCEEDED: goal_handle.succeed, ABORTED: goal_handle.abort,
                       CANCELED: goal_handle.canceled}
        transitions[status]()
        response = self._action_type.Impl.GetResultService.Response()
        response.status = goal_handle.status
        response.result = result
        self._result_futures[bytes(goal_handle.goal_id.uuid)].set_result(response)


def _no_execute_callback(goal_handle: ServerGoalHandle) -> None:
    raise RuntimeError('a DeferredActionServer runs no execute callback')
