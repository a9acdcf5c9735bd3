"""The robot description: the YAML loads, derives the brief's numbers, and rejects bad files."""

from __future__ import annotations

import math
import pathlib

import numpy as np
import pytest
import yaml

from kapvik_description import DescriptionError, load_description, parse_description
from kapvik_description.model import default_description_path

YAML_TEXT = default_description_path().read_text()


def mutated(edit) -> str:
    document = yaml.safe_load(YAML_TEXT)
    edit(document)
    return yaml.safe_dump(document)


def test_joint_records_in_base_to_tip_order(robot):
    assert robot.joint_names == ('azimuth_joint', 'shoulder_joint', 'elbow_joint', 'wrist_joint')
    assert [joint.child_link for joint in robot.joints] == [
        'azimuth_link', 'upper_arm_link', 'forearm_link', 'scoop_link']


def test_convention_of_the_brief(robot):
    """offset [0, 90, 180, 0] deg and a = [0, 0, 0.44, 0.46] m reproduce the report."""
    offsets_deg = np.degrees([joint.mdh.offset for joint in robot.joints])
    assert offsets_deg == pytest.approx([0, 90, 180, 0])
    assert [joint.mdh.a for joint in robot.joints] == [0.0, 0.0, 0.44, 0.46]
    assert np.degrees([joint.mdh.alpha for joint in robot.joints]) == pytest.approx([0, 90, 0, 0])


def test_derived_limits_match_the_brief(robot):
    assert robot.torque_limits == pytest.approx([72.8, 72.8, 46.0, 58.1], abs=0.06)
    assert robot.velocity_limits == pytest.approx([0.128, 0.128, 0.204, 0.161], abs=6e-4)
    # The report's max accelerations are exactly tau_m / (Jm G).
    assert robot.max_accelerations == pytest.approx([0.7168, 0.7168, 1.1360, 0.8986], abs=1e-4)
    assert robot.reflected_inertia == pytest.approx([101.6, 101.6, 40.4, 64.6], abs=0.06)
    assert robot.friction_positive[:2] == pytest.approx([1.26, 1.26])
    assert robot.friction_negative[:2] == pytest.approx([-4.2, -4.2])
    assert robot.gravity == 3.71
    assert math.degrees(robot.encoder_noise_stddev) == pytest.approx(0.025)


def test_derived_arrays_are_read_only(robot):
    with pytest.raises(ValueError):
        robot.torque_limits[0] = 0.0


def test_tube_masses_from_course_density(robot):
    upper_arm, forearm = robot.joints[1], robot.joints[2]
    assert upper_arm.tube.mass(robot.joints[2].mdh.a) == pytest.approx(0.368, abs=1e-3)
    assert forearm.tube.mass(robot.joints[3].mdh.a) == pytest.approx(0.384, abs=1e-3)


def test_named_configurations_and_scenarios(robot):
    assert robot.configuration_names == (
        'stowage', 'navigation', 'sample_retrieval', 'sample_transfer', 'scoop', 'dump')
    assert robot.scenario_names == (
        'stowage_to_navigation', 'stowage_to_sample_retrieval',
        'sample_retrieval_to_sample_transfer')
    durations = [sum(robot.scenario(name).segment_times) for name in robot.scenario_names]
    assert durations == [110.0, 91.0, 71.0]
    # The report's q2 = -70.2 slip is corrected: the route starts at the retrieval pose.
    transfer = robot.scenario('sample_retrieval_to_sample_transfer')
    assert math.degrees(transfer.via_points[0][1]) == pytest.approx(-74.81)


def test_route_lookup_and_reverse(robot):
    forward = robot.route('stowage', 'navigation')
    assert forward is robot.scenario('stowage_to_navigation')
    backward = robot.route('navigation', 'stowage')
    assert backward.via_points == forward.via_points[::-1]
    assert backward.segment_times == forward.segment_times[::-1]
    assert robot.route('navigation', 'sample_transfer') is None


def test_unknown_names_are_reported_with_the_known_ones(robot):
    with pytest.raises(KeyError, match='stowage'):
        robot.configuration('parking')
    with pytest.raises(KeyError, match='unknown scenario'):
        robot.scenario('nope')


def test_arm_length_variant(robot):
    swapped = robot.with_arm_lengths('report_text')
    assert [swapped.joints[2].mdh.a, swapped.joints[3].mdh.a] == [0.46, 0.44]
    assert robot.joints[2].mdh.a == 0.44  # the original is untouched


def test_every_record_names_its_source():
    document = yaml.safe_load(YAML_TEXT)
    for section in ('gravity', 'motor', 'tool', 'planning', 'control', 'encoder', 'plant',
                    'arm_length_variants'):
        assert document[section]['source'].strip(), section
    for section in ('joints', 'configurations', 'scenarios'):
        for record in document[section]:
            assert record['source'].strip(), (section, record['name'])


def test_load_is_cached(robot):
    assert load_description() is robot


@pytest.mark.parametrize('edit, field', [
    (lambda doc: doc['joints'].pop(2), 'joints'),
    (lambda doc: doc['joints'][1]['limits_deg'].update(lower=100.0),
     'joints[1] (shoulder_joint).limits_deg'),
    (lambda doc: doc['configurations'][1].update(positions_deg=[0, 95, -83.58, 0]),
     'configurations[1] (navigation).positions_deg[1]'),
    (lambda doc: doc['joints'][0].pop('gear_ratio'), 'joints[0] (azimuth_joint).gear_ratio'),
    (lambda doc: doc['joints'][2]['mdh'].update(a='long'), 'joints[2] (elbow_joint).mdh.a'),
    (lambda doc: doc['configurations'][0].update(positions_deg=[0, 90, 0]),
     'configurations[0] (stowage).positions_deg'),
    (lambda doc: doc['scenarios'][0].update(segment_times=[45, 35]),
     'scenarios[0] (stowage_to_navigation).segment_times'),
    (lambda doc: doc['scenarios'][2]['via_points_deg'][0].__setitem__(1, -70.2),
     'scenarios[2] (sample_retrieval_to_sample_transfer).via_points_deg'),
    (lambda doc: doc['scenarios'][0].update(goal='parking'),
     'scenarios[0] (stowage_to_navigation).goal'),
    (lambda doc: doc['motor'].update(efficiency=1.5), 'motor.efficiency'),
    (lambda doc: doc['joints'][1]['tube'].update(inner_radius=0.03),
     'joints[1] (shoulder_joint).tube'),
    (lambda doc: doc['joints'][1].update(name='azimuth_joint'), 'joints[1].name'),
])
def test_malformed_file_names_the_field(edit, field):
    with pytest.raises(DescriptionError) as error:
        parse_description(mutated(edit), source_path='bad.yaml')
    assert f'bad.yaml: {field}' in str(error.value)


def test_not_yaml_and_missing_file(tmp_path: pathlib.Path):
    with pytest.raises(DescriptionError, match='not valid YAML'):
        parse_description('joints: [1, 2', source_path='x.yaml')
    with pytest.raises(DescriptionError, match='not found'):
        load_description(tmp_path / 'missing.yaml')


def test_environment_override(tmp_path, monkeypatch):
    path = tmp_path / 'earth.yaml'
    path.write_text(mutated(lambda doc: doc['gravity'].update(acceleration=9.81)))
    monkeypatch.setenv('KAPVIK_DESCRIPTION', str(path))
    assert load_description().gravity == 9.81
