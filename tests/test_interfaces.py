"""kapvik_interfaces, built by rosidl into the venv, work through rclpy in-process."""

from __future__ import annotations

from rclpy.action import ActionClient, ActionServer
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from kapvik_description.description_node import DescriptionNode
from kapvik_interfaces.action import MoveToConfiguration as MoveAction
from kapvik_interfaces.msg import ControllerState, NamedConfiguration, PlannerStatus, PlantStatus
from kapvik_interfaces.srv import ListConfigurations, MoveToConfiguration
from ros_helpers import events_executor, spin_until, spin_until_future


def test_message_defaults_and_constants():
    request = MoveToConfiguration.Request()
    assert request.duration_scale == 1.0 and request.preempt is False
    assert (PlannerStatus.IDLE, PlannerStatus.MOVING, PlannerStatus.SETTLING) == (0, 1, 2)
    assert MoveAction.Goal().duration_scale == 1.0
    for message_type in (ControllerState, PlantStatus, NamedConfiguration):
        assert hasattr(message_type(), 'joint_names') or hasattr(message_type(), 'positions')


def test_service_and_action_round_trip(ros_context):
    server = Node('interface_server', context=ros_context)
    client_node = Node('interface_client', context=ros_context)
    executor = events_executor(ros_context)
    executor.add_node(server)
    executor.add_node(client_node)

    def move(request, response):
        response.accepted = request.configuration == 'navigation'
        response.message = f'asked for {request.configuration} x{request.duration_scale}'
        response.planned_duration = 110.0 * request.duration_scale
        response.trajectory.joint_names = ['azimuth_joint']
        return response

    def list_configurations(request, response):
        response.configurations = [
            NamedConfiguration(name='stowage', positions=[0.0, 1.57, 0.0, 0.0])]
        response.current_configuration = 'stowage'
        return response

    def execute(goal_handle):
        feedback = MoveAction.Feedback(progress=0.5, tracking_error=[0.0] * 4)
        goal_handle.publish_feedback(feedback)
        goal_handle.succeed()
        return MoveAction.Result(success=True, message=goal_handle.request.configuration,
                                 final_error=[1e-5] * 4)

    server.create_service(MoveToConfiguration, 'move_to_configuration', move)
    server.create_service(ListConfigurations, 'list_configurations', list_configurations)
    ActionServer(server, MoveAction, 'move_to_configuration', execute)

    service_client = client_node.create_client(MoveToConfiguration, 'move_to_configuration')
    assert spin_until(executor, service_client.service_is_ready, 10.0)
    response = spin_until_future(executor, service_client.call_async(
        MoveToConfiguration.Request(configuration='navigation', duration_scale=2.0)))
    assert response.accepted and response.planned_duration == 220.0
    assert response.trajectory.joint_names == ['azimuth_joint']

    list_client = client_node.create_client(ListConfigurations, 'list_configurations')
    assert spin_until(executor, list_client.service_is_ready, 10.0)
    listed = spin_until_future(executor, list_client.call_async(ListConfigurations.Request()))
    assert [config.name for config in listed.configurations] == ['stowage']

    feedback = []
    action_client = ActionClient(client_node, MoveAction, 'move_to_configuration')
    assert spin_until(executor, action_client.server_is_ready, 10.0)
    goal_handle = spin_until_future(executor, action_client.send_goal_async(
        MoveAction.Goal(configuration='sample_retrieval'),
        feedback_callback=lambda msg: feedback.append(msg.feedback.progress)))
    assert goal_handle.accepted
    result = spin_until_future(executor, goal_handle.get_result_async()).result
    assert result.success and result.message == 'sample_retrieval'
    assert list(result.final_error) == [1e-5] * 4
    assert spin_until(executor, lambda: feedback == [0.5], 5.0)


def test_robot_description_is_latched(ros_context):
    """A subscriber that joins after the publication still gets the URDF."""
    publisher = DescriptionNode(context=ros_context)
    listener = Node('late_listener', context=ros_context)
    executor = events_executor(ros_context)
    executor.add_node(publisher)
    executor.add_node(listener)
    received = []
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    listener.create_subscription(String, 'robot_description',
                                 lambda msg: received.append(msg.data), latched)
    assert spin_until(executor, lambda: bool(received), 10.0)
    assert '<robot' in received[0] and 'shoulder_joint' in received[0]
