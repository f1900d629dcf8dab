"""
Names every node that reads and republishes shared topics checks the same way.

A full ROS type name, a republish name template (`{source}`, `{topic}`) that renders to a
valid topic, and no two topics reading one local topic or republishing onto one that is read
(a loop). The Data Reporter and the MM bridge (for its time-sensitive topics) both use them.
"""

from __future__ import annotations

import re
from typing import Any, Iterable, Protocol

from achord_common.param_spec import ParameterError

_TOKEN = r'(?:[A-Za-z_]|\{node\})(?:[A-Za-z0-9_]|\{node\})*'
#: A relative (or private, `~/...`) topic name rcl accepts: tokens of letters, digits and _
#: (none starting with a digit; `{node}` may stand in one) separated by single slashes.
TOPIC_NAME = re.compile(rf'^~$|^(?:~/)?{_TOKEN}(?:/{_TOKEN})*$')
#: A robot (or base) id: one token, so it can name a namespace and a topic of its streams.
ROBOT_ID = re.compile(r'^[A-Za-z][A-Za-z0-9_]*$')
#: A full ROS type name, `package/msg/Name`.
TYPE_NAME = re.compile(r'^[A-Za-z][A-Za-z0-9_]*/(msg|srv|action)/[A-Z][A-Za-z0-9]*$')


def _fail(name: str, value: Any, why: str) -> ParameterError:
    return ParameterError(f"parameter '{name}' = {value!r} {why}")


def check_topic_name(name: str, value: str) -> None:
    """Refuse a local topic name that rcl would refuse when the endpoint is created."""
    if not TOPIC_NAME.match(value):
        raise _fail(name, value, 'is not a valid relative ROS topic name (tokens of letters, '
                                 'digits and _, none starting with a digit, separated by '
                                 'single slashes)')


def check_name_template(name: str, value: str) -> None:
    """Refuse a republish name template that does not render to a valid topic name."""
    try:
        rendered = value.format(source='spot1', topic='artifacts')
    except (KeyError, IndexError, ValueError) as error:
        raise _fail(name, value, f'is not a valid name template ({error}); use {{source}} '
                                 'and {topic}') from None
    if not TOPIC_NAME.match(rendered):
        raise _fail(name, value, 'does not give a valid ROS topic name')


class RoutedTopic(Protocol):
    """What `check_read_and_republished` reads of a topic's config."""

    name: str
    destinations: tuple[str, ...]
    local_topic: str
    remote_topic: str


def check_read_and_republished(topics: Iterable[RoutedTopic], *, who: str) -> None:
    """Refuse two topics reading one local topic, and a republish name that would loop."""
    topics = list(topics)
    read: dict[str, str] = {}
    for topic in topics:
        if topic.destinations:
            if topic.local_topic in read:
                raise _fail(f'topics.{topic.name}.local_topic', topic.local_topic,
                            f'is also read by topic {read[topic.local_topic]!r}')
            read[topic.local_topic] = topic.name
    for topic in topics:
        if '{source}' not in topic.remote_topic:
            rendered = topic.remote_topic.format(source='', topic=topic.name)
            if rendered in read:
                raise _fail(f'topics.{topic.name}.remote_topic', topic.remote_topic,
                            f'republishes on a topic this {who} reads, which would loop; '
                            'include {source} or pick another name')
