"""
Point the ROS 2 wheels' CMake exports at this machine's Python headers.

The Jazzy wheels are built in a manylinux image, and their exported Python-generator targets
name that image's include directories (/opt/python/cp3XX-cp3XX/...). CMake refuses to generate
a message package against targets whose include directories do not exist, so building
achord_msgs fails. This rewrites those paths to the venv interpreter's own headers and numpy's.
Idempotent: a second run finds nothing to change.
"""

import pathlib
import re
import sys
import sysconfig

import numpy

_BUILD_PREFIX = re.compile(r'/opt/python/cp3\d+-cp3\d+')


def fix(prefix: pathlib.Path) -> int:
    """Rewrite every generator export under prefix/share; return how many files changed."""
    include = sysconfig.get_paths()['include']
    numpy_include = numpy.get_include()
    changed = 0
    for path in prefix.glob('share/*/cmake/*Export.cmake'):
        text = path.read_text()
        if '/opt/python/' not in text:
            continue
        new = re.sub(_BUILD_PREFIX.pattern + r'/include/python3\.\d+', include, text)
        new = re.sub(_BUILD_PREFIX.pattern + r'/lib/python3\.\d+/site-packages/numpy/_core/include',
                     numpy_include, new)
        if new != text:
            path.write_text(new)
            changed += 1
    return changed


if __name__ == '__main__':
    count = fix(pathlib.Path(sys.argv[1]))
    print(f'[achord setup] pointed {count} CMake export files at {sysconfig.get_paths()["include"]}')
