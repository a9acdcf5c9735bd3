"""Kapvik arm description: the robot model, its sources, and the URDF derived from it."""

from kapvik_description.attitude import LEVEL, Attitude, gravity_vector
from kapvik_description.model import (
    DescriptionError,
    Joint,
    MdhRow,
    NamedConfiguration,
    RobotDescription,
    Route,
    default_description_path,
    load_description,
    parse_description,
)

__all__ = [
    'LEVEL', 'Attitude', 'DescriptionError', 'Joint', 'MdhRow', 'NamedConfiguration',
    'RobotDescription', 'Route',
    'default_description_path', 'gravity_vector', 'load_description', 'parse_description',
]
