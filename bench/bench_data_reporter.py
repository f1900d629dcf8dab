#!/usr/bin/env python3
"""
Data Reporter throughput: reporter -> DDS -> reporter on loopback, durable store on.

Two installed `data_reporter` processes are wired directly (spot1's achord/outbox is base's
achord/inbox, base's achord/ack_out is spot1's achord/ack_in), each with its SQLite store in
a temporary directory. This process publishes std_msgs/String messages on spot1's shared topic
(closed loop: at most `--window` messages published and not yet delivered) and counts what
base republishes. Printed per run: messages/s and Mbit/s delivered end to end, and the
resident memory of both reporters at the start and the end of the measurement.

    source scripts/env.sh && python bench/bench_data_reporter.py            # the default table
    python bench/bench_data_reporter.py --seconds 600 --sizes 1024 --codecs none   # memory run
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time

from achord_common import qos
from achord_common.link_status_auth import LinkStatusSigner
from achord_common.team_key import require_key
from achord_common.testing import team_key
from achord_msgs.msg import BufferStatus, LinkStatus, PeerLink
from diagnostic_msgs.msg import DiagnosticArray
from ament_index_python.packages import get_package_prefix
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile
from rclpy.serialization import serialize_message
from std_msgs.msg import String


def rss_mb(pid: int) -> float:
    """Return the resident memory of a process, in MB."""
    try:
        with open(f'/proc/{pid}/status') as status:
            for line in status:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float('nan')


def params(robot: str, store: str, root: str, codec: str, data_class: str, depth: int) -> str:
    text = f"""/**:
  ros__parameters:
    robot_id: {robot}
    store_dir: {store}
    key_file: {team_key(store)}
    default_rate_bytes_per_s: 1.0e9
    pacing_window_s: 0.5
    max_in_flight: 20000
    reorder_window: 40000
"""
    if robot == 'spot1':
        text += f"""    topic_names: [bench]
    topics.bench.type: std_msgs/msg/String
    topics.bench.data_class: {data_class}
    topics.bench.destinations: [base]
    topics.bench.codec: {codec}
    qos_overrides.{root}/spot1/bench.subscription.depth: {depth}
"""
    else:
        text += f"""    qos_overrides.{root}/base/spot1/bench.publisher.depth: {depth}
"""
    return text


def start(exe: str, yaml_path: str, ns: str, remap: str, log_path: str) -> subprocess.Popen:
    log = open(log_path, 'w')
    return subprocess.Popen([exe, '--ros-args', '--params-file', yaml_path, '-r',
                             f'__ns:={ns}', '-r', remap], stdout=log, stderr=subprocess.STDOUT)


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def run_one(ctx, exe: str, *, size: int, codec: str, data_class: str, seconds: float,
            window: int, tmp: str) -> dict:
    root = f'/drbench{os.getpid()}_{codec}_{size}_{data_class.replace("-", "")}'
    # Key topics keep the last N samples: with at most `window` messages between publisher
    # and sink, a history of 2 * window never overwrites one that is still on its way.
    depth = 2 * window
    store = os.path.join(tmp, root.strip('/'))
    procs = []
    for robot, remap in (('base', f'achord/ack_out:={root}/spot1/achord/ack_in'),
                         ('spot1', f'achord/outbox:={root}/base/achord/inbox')):
        path = os.path.join(tmp, f'{root.strip("/")}_{robot}.yaml')
        with open(path, 'w') as f:
            f.write(params(robot, store, root, codec, data_class, depth))
        procs.append(start(exe, path, f'{root}/{robot}', remap,
                           os.path.join(tmp, f'{root.strip("/")}_{robot}.log')))
    node = Node('bench', namespace=root, context=ctx)
    base_profile = qos.KEY if data_class == 'key' else qos.MISSION_CRITICAL
    profile = QoSProfile(reliability=base_profile.reliability,
                         durability=base_profile.durability, history=HistoryPolicy.KEEP_LAST,
                         depth=depth)
    pub = node.create_publisher(String, 'spot1/bench', profile)
    delivered = [0]
    node.create_subscription(String, 'base/spot1/bench',
                             lambda m: delivered.__setitem__(0, delivered[0] + 1), profile,
                             raw=True)
    health: dict[str, dict[str, str]] = {}

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.startswith(root):
                robot = 'base' if status.name.startswith(f'{root}/base/') else 'spot1'
                health[robot] = {kv.key: kv.value for kv in status.values}
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, qos.STATUS)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    rng = random.Random(7)
    pool = [String(data=rng.randbytes(size // 2).hex()) for _ in range(64)]
    raw_size = len(serialize_message(pool[0]))
    published = 0
    try:
        end = time.monotonic() + 30.0
        while delivered[0] == 0 and time.monotonic() < end:
            pub.publish(pool[0])
            published += 1
            executor.spin_once(timeout_sec=0.2)
        if delivered[0] == 0:
            raise RuntimeError(f'nothing delivered in 30 s; see logs in {tmp}')

        def pump(until: float, progress_s: float = 60.0) -> None:
            nonlocal published
            next_progress = time.monotonic() + progress_s
            mark = (time.monotonic(), delivered[0])
            while time.monotonic() < until:
                if time.monotonic() >= next_progress and until - time.monotonic() > 1.0:
                    now = time.monotonic()
                    rate = (delivered[0] - mark[1]) / (now - mark[0])
                    print(f'#   {now - t_start:6.0f} s: {rate:6.0f}'
                          f' msg/s, RSS spot1 {rss_mb(procs[1].pid):.0f} MB, base '
                          f'{rss_mb(procs[0].pid):.0f} MB', flush=True)
                    mark = (now, delivered[0])
                    next_progress = now + progress_s
                while published - delivered[0] < window:
                    pub.publish(pool[published % len(pool)])
                    published += 1
                executor.spin_once(timeout_sec=0.001)

        t_start = time.monotonic()
        pump(time.monotonic() + 2.0)  # warm up
        rss_start = [rss_mb(p.pid) for p in procs]
        t0, n0 = time.monotonic(), delivered[0]
        pump(t0 + seconds)
        t1, n1 = time.monotonic(), delivered[0]
        rss_end = [rss_mb(p.pid) for p in procs]
        msgs = (n1 - n0) / (t1 - t0)
        drain_end = time.monotonic() + 30.0
        while delivered[0] < published and time.monotonic() < drain_end:
            executor.spin_once(timeout_sec=0.05)
        settle = time.monotonic() + 2.5  # one more status period of both reporters
        while time.monotonic() < settle:
            executor.spin_once(timeout_sec=0.05)
        spot, base = health.get('spot1', {}), health.get('base', {})
        delivered_total = max(1, int(base.get('delivered', '0')))
        return {'acks_per_msg': int(base.get('acks_sent', '0')) / delivered_total,
                'resends': int(spot.get('resends', '0')),
                'size': size, 'codec': codec, 'class': data_class, 'msgs_per_s': msgs,
                'mbit_per_s': msgs * raw_size * 8 / 1e6, 'rss_start': rss_start,
                'rss_end': rss_end, 'lost': published - delivered[0], 'published': published}
    finally:
        executor.remove_node(node)
        node.destroy_node()
        for proc in procs:
            stop(proc)


def run_eta(ctx, exe: str, *, tmp: str, messages: int = 3000, size: int = 1024,
            rate: float = 300_000.0) -> list[tuple[float, float, float]]:
    """
    Queue `messages` while the peer is unreachable, reconnect at `rate`, compare ETA to reality.

    This process plays the bridge's link_status (connected, send rate, nothing queued).
    Returns (seconds after reconnect, reported eta, real remaining drain time) per status.
    """
    root = f'/drbench{os.getpid()}_eta'
    store = os.path.join(tmp, root.strip('/'))
    depth = messages + 100
    procs = []
    for robot, remap in (('base', f'achord/ack_out:={root}/spot1/achord/ack_in'),
                         ('spot1', f'achord/outbox:={root}/base/achord/inbox')):
        path = os.path.join(tmp, f'{root.strip("/")}_{robot}.yaml')
        with open(path, 'w') as f:
            f.write(params(robot, store, root, 'none', 'key', depth).replace(
                'default_rate_bytes_per_s: 1.0e9',
                f'default_rate_bytes_per_s: {rate}\n    status_period_s: 0.25'))
        procs.append(start(exe, path, f'{root}/{robot}', remap,
                           os.path.join(tmp, f'{root.strip("/")}_{robot}.log')))
    node = Node('bench_eta', namespace=root, context=ctx)
    profile = QoSProfile(reliability=qos.KEY.reliability, durability=qos.KEY.durability,
                         history=HistoryPolicy.KEEP_LAST, depth=depth)
    pub = node.create_publisher(String, 'spot1/bench', profile)
    link = node.create_publisher(LinkStatus, 'spot1/link_status', qos.STATUS)
    statuses: list[tuple[float, BufferStatus]] = []
    node.create_subscription(BufferStatus, 'spot1/buffer_status',
                             lambda m: statuses.append((time.monotonic(), m)), qos.STATUS)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)

    # A keyed reporter takes only tagged, numbered link_status, as the bridge sends it.
    signer = LinkStatusSigner(require_key({'key_file': team_key(store)}, what=''),
                              epoch=time.time_ns())

    def report(connected: bool) -> None:
        msg = LinkStatus(robot='spot1', peers=[PeerLink(
            peer='base', connected=connected, send_rate_bytes_per_s=rate, queued_bytes=0)])
        signer.sign(msg)
        link.publish(msg)

    next_report = [0.0]

    def spin(seconds: float, connected: bool) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if time.monotonic() >= next_report[0]:  # 1 Hz, as the bridge does
                report(connected)
                next_report[0] = time.monotonic() + 1.0
            executor.spin_once(timeout_sec=0.01)

    try:
        end = time.monotonic() + 30.0
        while link.get_subscription_count() == 0 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
        spin(1.0, False)
        rng = random.Random(3)
        for _ in range(messages):
            pub.publish(String(data=rng.randbytes(size // 2).hex()))
        end = time.monotonic() + 60.0
        while time.monotonic() < end and not (
                statuses and statuses[-1][1].total_messages == messages):
            spin(0.2, False)
        next_report[0] = 0.0
        t_reconnect = time.monotonic()
        while time.monotonic() < t_reconnect + 120.0 and not (
                statuses and statuses[-1][0] > t_reconnect and statuses[-1][1].total_bytes == 0):
            spin(0.2, True)
        t_empty = next(t for t, m in statuses if t > t_reconnect and m.total_bytes == 0)
        return [(t - t_reconnect, m.total_eta_s, t_empty - t) for t, m in statuses
                if t_reconnect < t < t_empty][::4]
    finally:
        executor.remove_node(node)
        node.destroy_node()
        for proc in procs:
            stop(proc)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=10.0, help='measurement per run')
    parser.add_argument('--sizes', type=int, nargs='+', default=[1024, 65536])
    parser.add_argument('--codecs', nargs='+', default=['none', 'bzip2'])
    parser.add_argument('--classes', nargs='*', default=['key', 'mission-critical'])
    parser.add_argument('--no-eta', action='store_true', help='skip the ETA accuracy run')
    args = parser.parse_args()
    exe = os.path.join(get_package_prefix('achord_data_reporter'), 'lib',
                       'achord_data_reporter', 'data_reporter')
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    rows = []
    print(f'# data_reporter -> DDS -> data_reporter, loopback, durable store on, '
          f'{args.seconds:.0f} s per run, ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")}')
    print(f"{'class':<17}{'size':>7} {'codec':<6}{'msg/s':>10}{'Mbit/s':>9}"
          f"{'RSS spot1 MB':>16}{'RSS base MB':>16}{'lost':>6}{'acks/msg':>10}"
          f"{'resends':>9}")
    try:
        with tempfile.TemporaryDirectory(prefix='drbench') as tmp:
            for data_class in args.classes:
                for size in args.sizes:
                    for codec in args.codecs:
                        window = 4000 if size <= 4096 else 64
                        r = run_one(ctx, exe, size=size, codec=codec, data_class=data_class,
                                    seconds=args.seconds, window=window, tmp=tmp)
                        rows.append(r)
                        print(f"{r['class']:<17}{r['size']:>7} {r['codec']:<6}"
                              f"{r['msgs_per_s']:>10.0f}{r['mbit_per_s']:>9.1f}"
                              f"{r['rss_start'][1]:>8.0f}->{r['rss_end'][1]:<6.0f}"
                              f"{r['rss_start'][0]:>8.0f}->{r['rss_end'][0]:<6.0f}"
                              f"{r['lost']:>6}{r['acks_per_msg']:>10.4f}{r['resends']:>9}",
                              flush=True)
            if not args.no_eta:
                print('# ETA after reconnect: 3000 x 1 KB key messages queued while the peer '
                      'was unreachable, link back at 300 kB/s')
                print(f"{'t after reconnect s':>20}{'reported eta s':>16}{'real drain s':>14}"
                      f"{'error %':>9}")
                for t, eta, real in run_eta(ctx, exe, tmp=tmp):
                    err = (eta - real) / real * 100 if real > 0 else float('nan')
                    print(f'{t:>20.1f}{eta:>16.2f}{real:>14.2f}{err:>9.1f}', flush=True)
    finally:
        ctx.try_shutdown()
    return 0 if all(r['lost'] == 0 for r in rows) else 1


if __name__ == '__main__':
    sys.exit(main())
