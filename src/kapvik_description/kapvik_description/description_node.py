"""description_node: publishes the URDF on /robot_description (latched).

Published topics:
  /robot_description (std_msgs/String): the URDF generated from config/kapvik.yaml;
    reliable, transient local, depth 1, so late joiners (the recorder, Foxglove) get it.
Parameters:
  urdf_path (string, read-only): URDF file to publish; default: the installed kapvik.urdf.
"""

from __future__ import annotations

import pathlib
from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.node import Node
from std_msgs.msg import String

from kapvik_common.node_main import run_node
from kapvik_common.qos import LATCHED_QOS


def default_urdf_path() -> pathlib.Path:
    from kapvik_description.model import share_directory
    return share_directory() / 'urdf' / 'kapvik.urdf'


class DescriptionNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__('description_node', **kwargs)
        path = self.declare_parameter(
            'urdf_path', str(default_urdf_path()),
            ParameterDescriptor(type=ParameterType.PARAMETER_STRING, read_only=True,
                                description='URDF file published on /robot_description')
        ).get_parameter_value().string_value
        urdf = pathlib.Path(path).read_text()
        if '<robot' not in urdf:
            raise ValueError(f'{path} is not a URDF (no <robot> element)')
        self.publisher = self.create_publisher(String, 'robot_description', LATCHED_QOS)
        self.publisher.publish(String(data=urdf))
        self.get_logger().info(f'publishing {path} on /robot_description ({len(urdf)} bytes)')


def main(args: Sequence[str] | None = None) -> int:
    return run_node(DescriptionNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
