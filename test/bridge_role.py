"""
One robot of a bridge system test, run inside its network namespace: a real `mm_bridge` node
and a driver node in one process.

The driver publishes `--count` Envelopes of `--size` bytes on the outbox for `--send-to`, and
with `--receive` checks every Envelope that reaches the inbox against the payload its sender
made (`payload`). It prints one line per event for the test to read:

    GOT <source> <seq>        an intact Envelope arrived
    BAD <source> <seq>        one arrived altered
    SENT all                  every Envelope was handed to the bridge
    STATUS peer=... connected=... queued=... rtt=... loss=... path_rate=... budget=...
           min_rtt=...        each link_status
    DIAG peer=... datagram_bytes=... pmtu_state=... pmtu_lowered=... pmtu_too_big=...
                              each /diagnostics of the bridge (with --diagnostics)

    python bridge_role.py --robot spot1 --bind 10.0.0.1 --peer base=10.0.0.2 --key KEY \
        --rate 250000 --send-to base --param dead_after_s=1.0
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import time

import yaml

HERE = Path(__file__).resolve().parent


def payload(source: str, seq: int, size: int) -> bytes:
    """Return the payload of one Envelope: its source and seq, repeated to size bytes."""
    unit = f'{source}:{seq};'.encode()
    return (unit * (size // len(unit) + 1))[:size]


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--robot', required=True)
    parser.add_argument('--bind', required=True)
    parser.add_argument('--port', type=int, required=True, help='UDP port of every bridge')
    parser.add_argument('--peer', action='append', default=[], help='NAME=HOST (direct)')
    parser.add_argument('--via', action='append', default=[], help='NAME=RELAY')
    parser.add_argument('--send-to', default='', help='publish the Envelopes for NAME')
    parser.add_argument('--count', type=int, default=0)
    parser.add_argument('--size', type=int, default=1000)
    parser.add_argument('--receive', action='store_true', help='check what reaches the inbox')
    parser.add_argument('--key', required=True)
    parser.add_argument('--rate', type=float, required=True, help='budget of every link')
    parser.add_argument('--hold-s', type=float, default=0.0,
                        help='wait this long after the bridge matched before publishing')
    parser.add_argument('--diagnostics', action='store_true',
                        help='print each peer\'s datagram size from /diagnostics')
    parser.add_argument('--param', action='append', default=[],
                        help='NAME=VALUE, another bridge parameter (VALUE read as YAML)')
    return parser.parse_args(argv)


def main(argv: list[str]) -> int:
    """Run the bridge and the driver until interrupted."""
    args = _parse(argv)
    sys.path.insert(0, str(HERE.parent / 'achord_mm_bridge'))
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from achord_common import qos
    from achord_mm_bridge.node import BridgeNode
    from achord_msgs.msg import Envelope, LinkStatus

    me = args.robot
    params = {'robot_id': me, 'bind_host': args.bind, 'bind_port': args.port,
              'key_file': args.key, 'announce_period_s': 0.0, 'default_codec': 'none',
              'peer_ids': []}
    for item in args.param:
        name, value = item.split('=', 1)
        params[name] = yaml.safe_load(value)
    for item in args.peer:
        name, host = item.split('=')
        params['peer_ids'].append(name)
        params.update({f'peers.{name}.host': host, f'peers.{name}.port': args.port,
                       f'peers.{name}.rate_bytes_per_s': args.rate})
    for item in args.via:
        name, relay = item.split('=')
        params['peer_ids'].append(name)
        params[f'peers.{name}.via'] = relay
    context = rclpy.Context()
    rclpy.init(context=context)
    bridge = BridgeNode(context=context, namespace='/' + me,
                        parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    driver = rclpy.create_node('driver', namespace='/' + me, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(bridge)
    executor.add_node(driver)

    def on_status(msg: LinkStatus) -> None:
        for p in msg.peers:
            print(f'STATUS peer={p.peer} connected={p.connected} queued={p.queued_bytes} '
                  f'rtt={p.rtt_s:.3f} loss={p.loss:.3f} path_rate={p.path_rate_bytes_per_s:.0f} '
                  f'budget={p.budget_bytes_per_s:.0f} min_rtt={p.min_rtt_s:.4f}', flush=True)

    driver.create_subscription(LinkStatus, 'link_status', on_status, qos.STATUS)
    if args.diagnostics:
        from diagnostic_msgs.msg import DiagnosticArray

        def on_diagnostics(msg: DiagnosticArray) -> None:
            for status in msg.status:
                if status.hardware_id != me:
                    continue
                values = {kv.key: kv.value for kv in status.values}
                for key in values:
                    if key.startswith('peer.') and key.endswith('.datagram_bytes'):
                        p = key[:-len('datagram_bytes')]
                        print(f"DIAG peer={p[5:-1]} datagram_bytes={values[key]} "
                              f"pmtu_state={values.get(p + 'pmtu_state', '')} "
                              f"pmtu_lowered={values.get('pmtu_lowered', 0)} "
                              f"pmtu_too_big={values.get('pmtu_too_big', 0)}", flush=True)

        driver.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, qos.STATUS)
    if args.receive:
        def on_envelope(env: Envelope) -> None:
            ok = bytes(env.payload) == payload(env.source, env.seq, len(env.payload))
            print(f"{'GOT' if ok else 'BAD'} {env.source} {env.seq}", flush=True)
        driver.create_subscription(Envelope, 'achord/inbox', on_envelope, qos.TRANSPORT)
    if args.send_to:
        outbox = driver.create_publisher(Envelope, 'achord/outbox', qos.TRANSPORT)
        end = time.monotonic() + 20
        while outbox.get_subscription_count() == 0 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        end = time.monotonic() + args.hold_s
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        for seq in range(1, args.count + 1):
            outbox.publish(Envelope(source=me, destination=args.send_to, topic='artifacts',
                                    type_name='std_msgs/msg/String', data_class=2, seq=seq,
                                    codec=0, raw_size=args.size,
                                    payload=payload(me, seq, args.size)))
        print('SENT all', flush=True)
    try:
        while context.ok():
            executor.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        bridge.destroy_node()
        driver.destroy_node()
        context.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
