"""Descriptions written for a test: the installed one plus short motions, so that a graph
test runs seconds of simulated time, not the report's minutes."""

from __future__ import annotations

import pathlib

import yaml

from kapvik_description import RobotDescription, load_description

NUDGE = 'azimuth_nudge'                 # stowage with the azimuth at 3 deg
NUDGE_DEG = [3.0, 90.0, 0.0, 0.0]
FETCH = 'fetch_sample'                  # the sortie's sample legs alone, from the container


def nudge_description(path: pathlib.Path) -> pathlib.Path:
    """The installed description plus azimuth_nudge and a 4 s route to it from stowage, and
    the mission fetch_sample: the sortie's legs to the sample and back to the container."""
    robot = load_description()
    document = yaml.safe_load(pathlib.Path(robot.source_path).read_text())
    document['configurations'].append({
        'name': NUDGE, 'description': 'stowage, azimuth turned by 3 deg (test motion)',
        'positions_deg': NUDGE_DEG, 'source': 'tests/description_helpers.py'})
    stowage = next(c for c in document['configurations'] if c['name'] == 'stowage')
    # |a| >= 4 |dq| / tf^2 (eq. 18): 0.0131 rad/s^2 for 3 deg in 4 s; 0.03 x 0.7168 is 0.0215
    document['scenarios'].append({
        'name': 'stowage_to_azimuth_nudge', 'start': 'stowage', 'goal': NUDGE,
        'via_points_deg': [stowage['positions_deg'], NUDGE_DEG], 'segment_times': [4.0],
        'acceleration_scale': 0.03, 'source': 'tests/description_helpers.py'})
    document['missions'].append({
        'name': FETCH, 'description': 'from the container to the sample and back (test)',
        'start': 'sample_transfer',
        'legs': [{'goal': 'sample_retrieval'}, {'goal': 'scoop', 'payload': 'attach'},
                 {'goal': 'sample_retrieval'}, {'goal': 'sample_transfer'}],
        'source': 'tests/description_helpers.py'})
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    load_description(path)   # valid, or fail here rather than in the nodes
    return path


def nudged_robot(path: pathlib.Path) -> RobotDescription:
    return load_description(nudge_description(path))
