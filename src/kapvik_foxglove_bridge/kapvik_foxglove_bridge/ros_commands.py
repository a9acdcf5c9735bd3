"""The bridge's command capabilities on the ROS side: services, parameters, client publishing.

What the official foxglove_bridge (C++) does, with rclpy (kapvik_foxglove_bridge.commands
holds the mapping):

- services: every service of the graph is advertised with its request and response schemas;
  a call is deserialized into the service's Request class (imported from its `pkg/srv/Type`
  name), sent by an rclpy client and its response serialized back (`cdr`). A service that
  is not there, a call that is not answered within `command_timeout`, or a request that
  does not parse ends in the protocol's serviceCallFailure with the reason.
- parameters: get, set and list through each node's rcl_interfaces services
  (`/node/list_parameters`, `get_parameters`, `set_parameters`), names `/node.name`; a
  refused set is reported to the clients as a warning status. parametersSubscribe reads
  /parameter_events while a client watches any parameter and pushes the watched changes.
- clientPublish: a client's channel becomes a ROS publisher of its type (QoS matching the
  topic's endpoints), `cdr` messages are published as they come, `json` ones encoded first.

The server calls in from its own threads. Everything rclpy is done on the node's thread: a
request is queued as a job (run by the node's wall timer) and the server's thread waits
for its answer, as rclpy's Client.call waits for call_async.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import functools
import queue
import threading
import time
from typing import Any, TypeVar

import foxglove
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message

from kapvik_foxglove_bridge.commands import (
    BYTES,
    FLOAT64,
    FLOAT64_ARRAY,
    VALUE_FIELDS,
    CommandError,
    NativeValue,
    ParameterSubscriptions,
    Publication,
    ServiceSpec,
    ServiceTable,
    cdr_message,
    fully_qualified,
    json_encoder,
    names_by_node,
    native_value,
    parameter_name,
    publication,
    publisher_qos,
    ros_value,
    split_parameter_name,
)
from kapvik_recording import mcap_schema

T = TypeVar('T')
Job = Callable[[], None]
READY_POLL = 0.01             # wall s between checks that a service server is there
PARAMETER_SERVICES = ('list_parameters', 'get_parameters', 'set_parameters')
# the SDK's type hints (its ParameterType is not hashable: a list of pairs)
HINT_TYPES = ((FLOAT64, foxglove.ParameterType.Float64),
              (FLOAT64_ARRAY, foxglove.ParameterType.Float64Array),
              (BYTES, foxglove.ParameterType.ByteArray))


def to_foxglove(name: str, value: NativeValue) -> foxglove.Parameter:
    kind = next((kind for hint, kind in HINT_TYPES if hint == value.hint), None)
    return foxglove.Parameter(name, value=value.value, type=kind)


def from_foxglove(parameter: Any) -> NativeValue:
    hint = next((hint for hint, kind in HINT_TYPES if kind == parameter.type), None)
    return NativeValue(parameter.get_value(), hint)


class RosCommands:
    """The command capabilities of one bridge node (see the module docstring)."""

    def __init__(self, node: Node, server: Callable[[], Any], jobs: queue.SimpleQueue[Job],
                 timeout: float) -> None:
        self.node = node
        self._server = server            # the WebSocket server (made after this object)
        self._jobs = jobs
        self.timeout = timeout
        self.services = ServiceTable()
        self.watched = ParameterSubscriptions()
        self._clients: dict[tuple[str, str], Any] = {}     # (service, type) -> rclpy client
        self._publications: dict[tuple[int, int], tuple[Publication, Any]] = {}
        self._events: Any = None                            # /parameter_events subscription
        self.unresponsive: set[str] = set()                 # nodes left out of a listing
        self.published = 0                                  # client messages sent to ROS

    # -- the node's thread, and waiting for it -----------------------------------------------
    def _on_node(self, work: Callable[[], T], timeout: float) -> T:
        """Run work on the node's thread and return its value (from a server thread). Work
        not begun by the timeout never runs: a request the client was told had failed must
        not reach the graph later."""
        done = threading.Event()
        lock = threading.Lock()
        box: list[tuple[bool, Any]] = []

        def job() -> None:
            with lock:
                if box:
                    return   # given up on
                try:
                    box.append((True, work()))
                except Exception as error:   # handed to the waiting thread
                    box.append((False, error))
            done.set()

        self._jobs.put(job)
        if not done.wait(max(timeout, 0.0)):
            with lock:
                if not box:
                    box.append((False, TimeoutError(
                        f'the bridge node did not get to the request within '
                        f'{self.timeout:g} s')))
        succeeded, value = box[0]
        if not succeeded:
            raise value
        return value

    def _client(self, name: str, service_type: Any) -> Any:
        key = (name, f'{service_type.__module__}.{service_type.__name__}')
        client = self._clients.get(key)
        if client is None:
            client = self._clients[key] = self.node.create_client(service_type, name)
        return client

    def call(self, calls: Sequence[tuple[str, Any, Any]], timeout: float | None = None
             ) -> list[Any]:
        """Call services from a server thread: (name, type, request) each; their responses,
        or for each that failed a CommandError or TimeoutError saying why."""
        if not calls:
            return []
        deadline = time.monotonic() + (self.timeout if timeout is None else timeout)
        clients = self._on_node(lambda: [self._client(name, kind) for name, kind, _ in calls],
                                deadline - time.monotonic())
        while not all(_ready(client) for client in clients) and time.monotonic() < deadline:
            time.sleep(READY_POLL)
        answered = threading.Semaphore(0)

        def send() -> list[Any]:
            futures = []
            for client, (_, _, request) in zip(clients, calls, strict=True):
                future = client.call_async(request) if _ready(client) else None
                if future is None:
                    answered.release()
                else:
                    future.add_done_callback(lambda _: answered.release())
                futures.append(future)
            return futures

        futures = self._on_node(send, deadline - time.monotonic())
        for _ in futures:
            if not answered.acquire(timeout=max(deadline - time.monotonic(), 0.0)):
                break
        results = [self._result(name, future) for (name, _, _), future
                   in zip(calls, futures, strict=True)]
        late = [(client, future) for client, future in zip(clients, futures, strict=True)
                if future is not None and not future.done()]
        if late:   # no answer will be waited for: forget them
            self._jobs.put(functools.partial(_forget, late))
        return results

    def _result(self, name: str, future: Any) -> Any:
        if future is None:
            return CommandError(f'service {name} is not available')
        if not future.done():
            return TimeoutError(f'service {name} did not answer within {self.timeout:g} s')
        if future.exception() is not None:
            return CommandError(f'service {name} failed: {future.exception()}')
        return future.result()

    # -- services ----------------------------------------------------------------------------
    def discover_services(self) -> tuple[list[ServiceSpec], list[ServiceSpec]]:
        """Bring the service table in step with the graph (node thread): (added, removed)."""
        changes = self.services.update(self.node.get_service_names_and_types())
        for spec in changes.removed:
            for key in [key for key in self._clients if key[0] == spec.name]:
                self.node.destroy_client(self._clients.pop(key))
        for name, reason in list(self.services.skipped.items()):
            self.node.get_logger().warning(f'not advertising service {name}: {reason}')
            self.services.skipped.pop(name)
        return list(changes.added), list(changes.removed)

    def handler(self, spec: ServiceSpec) -> Callable[[Any], bytes]:
        return functools.partial(self.call_service, spec)

    def call_service(self, spec: ServiceSpec, request: Any) -> bytes:
        """A client's call (server thread): its response as CDR; an exception's text is the
        failure the client gets."""
        if request.encoding != 'cdr':
            raise CommandError(f'{spec.name} takes cdr requests, not {request.encoding!r}')
        try:
            service_type = mcap_schema.import_message_class(spec.type_name)
        except mcap_schema.SchemaError as error:
            raise CommandError(str(error)) from None
        try:
            ros_request = deserialize_message(bytes(request.payload), service_type.Request)
        except Exception as error:   # rclpy raises its own error types
            raise CommandError(f'not a {spec.request_type}: {error}') from None
        [response] = self.call([(spec.name, service_type, ros_request)])
        if isinstance(response, Exception):
            raise response
        return bytes(serialize_message(response))

    # -- parameters --------------------------------------------------------------------------
    def _parameter_nodes(self) -> list[str]:
        """The graph's nodes that serve their parameters, but this one and those that did
        not answer before (node thread)."""
        services = {name for name, _ in self.node.get_service_names_and_types()}
        own = self.node.get_fully_qualified_name()
        nodes = (fully_qualified(name, namespace)
                 for name, namespace in self.node.get_node_names_and_namespaces())
        return sorted({node for node in nodes if node != own and node not in self.unresponsive
                       and all(f'{node}/{service}' in services
                               for service in PARAMETER_SERVICES)})

    def get_parameters(self, full_names: Sequence[str]) -> list[foxglove.Parameter]:
        """A client's getParameters (server thread); no names: every node's every one, but
        of the nodes that once did not answer (foxglove_bridge's default too: Foxglove asks
        for all of them every few seconds, and each would wait for the timeout)."""
        from rcl_interfaces.srv import ListParameters

        if full_names:
            wanted = names_by_node(full_names)
        else:
            nodes = self._on_node(self._parameter_nodes, self.timeout)
            listed = self.call([(f'{node}/list_parameters', ListParameters,
                                 ListParameters.Request()) for node in nodes])
            wanted = {node: list(answer.result.names) for node, answer
                      in zip(nodes, listed, strict=True) if not self._failed(node, answer)}
        values = self._values(wanted)
        return [to_foxglove(name, value) for name, (_, value) in values.items()
                if value.value is not None]

    def _values(self, wanted: dict[str, list[str]]) -> dict[str, tuple[int, NativeValue]]:
        """/node.name -> (ROS type code, value) of the parameters asked of each node."""
        from rcl_interfaces.srv import GetParameters

        nodes = [node for node, names in wanted.items() if names]
        answers = self.call([(f'{node}/get_parameters', GetParameters,
                              GetParameters.Request(names=wanted[node])) for node in nodes])
        result = {}
        for node, answer in zip(nodes, answers, strict=True):
            if self._failed(node, answer):
                continue
            for name, value in zip(wanted[node], answer.values, strict=False):
                result[parameter_name(node, name)] = (value.type,
                                                      native_value(value.type, value))
        return result

    def _failed(self, node: str, answer: Any) -> bool:
        if not isinstance(answer, Exception):
            return False
        if isinstance(answer, TimeoutError) and node not in self.unresponsive:
            self.unresponsive.add(node)
            self.node.get_logger().warning(f'{answer}: {node} is left out of the parameters '
                                           'listed from now on')
        else:
            self.node.get_logger().warning(f'parameters: {answer}', throttle_duration_sec=5.0)
        return True

    def set_parameters(self, parameters: Sequence[Any], request_id: str | None
                       ) -> list[foxglove.Parameter]:
        """A client's setParameters (server thread): each set as the value's type says (an
        integer on a double parameter as a double); with a request id, their values now."""
        from rcl_interfaces.msg import Parameter, ParameterValue
        from rcl_interfaces.srv import SetParameters

        wanted = names_by_node(parameter.name for parameter in parameters)
        current = self._values(wanted)
        requests: dict[str, list[Any]] = {}
        for parameter in parameters:
            node, name = split_parameter_name(parameter.name)
            known = current.get(parameter.name)
            type_code, value = ros_value(from_foxglove(parameter), known[0] if known else 0)
            field = {} if value is None else {VALUE_FIELDS[type_code]: value}
            requests.setdefault(node, []).append(Parameter(name=name, value=ParameterValue(
                type=type_code, **field)))
        nodes = list(requests)
        answers = self.call([(f'{node}/set_parameters', SetParameters,
                              SetParameters.Request(parameters=requests[node]))
                             for node in nodes])
        for node, answer in zip(nodes, answers, strict=True):
            self._report_refusals(node, requests[node], answer)
        if request_id is None:
            return []   # the watchers hear of it from /parameter_events
        return self.get_parameters([parameter.name for parameter in parameters])

    def _report_refusals(self, node: str, sent: list[Any], answer: Any) -> None:
        if isinstance(answer, Exception):
            reasons = [f'{parameter_name(node, parameter.name)}: {answer}' for parameter in sent]
        else:
            reasons = [f'{parameter_name(node, parameter.name)}: {result.reason}'
                       for parameter, result in zip(sent, answer.results, strict=False)
                       if not result.successful]
        for reason in reasons:
            self.warn(f'not set: {reason}')

    def subscribe_parameters(self, names: Sequence[str]) -> None:
        """The first client watches these (server thread): read /parameter_events."""
        self._jobs.put(functools.partial(self._watch, list(names), True))

    def unsubscribe_parameters(self, names: Sequence[str]) -> None:
        self._jobs.put(functools.partial(self._watch, list(names), False))

    def _watch(self, names: list[str], subscribe: bool) -> None:
        from rcl_interfaces.msg import ParameterEvent
        from rclpy.qos import qos_profile_parameter_events

        if subscribe and self.watched.subscribe(names):
            self._events = self.node.create_subscription(
                ParameterEvent, '/parameter_events', self._on_parameter_event,
                qos_profile_parameter_events)
        elif not subscribe and self.watched.unsubscribe(names) and self._events is not None:
            self.node.destroy_subscription(self._events)
            self._events = None

    @property
    def parameter_event_publishers(self) -> int:
        """The /parameter_events publishers matched while clients watch parameters (0: the
        topic is not read)."""
        return 0 if self._events is None else int(self._events.get_publisher_count())

    def _on_parameter_event(self, event: Any) -> None:
        updates = self.watched.updates(event.node, (
            (parameter.name, parameter.value.type, parameter.value)
            for parameter in [*event.new_parameters, *event.changed_parameters]))
        if updates:
            self._server().publish_parameter_values([to_foxglove(name, value)
                                                     for name, value in updates])

    # -- client publishing -------------------------------------------------------------------
    def advertise(self, client: int, channel: Any) -> None:
        """A client's new channel (server thread): a ROS publisher, made on the node."""
        self._jobs.put(functools.partial(self._advertise, client, int(channel.id),
                                         str(channel.topic), str(channel.encoding),
                                         str(channel.schema_name)))

    def _advertise(self, client: int, channel: int, topic: str, encoding: str,
                   schema_name: str) -> None:
        try:
            wanted = publication(topic, encoding, schema_name)
            message_class = mcap_schema.import_message_class(wanted.type_name)
            if wanted.encoding == 'json':
                json_encoder(wanted.type_name)   # fails now if the schema is missing
            types = dict(self.node.get_topic_names_and_types()).get(topic, [])
            if types and wanted.type_name not in types:
                raise CommandError(f'{topic} is a {", ".join(types)} topic, not '
                                   f'{wanted.type_name}')
        except (CommandError, mcap_schema.SchemaError) as error:
            self.warn(f'cannot publish for a client: {error}')
            return
        try:
            publisher = self.node.create_publisher(message_class, topic, self._qos(topic))
        except Exception as error:   # rclpy's name validation, for one
            self.warn(f'cannot publish for a client to {topic}: {error}')
            return
        self._publications[(client, channel)] = (wanted, publisher)
        self.node.get_logger().info(f'client {client} publishes {wanted.type_name} to {topic} '
                                    f'({wanted.encoding})')

    def _qos(self, topic: str) -> QoSProfile:
        own = self.node.get_name()

        def endpoints(infos: Sequence[Any]) -> list[tuple[bool, bool]]:
            return [(info.qos_profile.reliability == ReliabilityPolicy.RELIABLE,
                     info.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL)
                    for info in infos if info.node_name != own]

        chosen = publisher_qos(endpoints(self.node.get_publishers_info_by_topic(topic)),
                               endpoints(self.node.get_subscriptions_info_by_topic(topic)))
        return QoSProfile(
            depth=chosen.depth,
            reliability=ReliabilityPolicy.RELIABLE if chosen.reliable
            else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if chosen.transient_local
            else DurabilityPolicy.VOLATILE)

    @property
    def client_publishers(self) -> dict[str, int]:
        """The topics clients publish to now, each with its matched ROS subscriptions."""
        return {wanted.topic: publisher.get_subscription_count()
                for wanted, publisher in self._publications.values()}

    def unadvertise(self, client: int, channel: int) -> None:
        self._jobs.put(functools.partial(self._unadvertise, client, int(channel)))

    def _unadvertise(self, client: int, channel: int) -> None:
        entry = self._publications.pop((client, channel), None)
        if entry is not None:
            self.node.destroy_publisher(entry[1])

    def message(self, client: int, channel: int, data: bytes) -> None:
        """A client's message (server thread): published on the node's thread, in order."""
        self._jobs.put(functools.partial(self._publish, client, int(channel), bytes(data)))

    def _publish(self, client: int, channel: int, data: bytes) -> None:
        entry = self._publications.get((client, channel))
        if entry is None:
            return   # its advertisement was refused (and said so)
        wanted, publisher = entry
        try:
            publisher.publish(cdr_message(wanted, data))
        except CommandError as error:   # every message may be: the log says it once a second
            self.node.get_logger().warning(str(error), throttle_duration_sec=1.0)
            self._server().publish_status(str(error), foxglove.StatusLevel.Warning)
            return
        self.published += 1

    def warn(self, reason: str) -> None:
        """Tell the bridge's log and every client (a warning status)."""
        self.node.get_logger().warning(reason)
        self._server().publish_status(reason, foxglove.StatusLevel.Warning)

    # -- shutdown ----------------------------------------------------------------------------
    def destroy(self) -> None:
        """Node thread, before the node goes."""
        for _, publisher in self._publications.values():
            self.node.destroy_publisher(publisher)
        self._publications.clear()
        for client in self._clients.values():
            self.node.destroy_client(client)
        self._clients.clear()
        if self._events is not None:
            self.node.destroy_subscription(self._events)
            self._events = None


def _forget(requests: Sequence[tuple[Any, Any]]) -> None:
    for client, future in requests:
        client.remove_pending_request(future)


def _ready(client: Any) -> bool:
    """The client's server is there (False once the client is gone: its service left the
    graph meanwhile)."""
    try:
        return bool(client.service_is_ready())
    except Exception:   # rclpy's InvalidHandle of a destroyed client
        return False
