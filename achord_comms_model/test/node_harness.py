"""Shared pieces of the node tests: a fresh context, bounded spinning, unique namespaces."""

import os

from achord_common.testing import spin_until

DEADLINE_S = 15.0


def namespace(name):
    return f'/comms_test_{os.getpid()}_{name}'


def call(executor, client, request, deadline_s=DEADLINE_S):
    """Call a service asynchronously and spin until the answer (bounded)."""
    assert spin_until(executor, client.service_is_ready, deadline_s), 'service not ready'
    future = client.call_async(request)
    assert spin_until(executor, future.done, deadline_s), 'no service answer'
    return future.result()
