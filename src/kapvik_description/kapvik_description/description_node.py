"""description_node: publishes the URDF on /robot_description (latched).

Published topics:
  /robot_description (std_msgs/String): the URDF generated from config/kapvik.yaml;
    reliable, transient local, depth 1, so late joiners (the recorder, Foxglove) get it.
Parameters: kapvik_description.description_parameters, the one table of them.
"""

from __future__ import annotations

from collections.abc import Sequence
import pathlib
from typing import Any

from rclpy.node import Node
from std_msgs.msg import String

from kapvik_common.node_main import run_node
from kapvik_common.parameters import declare_parameters
from kapvik_common.qos import LATCHED_QOS
from kapvik_description.description_parameters import DESCRIPTION_PARAMETERS


class DescriptionNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__(DESCRIPTION_PARAMETERS.node, **kwargs)
        path = declare_parameters(self, DESCRIPTION_PARAMETERS)['urdf_path']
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
