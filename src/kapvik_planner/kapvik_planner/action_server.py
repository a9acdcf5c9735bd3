"""rclpy ActionServers: refused cancels that say so, and goals that no polled task runs.

CancellableActionServer: rclpy (Jazzy) answers a cancel request that its cancel callback
rejects with an empty goals_canceling list and return_code ERROR_NONE, which a client reads
as "accepted, nothing to do"; action_msgs/CancelGoal defines ERROR_REJECTED for it. It also
removes entries from the list it iterates over, which skips the goal after a removed one.
This subclass answers like rclpy otherwise.

DeferredActionServer and CoroutineActionServer: rclpy runs an accepted goal as a task
awaiting the server's execute callback until it returns the result. The EventsExecutor of
this rclpy resumes a waiting task again at once, so a goal that waits for the arm keeps a
core busy for as long as it runs (rclpy #1405): a realtime graph in one process spent a
core on it. Here no task polls a goal: a DeferredActionServer hands each accepted goal to
its owner, who ends it with finish() from a tick or a timer; a CoroutineActionServer runs
each goal's coroutine step by step, resuming it by a one-off task of the node's executor
once the Future it awaits (through until()) is done. Both end a goal as rclpy's
_execute_goal does after the coroutine: the terminal state, then the result response of
every result request of the goal.
"""

from __future__ import annotations

from collections.abc import Callable, Coroutine, Generator
from typing import Any

from action_msgs.srv import CancelGoal
from rclpy.action import ActionServer, CancelResponse
from rclpy.action.server import GoalEvent, RCLError, ServerGoalHandle
from rclpy.executors import await_or_execute
from rclpy.task import Future

from kapvik_planner.goal_outcomes import ABORTED, CANCELED, SUCCEEDED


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
        self.respond(goal_handle, result)

    def respond(self, goal_handle: ServerGoalHandle, result: Any) -> None:
        """Answer the result requests of a goal that has ended; one still active is aborted
        first, as rclpy does after an execute callback that set no terminal state."""
        if goal_handle.is_active:
            self._logger.warning('Goal state not set, assuming aborted. Goal ID: '
                                 f'{goal_handle.goal_id.uuid}')
            goal_handle.abort()
        response = self._action_type.Impl.GetResultService.Response()
        response.status = goal_handle.status
        response.result = result
        self._result_futures[bytes(goal_handle.goal_id.uuid)].set_result(response)


class CoroutineActionServer(DeferredActionServer):
    """Each accepted goal run by execute(goal_handle), a coroutine that sets the goal's
    terminal state and returns its result, awaiting rclpy Futures through until()."""

    def __init__(self, node: Any, action_type: Any, action_name: str,
                 execute: Callable[[ServerGoalHandle], Coroutine[Any, Any, Any]], *,
                 cancel_callback: Callable[[ServerGoalHandle], Any], **kwargs: Any) -> None:
        self._execute = execute
        super().__init__(node, action_type, action_name, on_goal=self._start,
                         cancel_callback=cancel_callback, **kwargs)

    def _start(self, goal_handle: ServerGoalHandle) -> None:
        goal_handle.execute()   # EXECUTING; its coroutine starts on the executor's next turn
        coroutine = self._execute(goal_handle)

        def step(_: Any = None) -> None:
            try:
                awaited = coroutine.send(None)
                if not isinstance(awaited, Future):
                    raise TypeError(f'a goal coroutine awaits rclpy Futures through until(), '
                                    f'not {awaited!r}')
            except StopIteration as stop:
                self.respond(goal_handle, stop.value)
                return
            except Exception as error:   # as rclpy: logged, an empty result, aborted
                coroutine.close()
                self._logger.error(f'Error raised in execute callback: {error!r}')
                self.respond(goal_handle, self._action_type.Result())
                return
            awaited.add_done_callback(lambda _: self._node.executor.create_task(step))

        self._node.executor.create_task(step)


class until:  # noqa: N801 (read as a verb: `await until(future)`)
    """Await an rclpy Future in a CoroutineActionServer's goal: the goal sleeps until the
    future is done (awaiting the future itself would have it polled)."""

    def __init__(self, future: Future) -> None:
        self.future = future

    def __await__(self) -> Generator[Future, None, Any]:
        while not self.future.done():
            yield self.future
        return self.future.result()


def _no_execute_callback(goal_handle: ServerGoalHandle) -> None:
    raise RuntimeError('a DeferredActionServer runs no execute callback')
