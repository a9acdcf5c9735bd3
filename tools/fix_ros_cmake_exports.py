"""Point the ROS wheels' CMake exports at this interpreter's include folders.

The ros-jazzy-* wheels are built on a manylinux host whose Python lives in
/opt/python/cp311-cp311; their exported CMake targets name that host's Python and numpy
include folders, so any rosidl build against the venv fails until they are rewritten.
Idempotent: files that already name this interpreter are left alone.
"""

import pathlib
import sys
import sysconfig

import numpy

BUILD_HOST_PYTHON_INCLUDE = '/opt/python/cp311-cp311/include/python3.11'
BUILD_HOST_NUMPY_INCLUDE = (
    '/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include')


def main() -> int:
    prefix = pathlib.Path(sys.prefix)
    replacements = {
        BUILD_HOST_NUMPY_INCLUDE: numpy.get_include(),
        BUILD_HOST_PYTHON_INCLUDE: sysconfig.get_paths()['include'],
    }
    rewritten = 0
    for cmake_file in (prefix / 'share').glob('*/cmake/*.cmake'):
        text = cmake_file.read_text()
        if '/opt/python/cp311-cp311' not in text:
            continue
        for old, new in replacements.items():
            text = text.replace(old, new)
        cmake_file.write_text(text)
        rewritten += 1
    print(f'fix_ros_cmake_exports: rewrote {rewritten} CMake export file(s) under {prefix}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
