"""Shared pieces of this package's node tests: namespaces, probes, bounded publish loops."""

import os
import time

from achord_common.testing import spin_until
from achord_comms_model import convert as irm_convert
from achord_comms_model.comms_class import CommsThresholds
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped

DEADLINE_S = 10.0


def namespace(name):
    return f'/beh_test_{os.getpid()}_{name}'


def pose_msg(x, y, z=0.0):
    msg = PoseStamped()
    msg.header.frame_id = 'map'
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = float(x), float(y), z
    msg.pose.orientation.w = 1.0
    return msg


def delta_msg(irm):
    """Return the whole graph of a core IRM as an IrmDelta message."""
    return irm_convert.delta_to_msg(irm.delta_since(0), CommsThresholds(), Time(), 'map')


def publish_until(executor, publish, predicate, deadline_s=DEADLINE_S, every_s=0.2):
    """Call publish() every every_s until predicate() holds (bounded); return predicate()."""
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        publish()
        if spin_until(executor, predicate, every_s):
            return True
    return predicate()
