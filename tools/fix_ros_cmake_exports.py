"""Point the ROS wheels' CMake exports at this interpreter's include folders.

The ros-jazzy-* wheels are built on a manylinux host whose Python lives in
/opt/python/cp311-cp311; their exported CMake targets name that host's Python and numpy
include folders, so any rosidl build against the venv fails until they are rewritten.
Idempotent: files that already name this interpreter's folders are left alone.

Each rewritten file is a new file (written beside it, then renamed over it), never the
old one changed in place: an installer that hard-links the wheels' files from its cache
(uv) would otherwise have the cache's copy rewritten too, and the next venv made from that
cache would name this venv's folders. Any Python or numpy include folder is replaced, not
only the build host's, so that a venv made from such a cache is repaired as well.
"""

import os
import pathlib
import re
import sys
import sysconfig

import numpy

# a CMake path list item: anything up to a separator or a quote
NUMPY_INCLUDE = re.compile(r'[^;"\s]*/site-packages/numpy/_core/include')
PYTHON_INCLUDE = re.compile(r'[^;"\s]*/include/python3\.\d+(?=[;"\s]|$)')


def rewritten_text(text: str, numpy_include: str, python_include: str) -> str:
    text = NUMPY_INCLUDE.sub(lambda match: numpy_include, text)
    return PYTHON_INCLUDE.sub(lambda match: python_include, text)


def main() -> int:
    prefix = pathlib.Path(sys.prefix)
    numpy_include, python_include = numpy.get_include(), sysconfig.get_paths()['include']
    rewritten = 0
    for cmake_file in (prefix / 'share').glob('*/cmake/*.cmake'):
        text = cmake_file.read_text()
        if 'numpy/_core/include' not in text and '/include/python3.' not in text:
            continue
        new_text = rewritten_text(text, numpy_include, python_include)
        if new_text == text:
            continue
        replacement = cmake_file.with_name(cmake_file.name + '.kapvik-new')
        replacement.write_text(new_text)
        os.replace(replacement, cmake_file)
        rewritten += 1
    print(f'fix_ros_cmake_exports: rewrote {rewritten} CMake export file(s) under {prefix}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
