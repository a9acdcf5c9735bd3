"""kapvik_planner.action_server's CoroutineActionServer: a goal's coroutine sleeps until the
Future it awaits is done (never polled), ends with the state it set, and a coroutine that
fails ends its goal ABORTED with an empty result, as rclpy's execute does."""

from __future__ import annotations

from collections.abc import Callable, Coroutine, Generator, Iterator
from typing import Any

from action_msgs.msg import GoalStatus
import pytest
from rclpy.action import ActionClient, CancelResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.node import Node
from rclpy.task import Future

from kapvik_interfaces.action import MoveToConfiguration
from kapvik_planner.action_server import CoroutineActionServer, until
from ros_helpers import events_executor, spin_until, spin_until_future


class CountedUntil(until):
    """until(), counting how often the goal's coroutine was resumed while it waited."""

    def __init__(self, future: Future) -> None:
        super().__init__(future)
        self.resumed = 0

    def __await__(self) -> Generator[Future, None, Any]:
        while not self.future.done():
            yield self.future
            self.resumed += 1
        return self.future.result()


Execute = Callable[[ServerGoalHandle], Coroutine[Any, Any, Any]]


class Rig:
    def __init__(self, context: Any, execute: Execute) -> None:
        self.executor = events_executor(context)
        self.node = Node('coroutine_action_server_test', context=context)
        self.server = CoroutineActionServer(self.node, MoveToConfiguration, 'move', execute,
                                            cancel_callback=lambda _: CancelResponse.ACCEPT)
        self.client = ActionClient(self.node, MoveToConfiguration, 'move')
        self.executor.add_node(self.node)
        assert spin_until(self.executor, self.client.server_is_ready)

    def send(self, configuration: str) -> Any:
        """The goal's result response (status and result) once it has ended."""
        accepted = spin_until_future(self.executor, self.client.send_goal_async(
            MoveToConfiguration.Goal(configuration=configuration)))
        assert accepted.accepted
        return spin_until_future(self.executor, accepted.get_result_async())


@pytest.fixture
def rig_of(ros_context: Any) -> Iterator[Callable[[Execute], Rig]]:
    yield lambda execute: Rig(ros_context, execute)


def test_a_goal_sleeps_until_its_future_is_done_then_ends_with_its_result(rig_of) -> None:
    waits: list[CountedUntil] = []
    states: list[int] = []

    async def execute(goal_handle: ServerGoalHandle) -> Any:
        arrived: Future = Future()
        rig.node.create_timer(0.3, lambda: arrived.done() or arrived.set_result('arrived'))
        waits.append(CountedUntil(arrived))
        states.append(goal_handle.status)
        message = await waits[-1]
        goal_handle.succeed()
        return MoveToConfiguration.Result(success=True, message=f'{message} at '
                                          f'{goal_handle.request.configuration}')

    rig = rig_of(execute)
    response = rig.send('stowage')
    assert response.status == GoalStatus.STATUS_SUCCEEDED
    assert response.result.message == 'arrived at stowage'
    assert states == [GoalStatus.STATUS_EXECUTING]
    assert waits[0].resumed == 1     # once, when done: rclpy's task is resumed at every turn


def test_a_goal_coroutine_that_fails_ends_aborted_with_an_empty_result(rig_of) -> None:
    async def execute(goal_handle: ServerGoalHandle) -> Any:
        if goal_handle.request.configuration == 'bare':
            await Future()        # a Future awaited without until(): refused
        raise ValueError('no such configuration')

    rig = rig_of(execute)
    for configuration in ('moon', 'bare'):
        response = rig.send(configuration)
        assert response.status == GoalStatus.STATUS_ABORTED
        assert response.result == MoveToConfiguration.Result()


def test_a_goal_that_sets_no_state_is_aborted_with_its_result(rig_of) -> None:
    async def execute(goal_handle: ServerGoalHandle) -> Any:
        return MoveToConfiguration.Result(message='forgot to end the goal')

    response = rig_of(execute).send('stowage')
    assert response.status == GoalStatus.STATUS_ABORTED
    assert response.result.message == 'forgot to end the goal'
