"""kapvik_description.yaml_io: libyaml's loader and dumper, the documents PyYAML's own give
(pure: no ROS)."""

from __future__ import annotations

import pytest
import yaml

from kapvik_description import yaml_io

DOCUMENT = {'kind': 'follow', 'trajectory': {'points': [
    {'positions': [0.0, -1.30568081342, 1e-05, 3.0], 'time_from_start': {'sec': 1,
                                                                            'nanosec': 5}}]},
    'names': ['azimuth_joint', 'a: colon', ''], 'flag': True, 'none': None}


def test_a_dump_is_pyyamls_and_reads_back():
    text = yaml_io.safe_dump(DOCUMENT, sort_keys=False)
    assert text == yaml.safe_dump(DOCUMENT, sort_keys=False)
    assert yaml_io.safe_load(text) == DOCUMENT == yaml.safe_load(text)


def test_only_plain_data_is_dumped_or_loaded():
    with pytest.raises(yaml.representer.RepresenterError):
        yaml_io.safe_dump({'object': object()})
    with pytest.raises(yaml.constructor.ConstructorError):
        yaml_io.safe_load('!!python/object:builtins.object {}')
