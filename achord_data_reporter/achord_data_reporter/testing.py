"""
Helpers for tests of ACHORD nodes: a fresh rclpy context and bounded spinning.

Every node test needs the same two things: a context of its own (so tests never share DDS
state) and a spin loop that ends at a deadline instead of waiting forever for a message.
"""

from __future__ import annotations

import contextlib
import time
from typing import Callable, Iterator, Sequence

import rclpy
from rclpy.executors import Executor

DEADLINE_S = 10.0


@contextlib.contextmanager
def fresh_context(args: Sequence[str] | None = None) -> Iterator[rclpy.Context]:
    """Yield an initialised rclpy context that is shut down afterwards, whatever happens."""
    context = rclpy.Context()
    rclpy.init(args=args, context=context)
    try:
        yield context
    finally:
        context.try_shutdown()


def spin_until(executor: Executor, predicate: Callable[[], bool],
               deadline_s: float = DEADLINE_S, *, step_s: float = 0.05) -> bool:
    """Spin until predicate() holds or deadline_s passes; return predicate()."""
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        if predicate():
            return True
        executor.spin_once(timeout_sec=step_s)
    return predicate()
