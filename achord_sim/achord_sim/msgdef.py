"""
The full text of a ROS 2 message definition, as MCAP's `ros2msg` schema encoding wants it.

The main type's .msg text, then each type it uses (depth first, once each), every one after a
line of 80 '=' and a `MSG: pkg/Name` line: the layout `ros2 bag` and Foxglove read. Pure: the
.msg files are found by a callable (`find_in_prefixes` searches `share/<pkg>/msg/` of the
ament prefixes).
"""

from __future__ import annotations

import os
import pathlib
import re
from typing import Callable, Sequence

PRIMITIVES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string', 'wstring'))
SEPARATOR = '=' * 80
_FIELD_TYPE = re.compile(r'^\s*([A-Za-z][A-Za-z0-9_/]*)')

Finder = Callable[[str, str], str]
"""(package, Name) -> the .msg text; raises FileNotFoundError when there is none."""


def _base_type(token: str) -> str:
    token = token.split('[', 1)[0]
    return token.split('<=', 1)[0]


def dependencies(package: str, text: str) -> list[tuple[str, str]]:
    """Return the (package, Name) of each non-primitive field type of a .msg text, in order."""
    out: list[tuple[str, str]] = []
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) < 2 or '=' in parts[1]:  # a constant: only primitives
            continue
        match = _FIELD_TYPE.match(parts[0])
        if match is None:
            continue
        name = _base_type(match.group(1))
        if name in PRIMITIVES:
            continue
        if name == 'Header':
            dep = ('std_msgs', 'Header')
        elif '/' in name:
            pieces = name.split('/')
            dep = (pieces[0], pieces[-1])
        else:
            dep = (package, name)
        if dep not in out:
            out.append(dep)
    return out


def full_text(type_name: str, find: Finder) -> str:
    """Return the ros2msg schema text of `pkg/msg/Name` (or `pkg/Name`)."""
    pieces = type_name.split('/')
    if len(pieces) not in (2, 3):
        raise ValueError(f'type {type_name!r} is not pkg/msg/Name')
    package, name = pieces[0], pieces[-1]
    main = find(package, name)
    parts = [main.rstrip('\n')]
    seen = {(package, name)}
    stack = list(reversed(dependencies(package, main)))
    while stack:
        dep = stack.pop()
        if dep in seen:
            continue
        seen.add(dep)
        text = find(*dep)
        parts.append(f'{SEPARATOR}\nMSG: {dep[0]}/{dep[1]}\n{text.rstrip(chr(10))}')
        stack.extend(reversed([d for d in dependencies(dep[0], text) if d not in seen]))
    return '\n'.join(parts) + '\n'


def find_in_prefixes(prefixes: Sequence[str] | None = None) -> Finder:
    """Return a finder over `share/<pkg>/msg/<Name>.msg` of the prefixes (AMENT_PREFIX_PATH)."""
    roots = list(prefixes) if prefixes is not None else [
        p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]

    def find(package: str, name: str) -> str:
        for root in roots:
            path = pathlib.Path(root) / 'share' / package / 'msg' / f'{name}.msg'
            if path.is_file():
                return path.read_text()
        raise FileNotFoundError(f'no {package}/msg/{name}.msg under {roots}')
    return find
