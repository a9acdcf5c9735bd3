"""An rclpy ActionServer whose refused cancel requests say so in their return code.

rclpy (Jazzy) answers a cancel request that its cancel callback rejects with an empty
goals_canceling list and return_code ERROR_NONE, which a client reads as "accepted, nothing
to do"; action_msgs/CancelGoal defines ERROR_REJECTED for it. It also removes entries from
the list it iterates over, which skips the goal after a removed one. This subclass answers
like rclpy otherwise.
"""

from __future__ import annotations

from typing import Any

from action_msgs.srv import CancelGoal
from rclpy.action import ActionServer, CancelResponse
from rclpy.action.server import GoalEvent, RCLError
from rclpy.executors import await_or_execute


class CancellableActionServer(ActionServer):
    async def _execute_cancel_request(self, request_header_and_message: Any) -> None:
        request_header, cancel_request = request_header_and_message
        with self._lock:
            cancel_response = self._handle.process_cancel_request(
                cancel_request, self._action_type.Impl.CancelGoalService.Response)
        asked = list(cancel_response.goals_canceling)
        canceling = []
        for goal_info in asked:
            goal_handle = self._goal_handles.get(bytes(goal_info.goal_id.uuid))
            if goal_handle is None:
                continue
            response = await await_or_execute(self._cancel_callback, goal_handle)
            if response != CancelResponse.ACCEPT:
                continue
            try:
                goal_handle._update_state(GoalEvent.CANCEL_GOAL)
            except RCLError:
                continue   # it ended in the meantime
            canceling.append(goal_info)
        cancel_response.goals_canceling = canceling
        if asked and not canceling \
                and cancel_response.return_code == CancelGoal.Response.ERROR_NONE:
            cancel_response.return_code = CancelGoal.Response.ERROR_REJECTED
        try:
            self._handle.send_cancel_response(request_header, cancel_response)
        except RCLError:
            self._logger.warning('failed to send a cancel response (the client may be gone)')
