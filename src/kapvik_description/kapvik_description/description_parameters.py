"""The parameters of description_node: the one table its declarations, docs and params file
come from (kapvik_common.parameters). No rclpy here, so the table loads without ROS."""

from __future__ import annotations

import pathlib

from kapvik_common.parameters import AtStartUp, NodeParameters, ParameterSpec


def default_urdf_path() -> pathlib.Path:
    from kapvik_description.model import share_directory
    return share_directory() / 'urdf' / 'kapvik.urdf'


DESCRIPTION_PARAMETERS = NodeParameters('description_node', 'kapvik_description', (
    ParameterSpec('urdf_path', 'string',
                  AtStartUp(lambda: str(default_urdf_path()),
                            "`urdf/kapvik.urdf` in the package's share folder"),
                  'URDF file published on /robot_description (refused without a `<robot>` '
                  'element)'),
))
