#!/usr/bin/env python3
"""
The bench probe over zenoh instead of ROS 2, for the zenoh column of bench_vs_dds.py.

    python bench/zenoh_probe.py '<json spec>'

spec: {"namespace": "spot1", "listen": ["tcp/10.77.1.2:7447"], "connect": [...],
       "publish": [{"topic", "count", "rate_hz", "size", "match_timeout_s"}],
       "subscribe": [{"topic"}]}; a publisher puts on the key `<namespace>/<topic>`, a
subscriber's topic is the whole key. It speaks the stdout protocol of `python test/netlab.py
probe` (READY, MATCHED, P, DONE, R; 'stop' on stdin) and sends the same bytes (netlab's
probe_payload), so netlab.Probe parses it and the bench checks every delivery alike.

The session is what a user would pick for reliable data: peer mode, multicast scouting off
(the endpoints are given), publishers RELIABLE with congestion control BLOCK so that nothing
is dropped at the publisher; all else is zenoh's default but shared memory. The namespaces
share /dev/shm, and zenoh's default moves payloads over 3 KB through it between peers that
both support it: 64 KB messages then bypass the emulated link (as DDS shared memory would,
hence UDPv4-only DDS in netlab.ros_env).
"""

from __future__ import annotations

import json
from pathlib import Path
import sys
import threading
import time

import zenoh

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))

import netlab  # noqa: E402

say = netlab.say


def open_session(spec: dict) -> zenoh.Session:
    config = zenoh.Config()
    config.insert_json5('mode', '"peer"')
    config.insert_json5('scouting/multicast/enabled', 'false')
    config.insert_json5('transport/shared_memory/enabled', 'false')
    config.insert_json5('listen/endpoints', json.dumps(spec.get('listen', [])))
    config.insert_json5('connect/endpoints', json.dumps(spec.get('connect', [])))
    return zenoh.open(config)


def subscribe(session: zenoh.Session, topic: str):
    def on_sample(sample: zenoh.Sample) -> None:
        now = time.time_ns()
        raw = sample.payload.to_bytes()
        try:
            seq, sent, ok, size = netlab.probe_parse(raw)
        except Exception:  # noqa: B902 - a malformed message is reported, not fatal
            say(f'R {topic} 0 0 {now} 0 {len(raw)}')
            return
        say(f'R {topic} {seq} {sent} {now} {int(ok)} {size}')
    return session.declare_subscriber(topic, on_sample)


def publish(session: zenoh.Session, namespace: str, pub_spec: dict,
            stopped: threading.Event, resumed: threading.Event) -> None:
    topic = pub_spec['topic']
    pub = session.declare_publisher(f'{namespace}/{topic}',
                                    reliability=zenoh.Reliability.RELIABLE,
                                    congestion_control=zenoh.CongestionControl.BLOCK)
    # Without a matching subscriber zenoh drops every put: the stream waits as the ROS one.
    deadline = time.monotonic() + float(pub_spec.get('match_timeout_s', 60.0))
    while not pub.matching_status.matching and time.monotonic() < deadline:
        time.sleep(0.05)
    say(f'MATCHED {topic} {int(pub.matching_status.matching)}')
    netlab.publish_paced(topic, pub_spec, pub.put, lambda: not stopped.is_set(), resumed)


def main(argv: list[str]) -> int:
    spec = json.loads(argv[0])
    session = open_session(spec)
    subscribers = [subscribe(session, sub['topic']) for sub in spec.get('subscribe', [])]
    stopped, resumed = threading.Event(), threading.Event()
    netlab.stop_on_stdin(stopped, resumed)
    say('READY')
    for pub_spec in spec.get('publish', []):
        threading.Thread(target=publish, args=(session, spec.get('namespace', ''), pub_spec,
                                               stopped, resumed), daemon=True).start()
    try:
        while True:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        stopped.set()
        for sub in subscribers:
            sub.undeclare()
        session.close()
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
