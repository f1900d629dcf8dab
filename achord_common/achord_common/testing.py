"""
Helpers for tests of ACHORD nodes: a fresh rclpy context and bounded spinning.

Every node test needs the same three things: a DDS domain no other run on the machine uses
(`own_domain`, for the whole test session), a context of its own (so tests never share DDS
state) and a spin loop that ends at a deadline instead of waiting forever for a message.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import time
from typing import Callable, Iterator, Mapping, Sequence

import rclpy
from rclpy.executors import Executor

DEADLINE_S = 10.0


def team_key(directory: str | os.PathLike) -> str:
    """Return a team key file in `directory`, made by keygen's code the first time."""
    from achord_common.team_key import write_new_key
    os.makedirs(directory, exist_ok=True)
    path = os.path.join(os.fspath(directory), 'team.key')
    if not os.path.exists(path):
        write_new_key(path)
    return path


@contextlib.contextmanager
def fresh_context(args: Sequence[str] | None = None) -> Iterator[rclpy.Context]:
    """Yield an initialised rclpy context that is shut down afterwards, whatever happens."""
    context = rclpy.Context()
    rclpy.init(args=args, context=context)
    try:
        yield context
    finally:
        context.try_shutdown()


@contextlib.contextmanager
def own_domain() -> Iterator[int]:
    """
    Give a test run a DDS domain of its own for its duration (ROS_DOMAIN_ID in os.environ).

    A ROS_DOMAIN_ID the environment sets is the user's choice and is kept. Otherwise the run
    would share domain 0 with every other run and node on the machine (their topics and
    /diagnostics mix with the test's): a free domain of 1..100 is claimed instead, as ROS 2's
    domain_coordinator claims it (`domain_claim`: a TCP port held, so simulated missions and
    other test runs never pick it too).
    """
    from achord_common.domain_claim import claim_domain, DOMAIN_ENV
    claim = claim_domain(os.environ)
    if not claim.claimed:
        yield claim.domain_id
        return
    os.environ[DOMAIN_ENV] = str(claim.domain_id)
    try:
        yield claim.domain_id
    finally:
        os.environ.pop(DOMAIN_ENV, None)
        claim.release()


def spin_until(executor: Executor, predicate: Callable[[], bool],
               deadline_s: float = DEADLINE_S, *, step_s: float = 0.05) -> bool:
    """Spin until predicate() holds or deadline_s passes; return predicate()."""
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        if predicate():
            return True
        executor.spin_once(timeout_sec=step_s)
    return predicate()


def interrupt_all(procs: Mapping[str, subprocess.Popen], *, timeout_s: float = 15.0
                  ) -> dict[str, int | str]:
    """SIGINT every process still running; return each exit code ('hung' if it was killed)."""
    for proc in procs.values():
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    codes: dict[str, int | str] = {}
    for name, proc in procs.items():
        try:
            codes[name] = proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)
            codes[name] = 'hung'
    return codes
