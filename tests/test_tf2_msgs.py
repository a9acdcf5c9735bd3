"""tf2_msgs, built by rosidl into the venv from src/tf2_msgs, is wire-identical to Jazzy's:
its TFMessage has the type hash of ros-jazzy-tf2-msgs, read from the installed type
description and from the C type support (as tests/test_control_msgs.py reads them)."""

from __future__ import annotations

import json
import pathlib

from ament_index_python.packages import get_package_share_directory
from geometry_msgs.msg import TransformStamped
from rclpy.serialization import deserialize_message, serialize_message
from tf2_msgs.msg import TFMessage

from test_control_msgs import type_support_hash

JAZZY_TF_MESSAGE_HASH = 'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087'


def test_tf_message_hash_equals_jazzys():
    share = pathlib.Path(get_package_share_directory('tf2_msgs'))
    description = json.loads((share / 'msg' / 'TFMessage.json').read_text())
    hashes = {entry['type_name']: entry['hash_string'] for entry in description['type_hashes']}
    assert hashes['tf2_msgs/msg/TFMessage'] == JAZZY_TF_MESSAGE_HASH
    assert type_support_hash('msg', TFMessage) == JAZZY_TF_MESSAGE_HASH


def test_tf_message_round_trips():
    transform = TransformStamped(child_frame_id='base_link')
    transform.header.frame_id = 'world'
    transform.transform.rotation.w = 1.0
    message = TFMessage(transforms=[transform])
    assert deserialize_message(serialize_message(message), TFMessage) == message
