#!/usr/bin/env python3
"""
ACHORD next to plain ROS 2 reliable QoS (and zenoh, if installed) on one emulated link.

ACHORD is data_reporter + mm_bridge on both sides; all systems run on the same link, in one
run. Prints figures (not part of the test suite); needs root.

Every scenario builds two network namespaces joined by a veth link (test/netlab.py): tbf on
each sender's egress limits the rate, an nft rule on each receiver's ingress drops a random
share of arriving frames (so a lost frame has used its airtime), `ip link set down` cuts it.
The drop is per Ethernet frame (netdev ingress hook) by default: the IP input hook of
DESIGN.md section 6 sees datagrams after reassembly, so a 64 KB DDS datagram (45 fragments)
would be lost as rarely as one frame (`--loss-hook datagram` measures that way).
On that link, one after the other:

  achord   spot1 runs the installed data_reporter and mm_bridge plus a probe publishing the
           local topics; base runs the same two nodes plus a probe subscribing to what the
           base reporter republishes. DDS stays on each namespace's loopback (UDPv4), so only
           the bridges' UDP crosses. Codec 'none' on reporter and bridge (the payloads are
           random bytes: bzip2 cannot shrink them; --codec changes the reporter's).
  ros2     the same probes, but the publisher in spot1 and the subscriber in base talk plain
           DDS across the link: reliable + transient local + keep all, Fast DDS forced onto
           UDPv4 (FASTDDS_BUILTIN_TRANSPORTS), default settings, no compression.
  zenoh    the same payloads over eclipse-zenoh instead of DDS (bench/zenoh_probe.py): peer
           mode, multicast scouting off, base listens on tcp/<its veth address>:7447 and
           spot1 connects; publishers RELIABLE + congestion control BLOCK; shared memory off
           (the namespaces share /dev/shm); defaults otherwise; keys spot1/<topic>.
           Optional: the column exists only where `import zenoh` works
           (pip install -r requirements/bench-zenoh.txt; not in the bootstrap).

Scenarios (payload: UInt8MultiArray of random bytes led by seq, send time and CRC-32):
  steady   2 Mbit/s, 10 % loss; key 2 KB at 40 Hz + mission-critical 8 KB at 4 Hz
           (about half of (1 - loss) x rate) for 30 s.
  outage   the same stream; after 10 s the link is cut for 20 s; the stream stops when the
           link returns; drain time = heal until the last message is delivered, against the
           link-limited ideal backlog / ((1 - loss) x rate).
  bulk     20 Mbit/s, 5 % loss; 320 key messages of 64 KB offered at 1.5 x the link rate.
  large    (issue 15; achord only) one key message of 1, 5, 20 and 50 MB, each in a run of
           its own, over 20 Mbit/s with 1 % loss: delivered intact (CRC), transfer time
           against size / ((1 - loss) x rate), and the peak RSS (VmHWM) of each of the four
           processes, also as k = (peak - RSS before the message) / S.
  overload (issue 15; achord only) 60 s at 2 x capacity over 2 Mbit/s with 5 % loss: key
           4 KB at 112 Hz with max_messages 100 (shed by policy) + mission-critical 8 KB at
           2 Hz (never shed): deliveries per second through the run, what was shed per
           queue (shed_messages.<topic>.<dest>) and dropped by the bridge
           (drop_queue_full.<topic>), and the WARN texts naming the topic.
  latency  2 Mbit/s, 10 % loss; the reliable system saturates its share (ACHORD: the
           bridge's link budget is 75 % of the link; ROS 2: reliable keep-all; zenoh:
           reliable, BLOCK; neither has a limit) with
           8 KB key messages offered at 1.5 x the link rate, while a time-sensitive topic
           (200 B at 50 Hz, DDS best effort, its own participants) crosses the same link;
           in the ACHORD run a second one (200 B at 50 Hz) crosses through the bridges as
           their time-sensitive class (its own share of 20 kB/s within the budget,
           latest value wins, lifespan 0.5 s, never retransmitted).
  sustained (issue 15; achord only) --sustained-s seconds (default 600; --quick 120) at
           70 % of capacity ((1 - loss) x rate) over 2 Mbit/s with 5 % loss: key 2 KB +
           mission-critical 8 KB at 4 Hz; VmRSS of the four processes sampled every 10 s;
           per process the least-squares RSS slope in MiB/min after a 60 s warm-up, the
           start and end RSS, and delivery (exactly once, key in order).

Figures per system: messages delivered (unique / published, duplicates, key order), latency
p50/p99/max (publish to delivery), backlog drain time after the link returns, goodput as a
fraction of (1 - loss) x link rate (delivered payload bytes from the first publish to the
later of the last delivery and the last publish, so 'steady' shows the offered load;
outage: from heal to the last delivery), bytes on the wire (both veth ends' tx bytes,
/proc/net/dev, whole run) per delivered payload byte.

Targets: outage: ACHORD delivers every message and drains within 1.25 x the ideal; latency:
time-sensitive p99 < 50 ms while the bridge saturates its allocation; sustained: every
process's RSS slope below 1 MiB/min and every message delivered exactly once, key in order.

Usage: python bench/bench_vs_dds.py [--quick] [--scenarios steady,outage,bulk,latency]
       [--scenarios large,overload --systems achord]  (issue 15; or large-1MB, ...)
       [--scenarios sustained --systems achord --sustained-s 600]  (issue 15)
       [--systems achord,ros2,zenoh] [--codec none|bzip2|zlib|lzma] [--json PATH]
       (or ./achord bench vs_dds)
JSON goes to bench/results/vs_dds.json by default.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import json
import math
import os
from pathlib import Path
import platform
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))

import netlab  # noqa: E402

PORT = 47560
DUMP_DIR: Path | None = None  # --dump: every message's (seq, sent, received) per run
DOMAIN_SPOT, DOMAIN_BASE, DOMAIN_DDS = 61, 62, 63
TS_TOPIC, TS_HZ, TS_SIZE = 'relative_pose', 50.0, 200
TS_BRIDGE_TOPIC = 'relative_pose_bridge'  # the same, through the bridges (ACHORD runs)
TS_SHARE_BYTES_PER_S = 20_000.0
TS_LIFESPAN_S = 0.5


@dataclass
class Stream:
    """One published topic of a scenario."""

    topic: str
    data_class: str  # 'key' or 'mission-critical' (ROS 2 baseline: reliable keep-all)
    size: int
    rate_hz: float
    count: int


@dataclass
class Scenario:
    name: str
    rate_bit_s: float
    loss: float
    streams: list[Stream]
    description: str
    cut_after_s: float | None = None  # outage: cut this long after the stream starts
    outage_s: float = 0.0
    run_s: float = 0.0  # how long the stream runs (steady, latency)
    wait_s: float = 60.0  # most to wait for the last delivery after the stream ends
    # The bridges' link budget as a share of the tbf rate: the radio's rate, what a user who
    # does not know the path sets; the path rate finds the rest (0.975 before path-rate
    # control, when the bridge sent at its budget and had to stay under the link).
    bridge_share: float = 1.0
    time_sensitive: bool = False
    base_depth: int = 1000
    notes: list[str] = field(default_factory=list)
    group: str = ''  # selects several scenarios at once (--scenarios large)
    reporter_params: dict = field(default_factory=dict)  # both reporters, this scenario only
    rss_every_s: float = 0.0  # sample every process's VmRSS this often through the run


LARGE_MB = (1, 5, 20, 50)
SUSTAINED_S = 600.0  # --sustained-s
SUSTAINED_SHARE = 0.70  # of (1 - loss) x rate
RSS_EVERY_S = 10.0
RSS_WARMUP_S = 60.0  # samples before this are left out of the slope
RSS_SLOPE_LIMIT_MIB_MIN = 1.0


def scenarios(quick: bool, sustained_s: float | None = None) -> list[Scenario]:
    q = 0.4 if quick else 1.0
    steady_s = 8.0 if quick else 30.0
    out = []
    out.append(Scenario(
        'steady', 2e6, 0.10,
        [Stream('telemetry', 'key', 2048, 40.0, int(40 * steady_s)),
         Stream('artifacts', 'mission-critical', 8192, 4.0, int(4 * steady_s))],
        f'steady stream, 2 Mbit/s, 10 % loss, {steady_s:.0f} s, offered ~0.5 x capacity',
        run_s=steady_s, wait_s=5.0 if quick else 30.0))
    pre, outage = (5.0, 10.0) if quick else (10.0, 20.0)
    out.append(Scenario(
        'outage', 2e6, 0.10,
        [Stream('telemetry', 'key', 2048, 40.0, 100_000),
         Stream('artifacts', 'mission-critical', 8192, 4.0, 100_000)],
        f'same stream, link cut for {outage:.0f} s after {pre:.0f} s, stream stops at heal',
        cut_after_s=pre, outage_s=outage, wait_s=15.0 if quick else 120.0))
    bulk_n = int(320 * q)
    out.append(Scenario(
        'bulk', 20e6, 0.05,
        [Stream('map', 'key', 65536, 1.5 * 20e6 / 8 / 65536, bulk_n)],
        f'bulk transfer, 20 Mbit/s, 5 % loss, {bulk_n} x 64 KB offered at 1.5 x the link',
        wait_s=12.0 if quick else 90.0, base_depth=400))
    lat_s = 8.0 if quick else 20.0
    out.append(Scenario(
        'latency', 2e6, 0.10,
        [Stream('map', 'key', 8192, 1.5 * 2e6 / 8 / 8192, int(1.5 * 2e6 / 8 / 8192 * lat_s))],
        f'time-sensitive 200 B at 50 Hz over DDS best effort (and, ACHORD, through the '
        f'bridges) while the reliable system saturates (ACHORD bridge budget 0.75 x link), '
        f'2 Mbit/s, 10 % loss, {lat_s:.0f} s',
        run_s=lat_s, wait_s=1.0, bridge_share=0.75, time_sensitive=True))
    for mb in LARGE_MB:
        out.append(Scenario(
            f'large-{mb}MB', 20e6, 0.01, [Stream('map', 'key', mb * 1_000_000, 1.0, 1)],
            f'one key message of {mb} MB, 20 Mbit/s, 1 % loss', wait_s=60.0 + 2.0 * mb,
            group='large'))
    over_s = 15.0 if quick else 60.0
    capacity = 0.95 * 2e6 / 8
    key_hz = (2 * capacity - 8192 * 2.0) / 4096
    out.append(Scenario(
        'overload', 2e6, 0.05,
        [Stream('telemetry', 'key', 4096, key_hz, int(key_hz * over_s)),
         Stream('artifacts', 'mission-critical', 8192, 2.0, int(2.0 * over_s))],
        f'{over_s:.0f} s offered at 2 x capacity (key {key_hz:.0f} Hz x 4 KB, shed by '
        'max_messages 100; mission-critical 2 Hz x 8 KB), 2 Mbit/s, 5 % loss',
        run_s=over_s, wait_s=30.0, reporter_params={'topics.telemetry.max_messages': 100}))
    sus_s = sustained_s or (120.0 if quick else SUSTAINED_S)
    offered = SUSTAINED_SHARE * (1 - 0.05) * 2e6 / 8
    mc_hz = 4.0
    sus_key_hz = (offered - 8192 * mc_hz) / 2048
    out.append(Scenario(
        'sustained', 2e6, 0.05,
        [Stream('telemetry', 'key', 2048, sus_key_hz, int(sus_key_hz * sus_s)),
         Stream('artifacts', 'mission-critical', 8192, mc_hz, int(mc_hz * sus_s))],
        f'{sus_s:.0f} s at {SUSTAINED_SHARE:.0%} of (1 - loss) x rate (key '
        f'{sus_key_hz:.1f} Hz x 2 KB + mission-critical {mc_hz:g} Hz x 8 KB = '
        f'{offered / 1000:.1f} kB/s), 2 Mbit/s, 5 % loss; VmRSS every {RSS_EVERY_S:g} s',
        run_s=sus_s, wait_s=60.0, rss_every_s=RSS_EVERY_S))
    return out


# -- one run of one system on the scenario's link ------------------------------------------

@dataclass
class Run:
    probes: list  # [(probe, role)]
    nodes: list
    start_wire: tuple[int, int]


def _wire(lab_link) -> tuple[int, int]:
    a = netlab.dev_bytes(lab_link.a, lab_link.dev_a)[1]
    b = netlab.dev_bytes(lab_link.b, lab_link.dev_b)[1]
    return a, b


def _publish_specs(sc: Scenario, qos_of) -> list[dict]:
    return [{'topic': s.topic, 'qos': qos_of(s), 'count': s.count, 'rate_hz': s.rate_hz,
             'size': s.size, 'match_timeout_s': 60.0, 'hold_at': 0} for s in sc.streams]


REPORTER_EXTRA: dict = {}  # --reporter-param name=value (both reporters)
BRIDGE_EXTRA: dict = {}  # --bridge-param name=value (both bridges)


def _param_value(text: str):
    try:
        return json.loads(text)
    except ValueError:
        return text


def start_achord(sc: Scenario, link, workdir: str, codec: str) -> tuple[object, object, list]:
    key = Path(workdir) / 'key'
    key.write_text('7d' * 32)
    topics = {s.topic: s.data_class for s in sc.streams}
    link_bytes = sc.rate_bit_s / 8 * sc.bridge_share
    bridge_extra = {'default_codec': 'none', **{f'topics.{t}.codec': 'none' for t in topics}}
    ts_sends: dict = {}
    if sc.time_sensitive:
        p = f'topics.{TS_BRIDGE_TOPIC}.'
        bridge_extra.update({'topic_names': [*topics, TS_BRIDGE_TOPIC],
                             p + 'data_class': 'time-sensitive',
                             p + 'type': 'std_msgs/msg/UInt8MultiArray',
                             p + 'rate_bytes_per_s': TS_SHARE_BYTES_PER_S,
                             p + 'lifespan_s': TS_LIFESPAN_S})
        ts_sends = {p + 'destinations': ['base']}
    common = dict(workdir=workdir, topics=topics, key_file=str(key), port=PORT,
                  link_bytes_per_s=link_bytes,
                  reporter_extra={**sc.reporter_params, **REPORTER_EXTRA})
    base = netlab.start_robot(link.b, robot_id='base', peer_id='spot1', bind_addr=link.addr_b,
                              peer_addr=link.addr_a, domain_id=DOMAIN_BASE, sends=False,
                              topic_extra={'qos.history': 'keep_last',
                                           'qos.depth': sc.base_depth},
                              bridge_extra={**bridge_extra, **BRIDGE_EXTRA}, **common)
    spot = netlab.start_robot(link.a, robot_id='spot1', peer_id='base', bind_addr=link.addr_a,
                              peer_addr=link.addr_b, domain_id=DOMAIN_SPOT, sends=True,
                              topic_extra={'codec': codec},
                              bridge_extra={**bridge_extra, **ts_sends, **BRIDGE_EXTRA},
                              **common)
    sink = netlab.Probe(link.b, {'namespace': '/base', 'diagnostics': True, 'subscribe': [
        {'topic': f'spot1/{s.topic}', 'qos': s.data_class} for s in sc.streams]},
        netlab.ros_env(DOMAIN_BASE))
    source = netlab.Probe(link.a, {'namespace': '/spot1', 'diagnostics': True,
                                   'link_status': True,
                                   'publish': _publish_specs(sc, lambda s: s.data_class)},
                          netlab.ros_env(DOMAIN_SPOT))
    return source, sink, [*spot, *base]


def start_ros2(sc: Scenario, link, workdir: str, codec: str) -> tuple[object, object, list]:
    env = netlab.ros_env(DOMAIN_DDS, across_hosts=True)
    sink = netlab.Probe(link.b, {'name': 'sink', 'namespace': '/base', 'subscribe': [
        {'topic': f'/spot1/{s.topic}', 'qos': 'reliable-keep-all'} for s in sc.streams]}, env)
    source = netlab.Probe(link.a, {'name': 'source', 'namespace': '/spot1',
                                   'publish': _publish_specs(sc, lambda s: 'reliable-keep-all')},
                          env)
    return source, sink, []


ZENOH_PROBE = (sys.executable, str(ROOT / 'bench' / 'zenoh_probe.py'))
ZENOH_PORT = 7447


def start_zenoh(sc: Scenario, link, workdir: str, codec: str) -> tuple[object, object, list]:
    env = dict(os.environ)
    endpoint = f'tcp/{link.addr_b}:{ZENOH_PORT}'
    sink = netlab.Probe(link.b, {'listen': [endpoint], 'subscribe': [
        {'topic': f'spot1/{s.topic}'} for s in sc.streams]}, env, argv=ZENOH_PROBE)
    # Connecting before the base listens costs a zenoh retry period (1 s and up).
    netlab.wait_until(sink.ready.is_set, 30.0)
    source = netlab.Probe(link.a, {'namespace': 'spot1', 'connect': [endpoint],
                                   'publish': _publish_specs(sc, lambda s: 'reliable')},
                          env, argv=ZENOH_PROBE)
    return source, sink, []


def _zenoh_importable() -> bool:
    try:
        import zenoh  # noqa: F401
    except ImportError:
        return False
    return True


SYSTEMS = {'achord': start_achord, 'ros2': start_ros2}
if _zenoh_importable():
    SYSTEMS['zenoh'] = start_zenoh


def _ts_probes(link, sc: Scenario, *, topic: str, sink_topic: str, domains: tuple[int, int],
               across_hosts: bool) -> tuple[object, object]:
    """Start a time-sensitive publisher in spot1 and its subscriber in base; wait for a match."""
    sink = netlab.Probe(link.b, {'name': 'ts_sink', 'namespace': '/base', 'subscribe': [
        {'topic': sink_topic, 'qos': 'time-sensitive'}]},
        netlab.ros_env(domains[1], across_hosts=across_hosts))
    source = netlab.Probe(link.a, {'name': 'ts_source', 'namespace': '/spot1', 'publish': [
        {'topic': topic, 'qos': 'time-sensitive', 'count': int(TS_HZ * (sc.run_s + 120)),
         'rate_hz': TS_HZ, 'size': TS_SIZE}]},
        netlab.ros_env(domains[0], across_hosts=across_hosts))
    netlab.wait_until(lambda: topic in source.matched, 60.0)
    return source, sink


def run_system(system: str, sc: Scenario, link, codec: str) -> dict:
    workdir = tempfile.mkdtemp(prefix=f'vsdds_{system}_')
    wire0 = _wire(link)
    # name -> (source probe, sink probe, topic the sink reads)
    ts_probes: dict[str, tuple[object, object, str]] = {}
    if sc.time_sensitive:
        # Matched before the reliable traffic starts: a saturated link would starve DDS
        # discovery, and this measures the latency of a running time-sensitive topic.
        ts_probes['time_sensitive'] = (*_ts_probes(
            link, sc, topic=TS_TOPIC, sink_topic=f'/spot1/{TS_TOPIC}',
            domains=(DOMAIN_DDS + 1, DOMAIN_DDS + 1), across_hosts=True), f'/spot1/{TS_TOPIC}')
    source, sink, nodes = SYSTEMS[system](sc, link, workdir, codec)
    if sc.time_sensitive and system == 'achord':
        # Through the bridges: DDS stays in each namespace, the bridges carry the samples.
        ts_probes['time_sensitive_bridge'] = (*_ts_probes(
            link, sc, topic=TS_BRIDGE_TOPIC, sink_topic=f'spot1/{TS_BRIDGE_TOPIC}',
            domains=(DOMAIN_SPOT, DOMAIN_BASE), across_hosts=False), f'spot1/{TS_BRIDGE_TOPIC}')
    started = time.monotonic()
    try:
        # The stream starts once the publisher matched (printed by the probe).
        if not netlab.wait_until(lambda: len(source.matched) == len(sc.streams), 90.0):
            raise RuntimeError(f'{system}: publishers never matched: {source.other[-5:]} '
                               + ' '.join(n.log(10) for n in nodes))
        if system == 'achord' and not netlab.wait_until(
                lambda: _transport_matched(source) and _transport_matched(sink), 60.0):
            raise RuntimeError('achord: a data_reporter never matched its mm_bridge: '
                               f'{source.diagnostics} {sink.diagnostics}')
        # Every system's stream starts when it is ready to carry it (publishers hold at 0
        # until then): the scenarios measure the transfer, not the start-up (DDS matching
        # inside spot1 idled ACHORD's link for 0.35 s of a 9 s bulk transfer).
        source.resume_publishing()
        rss_before = {_label(n): n.rss() or 0 for n in nodes}
        stream_start = time.monotonic()
        stream_start_ns = time.time_ns()
        heal_ns = None
        rss_samples: list = []
        if sc.cut_after_s is not None:
            time.sleep(sc.cut_after_s)
            link.cut()
            time.sleep(sc.outage_s)
            source.stop_publishing()
            link.heal()
            heal_ns = time.time_ns()
        elif sc.run_s:
            rss_samples = _sample_rss(nodes, sc.run_s, sc.rss_every_s)
            source.stop_publishing()
        netlab.wait_until(lambda: len(source.done) == len(sc.streams), 120.0)
        published = {t: n for t, n in source.done.items()}

        def all_in() -> bool:
            return all(len(set(sink.seqs(_sink_topic(system, t)))) >= n
                       for t, n in published.items())
        netlab.wait_until(all_in, sc.wait_s, poll_s=0.05)
        time.sleep(1.0)  # late duplicates
        wire1 = _wire(link)
        result = measure(system, sc, source, sink, published, heal_ns, wire0, wire1,
                         stream_start)
        # Time-sensitive: only what was sent while the reliable stream ran.
        stop_ns = max((t for rows in source.published.values() for _, t in rows),
                      default=stream_start_ns)

        def during(sent_ns: int) -> bool:
            return stream_start_ns <= sent_ns <= stop_ns
        for name, (ts_source, ts_sink, sink_topic) in ts_probes.items():
            result[name] = latency_figures(
                [r for r in ts_sink.rows(sink_topic) if during(r[1])],
                sum(1 for rows in ts_source.published.values() for _, t in rows if during(t)),
                fresh_s=TS_LIFESPAN_S)
        result['elapsed_s'] = round(time.monotonic() - started, 1)
        if DUMP_DIR is not None:
            rows = {t: sink.rows(_sink_topic(system, t)) for t in published}
            (DUMP_DIR / f'vs_dds_{sc.name}_{system}_rows.json').write_text(json.dumps(
                {'heal_ns': heal_ns, 'published': source.published, 'received': rows,
                 'link_status': source.links}))
        result['counters'] = {name: _counters(values) for probe in (source, sink)
                              for name, values in probe.diagnostics.items()}
        result['rss_mib'] = {_label(n): round((n.rss() or 0) / 2**20, 1) for n in nodes}
        result['rss_before_mib'] = {k: round(v / 2**20, 1) for k, v in rss_before.items()}
        result['peak_rss_mib'] = {_label(n): round((n.rss('VmHWM') or 0) / 2**20, 1)
                                  for n in nodes}
        if sc.group == 'large':
            size = sc.streams[0].size
            result['k_peak_over_size'] = {
                name: round((result['peak_rss_mib'][name] * 2**20 - rss_before[name]) / size, 2)
                for name in rss_before}
        if sc.name == 'overload':
            result.update(overload_figures(sc, sink, source, stream_start_ns))
        if sc.rss_every_s:
            result.update(rss_trend(rss_samples, RSS_WARMUP_S))
        return result
    finally:
        for probe in (source, sink, *(p for ts in ts_probes.values() for p in ts[:2])):
            probe.close()
        for node in nodes:
            node.stop()


def _label(node) -> str:
    """'spot1/data_reporter': the robot (its namespace) and the executable."""
    ns = next((a.split('=/', 1)[1] for a in node.argv if a.startswith('__ns:=/')), '?')
    return f'{ns}/{os.path.basename(node.argv[0])}'


def _sample_rss(nodes: list, run_s: float, every_s: float) -> list:
    """Sleep run_s; every every_s (0: never) record (s since start, {process: VmRSS})."""
    start = time.monotonic()
    samples = []
    while every_s:
        t = time.monotonic() - start
        samples.append((round(t, 1), {_label(n): n.rss() or 0 for n in nodes}))
        if t + every_s > run_s:
            break
        time.sleep(max(0.0, start + len(samples) * every_s - time.monotonic()))
    time.sleep(max(0.0, start + run_s - time.monotonic()))
    return samples


def _slope(points: list[tuple[float, float]]) -> float | None:
    """Least-squares slope of y over x (None below two distinct x)."""
    n = len(points)
    if n < 2:
        return None
    mx = sum(x for x, _ in points) / n
    my = sum(y for _, y in points) / n
    sxx = sum((x - mx) ** 2 for x, _ in points)
    return sum((x - mx) * (y - my) for x, y in points) / sxx if sxx else None


def rss_trend(samples: list, warmup_s: float) -> dict:
    """Per process: RSS slope in MiB/min after the warm-up, start and end RSS, all samples."""
    names = list(samples[0][1]) if samples else []
    out: dict = {'rss_warmup_s': warmup_s, 'rss_samples_mib': [
        [t, {k: round(v / 2**20, 2) for k, v in rss.items()}] for t, rss in samples]}
    trend = {}
    for name in names:
        pts = [(t / 60, rss[name] / 2**20) for t, rss in samples if t >= warmup_s]
        slope = _slope(pts)
        trend[name] = {'slope_mib_per_min': None if slope is None else round(slope, 3),
                       'start_mib': round(samples[0][1][name] / 2**20, 1),
                       'after_warmup_mib': round(pts[0][1], 1) if pts else None,
                       'end_mib': round(samples[-1][1][name] / 2**20, 1),
                       'samples_in_slope': len(pts)}
    out['rss_trend'] = trend
    return out


def overload_figures(sc: Scenario, sink, source, start_ns: int) -> dict:
    """Deliveries per second through the run, and what was dropped by which policy."""
    seconds = int(sc.run_s + sc.wait_s)
    per_s = {s.topic: [0] * seconds for s in sc.streams}
    for s in sc.streams:
        for seq, sent, recv, ok, size in sink.rows(_sink_topic('achord', s.topic)):
            i = int((recv - start_ns) / 1e9)
            if 0 <= i < seconds:
                per_s[s.topic][i] += 1
    run = int(sc.run_s)
    total = [sum(col) for col in zip(*per_s.values())][:run]
    dropped = {name: {k: v for k, v in values.items()
                      if k.startswith(('shed_messages.', 'drop_queue_full'))}
               for probe in (source, sink) for name, values in probe.diagnostics.items()}
    warnings = sorted({msg for probe in (source, sink) for name, level, text in probe.problems
                       for msg in text.split('; ') if 'shed' in msg or 'queue full' in msg})
    return {'delivered_per_s': per_s,
            'run_per_s_min_median_max': [min(total), sorted(total)[len(total) // 2],
                                         max(total)] if total else None,
            'seconds_without_delivery': sum(1 for n in total if n == 0),
            'dropped_by_policy': {k: v for k, v in dropped.items() if v},
            'warnings': [w[:160] for w in warnings][:12]}


def _transport_matched(probe) -> bool:
    """Whether the probe's data_reporter sees a bridge on all four transport topics."""
    for name, values in dict(probe.diagnostics).items():
        if 'data_reporter' in name:
            return all(values.get(f'matched.achord/{t}', '0') != '0'
                       for t in ('outbox', 'ack_in', 'inbox', 'ack_out'))
    return False


def _counters(values: dict[str, str]) -> dict[str, str]:
    """Every non-zero counter and gauge of one /diagnostics entry (what explains a run)."""
    return {k: v for k, v in values.items() if v not in ('0', '0.0', 'false', '')}


def _sink_topic(system: str, topic: str) -> str:
    return f'/spot1/{topic}' if system == 'ros2' else f'spot1/{topic}'


def _pct(values: list[float], q: float) -> float | None:
    if not values:
        return None
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, math.ceil(q * len(ordered)) - 1))]


def latency_figures(rows, published: int, *, fresh_s: float | None = None) -> dict:
    first: dict[int, float] = {}
    for seq, sent, recv, ok, _ in rows:
        first.setdefault(seq, (recv - sent) / 1e6)
    lat = list(first.values())
    out = {'published': published, 'delivered': len(first),
           'latency_ms_p50': _round(_pct(lat, 0.50)), 'latency_ms_p99': _round(_pct(lat, 0.99)),
           'latency_ms_max': _round(max(lat) if lat else None)}
    if fresh_s is not None:
        # Delivered within the lifespan, of everything published: what the reader could use.
        fresh = sum(1 for ms in lat if ms <= fresh_s * 1000)
        out['fresh_share'] = round(fresh / published, 3) if published else None
    return out


def _round(value, digits: int = 1):
    return None if value is None else round(value, digits)


def measure(system: str, sc: Scenario, source, sink, published: dict, heal_ns, wire0, wire1,
            stream_start: float) -> dict:
    sizes = {s.topic: s.size for s in sc.streams}
    classes = {s.topic: s.data_class for s in sc.streams}
    delivered = dupes = corrupt = 0
    order_ok = True
    latencies: list[float] = []
    delivered_bytes = 0
    last_recv = 0
    backlog_bytes = 0
    drain_bytes = 0
    for topic, count in published.items():
        rows = sink.rows(_sink_topic(system, topic))
        seen: dict[int, int] = {}
        for seq, sent, recv, ok, size in rows:
            if seq in seen:
                dupes += 1
                continue
            if not 1 <= seq <= count:
                continue
            seen[seq] = recv
            corrupt += not ok
            latencies.append((recv - sent) / 1e6)
            delivered_bytes += sizes[topic]
            last_recv = max(last_recv, recv)
            if heal_ns is not None and recv >= heal_ns:
                drain_bytes += sizes[topic]
        delivered += len(seen)
        if classes[topic] == 'key':
            firsts = list(seen)
            order_ok &= firsts == sorted(firsts)
        if heal_ns is not None:
            backlog_bytes += sizes[topic] * sum(1 for r in seen.values() if r >= heal_ns)
            backlog_bytes += sizes[topic] * (count - len(seen))
    total = sum(published.values())
    first_pub = min((rows[0][1] for rows in source.published.values() if rows),
                    default=math.inf)
    last_pub = max((rows[-1][1] for rows in source.published.values() if rows), default=0)
    capacity = (1 - sc.loss) * sc.rate_bit_s / 8
    out = {'published': total, 'delivered': delivered, 'duplicates': dupes,
           'corrupt': corrupt, 'key_in_order': order_ok,
           'latency_ms_p50': _round(_pct(latencies, 0.50)),
           'latency_ms_p99': _round(_pct(latencies, 0.99)),
           'latency_ms_max': _round(max(latencies) if latencies else None),
           'delivered_bytes': delivered_bytes}
    wire = (wire1[0] - wire0[0]) + (wire1[1] - wire0[1])
    out['wire_bytes'] = wire
    out['wire_per_delivered_byte'] = round(wire / delivered_bytes, 3) if delivered_bytes else None
    if heal_ns is not None:
        everything = delivered == total
        drain_s = (last_recv - heal_ns) / 1e9 if everything and last_recv >= heal_ns else None
        ideal = backlog_bytes / capacity
        out.update({'backlog_bytes': backlog_bytes, 'ideal_drain_s': round(ideal, 2),
                    'drain_s': _round(drain_s, 2),
                    'drain_ratio': round(drain_s / ideal, 3) if drain_s and ideal else None})
        after = sorted(recv for topic in published
                       for seq, sent, recv, ok, size in sink.rows(_sink_topic(system, topic))
                       if recv >= heal_ns)
        out['first_delivery_after_heal_s'] = (round((after[0] - heal_ns) / 1e9, 2)
                                              if after else None)
        span = (last_recv - heal_ns) / 1e9 if last_recv > heal_ns else None
        out['goodput_fraction'] = (round(drain_bytes / span / capacity, 3) if span else None)
    elif max(last_recv, last_pub) > first_pub:
        span = (max(last_recv, last_pub) - first_pub) / 1e9
        out['goodput_fraction'] = round(delivered_bytes / span / capacity, 3)
    else:
        out['goodput_fraction'] = None
    return out


# -- report ---------------------------------------------------------------------------------

def _ts_rows(name: str, label: str) -> list:
    """Table rows of one time-sensitive topic: delivered, latency, fresh share."""
    return [
        (f'{label} delivered', lambda r: (f"{r[name]['delivered']}/{r[name]['published']}"
                                          if name in r else '-')),
        (f'{label} p50/p99/max ms', lambda r: (
            '/'.join(_fmt(r[name][k]) for k in
                     ('latency_ms_p50', 'latency_ms_p99', 'latency_ms_max'))
            if name in r else '-')),
        (f'{label} fresh share', lambda r: _fmt(r[name].get('fresh_share'))
         if name in r else '-')]


ROWS = [('delivered', lambda r: f"{r['delivered']}/{r['published']}"),
        ('duplicates', lambda r: str(r['duplicates'])),
        ('key in order', lambda r: 'yes' if r['key_in_order'] else 'NO'),
        ('latency p50 ms', lambda r: _fmt(r['latency_ms_p50'])),
        ('latency p99 ms', lambda r: _fmt(r['latency_ms_p99'])),
        ('latency max ms', lambda r: _fmt(r['latency_ms_max'])),
        ('drain s (ideal)', lambda r: (f"{_fmt(r.get('drain_s'))} ({r['ideal_drain_s']})"
                                       if 'ideal_drain_s' in r else '-')),
        ('goodput / (1-loss)rate', lambda r: _fmt(r.get('goodput_fraction'))),
        ('wire B / delivered B', lambda r: _fmt(r.get('wire_per_delivered_byte'))),
        *(row for name, label in (('time_sensitive', 'TS DDS'),
                                  ('time_sensitive_bridge', 'TS bridge'))
          for row in _ts_rows(name, label))]


def _fmt(value) -> str:
    if value is None:
        return 'n/a'
    return f'{value:g}' if isinstance(value, float) else str(value)


def targets(sc: Scenario, results: dict) -> list[dict]:
    a = results.get('achord')
    if a is None or 'error' in a:
        return []
    out = []
    if sc.name == 'outage':
        ok = (a['delivered'] == a['published'] and a['duplicates'] == 0
              and a['drain_ratio'] is not None and a['drain_ratio'] <= 1.25)
        out.append({'target': 'ACHORD delivers every message once and drains within 1.25 x '
                              'the link-limited ideal',
                    'measured': f"{a['delivered']}/{a['published']}, drain {a['drain_s']} s = "
                                f"{a['drain_ratio']} x ideal {a['ideal_drain_s']} s",
                    'pass': ok})
    if sc.group == 'large':
        out.append({'target': 'the message arrives intact (CRC)',
                    'measured': f"{a['delivered']}/1, corrupt {a['corrupt']}",
                    'pass': a['delivered'] == 1 and a['corrupt'] == 0})
    if sc.name == 'sustained':
        slopes = {n: v['slope_mib_per_min'] for n, v in a['rss_trend'].items()}
        out.append({'target': f'every RSS slope below {RSS_SLOPE_LIMIT_MIB_MIN:g} MiB/min '
                              f'(least squares after {RSS_WARMUP_S:g} s)',
                    'measured': ', '.join(f'{n} {s}' for n, s in slopes.items()),
                    'pass': len(slopes) == 4 and all(
                        s is not None and s < RSS_SLOPE_LIMIT_MIB_MIN
                        for s in slopes.values())})
        out.append({'target': 'every message delivered exactly once, key in order',
                    'measured': f"{a['delivered']}/{a['published']}, duplicates "
                                f"{a['duplicates']}, key in order {a['key_in_order']}",
                    'pass': a['delivered'] == a['published'] and a['duplicates'] == 0
                    and a['key_in_order']})
    if sc.name == 'overload':
        mc = next(s for s in sc.streams if s.data_class == 'mission-critical')
        got_mc = sum(a['delivered_per_s'][mc.topic])
        out.append({'target': 'delivery never stops at 2 x capacity and no mission-critical '
                              'message is lost',
                    'measured': f"{a['seconds_without_delivery']} s without a delivery, "
                                f'mission-critical {got_mc}/{mc.count}',
                    'pass': a['seconds_without_delivery'] == 0 and got_mc >= mc.count})
    for name, how in (('time_sensitive', 'over DDS best effort'),
                      ('time_sensitive_bridge', 'through the bridges')):
        if sc.name == 'latency' and name in a:
            p99 = a[name]['latency_ms_p99']
            out.append({'target': f'time-sensitive {how}: p99 < 50 ms while the bridge '
                                  'saturates',
                        'measured': f"p99 {p99} ms, fresh share {a[name].get('fresh_share')}",
                        'pass': p99 is not None and p99 < 50.0})
    return out


def print_scenario(sc: Scenario, results: dict) -> None:
    names = list(results)
    print(f'\n== {sc.name}: {sc.description}')
    width = 24
    print(' ' * width + ''.join(f'{n:>22}' for n in names))
    for label, fn in ROWS:
        cells = []
        for n in names:
            r = results[n]
            cells.append('error' if 'error' in r else fn(r))
        print(f'{label:<{width}}' + ''.join(f'{c:>22}' for c in cells))
    for n in names:
        if 'error' in results[n]:
            print(f'  {n}: {results[n]["error"]}')
    for n, r in results.items():
        if 'peak_rss_mib' not in r:
            continue
        print(f"  {n} peak RSS MiB (VmHWM): {r['peak_rss_mib']}; before the stream: "
              f"{r['rss_before_mib']}")
        if 'k_peak_over_size' in r:
            size = sc.streams[0].size
            ideal = size / ((1 - sc.loss) * sc.rate_bit_s / 8)
            lat = r['latency_ms_max']
            print(f"  {n} transfer {_fmt(lat and lat / 1000)} s for {size / 1e6:g} MB "
                  f"(ideal {ideal:.2f} s at (1-loss) x rate: "
                  f"{_fmt(lat and round(lat / 1000 / ideal, 2))} x); intact: "
                  f"{r['corrupt'] == 0 and r['delivered'] == 1}; "
                  f"k = (peak - before) / S: {r['k_peak_over_size']}")
        if 'delivered_per_s' in r:
            print(f"  {n} deliveries per second over the run (min/median/max): "
                  f"{r['run_per_s_min_median_max']}, seconds with none: "
                  f"{r['seconds_without_delivery']}")
            for topic, row in r['delivered_per_s'].items():
                print(f'    {topic:<10} ' + ' '.join(str(x) for x in row))
            print(f"  {n} dropped by policy: {r['dropped_by_policy']}")
            for w in r['warnings']:
                print(f'    WARN: {w}')
        if 'rss_trend' in r:
            print(f"  {n} VmRSS every {sc.rss_every_s:g} s, slope by least squares after "
                  f"{r['rss_warmup_s']:g} s:")
            for name, v in r['rss_trend'].items():
                print(f"    {name:<22} slope {_fmt(v['slope_mib_per_min'])} MiB/min; start "
                      f"{v['start_mib']} MiB, after warm-up {v['after_warmup_mib']} MiB, end "
                      f"{v['end_mib']} MiB ({v['samples_in_slope']} samples)")
    for t in targets(sc, results):
        print(f"  target: {t['target']}: {t['measured']}: {'PASS' if t['pass'] else 'FAIL'}")


def machine() -> dict:
    model = ''
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    return {'nproc': os.cpu_count(), 'cpu': model, 'kernel': platform.release(),
            'python': platform.python_version(),
            'load_average_start': [round(x, 2) for x in os.getloadavg()]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true', help='shorter runs (under 3 minutes)')
    parser.add_argument('--scenarios', default='steady,outage,bulk,latency')
    parser.add_argument('--systems', default=','.join(SYSTEMS))
    parser.add_argument('--codec', default='none', choices=['none', 'bzip2', 'zlib', 'lzma'],
                        help="the sending reporter's codec (the bridge's stays 'none')")
    parser.add_argument('--json', default=str(ROOT / 'bench' / 'results' / 'vs_dds.json'))
    parser.add_argument('--loss-hook', default='frame', choices=['frame', 'datagram'],
                        help="where nft drops: 'frame' = netdev ingress, each Ethernet "
                             "frame (default, as radio frames); 'datagram' = IP input hook, "
                             'after reassembly (DESIGN.md section 6)')
    parser.add_argument('--dump', action='store_true',
                        help='also write every message of every run to bench/results/')
    parser.add_argument('--sustained-s', type=float, default=None,
                        help=f'length of the sustained run (default {SUSTAINED_S:g}; '
                             '--quick 120)')
    parser.add_argument('--reporter-param', action='append', default=[], metavar='NAME=VALUE',
                        help='set a data_reporter parameter on both robots (repeatable)')
    parser.add_argument('--bridge-param', action='append', default=[], metavar='NAME=VALUE',
                        help='set an mm_bridge parameter on both robots (repeatable)')
    parser.add_argument('--bridge-share', type=float, default=None, metavar='SHARE',
                        help='the bridges\' link budget as a share of the tbf rate in every '
                             'scenario but latency (default 1.0: the radio\'s rate, the path '
                             'rate finds the rest; 0.975 was the default before 2026-12-21)')
    parser.add_argument('--burst-bytes', type=int, default=netlab.BURST_BYTES, metavar='B',
                        help='the tbf burst of each end (default %(default)s: a sender idle '
                             'for 131 ms at 2 Mbit/s then crosses 32 KB at veth speed; two '
                             'frames, 3028, is closer to a radio that sends at its rate)')
    args = parser.parse_args(argv)
    if args.burst_bytes < 1514:
        parser.error(f'--burst-bytes {args.burst_bytes}: at least one frame (1514)')
    for text, target in [(t, REPORTER_EXTRA) for t in args.reporter_param] + [
            (t, BRIDGE_EXTRA) for t in args.bridge_param]:
        name, _, value = text.partition('=')
        target[name] = _param_value(value)
    global DUMP_DIR
    if args.dump:
        DUMP_DIR = Path(args.json).parent
        DUMP_DIR.mkdir(parents=True, exist_ok=True)
    reason = netlab.unavailable_reason()
    if reason is not None:
        print(f'bench_vs_dds needs the network lab: {reason}')
        return 2
    for pkg, exe in (('achord_data_reporter', 'data_reporter'),
                     ('achord_mm_bridge', 'mm_bridge')):
        if netlab.installed_executable(pkg, exe) is None:
            print(f'{pkg} {exe} is not installed: run ./achord setup')
            return 2
    systems = args.systems.split(',')
    unknown = [s for s in systems if s not in SYSTEMS]
    if unknown:
        print(f'unknown or unavailable systems {unknown} (have {list(SYSTEMS)}; zenoh: '
              'pip install -r requirements/bench-zenoh.txt)')
        return 2
    if 'zenoh' not in SYSTEMS:
        print('eclipse-zenoh is not installed: no zenoh column (optional: '
              'pip install -r requirements/bench-zenoh.txt)')
    wanted = args.scenarios.split(',')
    info = machine()
    command = 'python bench/bench_vs_dds.py ' + ' '.join(argv if argv is not None
                                                         else sys.argv[1:])
    print(f"machine: {info['nproc']} x {info['cpu']}, load average "
          f"{info['load_average_start']}; command: {command.strip()}")
    print(f'codecs: achord reporter {args.codec}, bridge none; ros2 none (DDS has none); '
          'zenoh none')
    share = args.bridge_share if args.bridge_share is not None else Scenario.bridge_share
    print(f'bridge budget: {share} x the tbf rate (latency: 0.75)')
    if REPORTER_EXTRA or BRIDGE_EXTRA:
        print(f'non-default parameters: reporter {REPORTER_EXTRA}, bridge {BRIDGE_EXTRA}')
    print(f'loss: nft on each receiver, per {args.loss_hook}')
    report = {'machine': info, 'command': command.strip(), 'quick': args.quick,
              'loss_hook': args.loss_hook,
              'reporter_params': REPORTER_EXTRA, 'bridge_params': BRIDGE_EXTRA,
              'codecs': {'achord_reporter': args.codec, 'achord_bridge': 'none',
                         'ros2': 'none', 'zenoh': 'none'},
              'started': time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime()),
              'bridge_share': share, 'burst_bytes': args.burst_bytes,
              'scenarios': []}
    t0 = time.monotonic()
    all_pass = True
    for sc in scenarios(args.quick, args.sustained_s):
        if sc.name not in wanted and sc.group not in wanted:
            continue
        if args.bridge_share is not None and not sc.time_sensitive:
            sc.bridge_share = args.bridge_share
        results = {}
        with netlab.NetLab() as lab:
            a, b = lab.add_host('spot1'), lab.add_host('base')
            link = lab.connect(a, b)
            link.set_rate(sc.rate_bit_s, burst_bytes=args.burst_bytes)
            if args.loss_hook == 'frame':
                link.set_frame_loss(sc.loss)
            else:
                link.set_loss(sc.loss)
            netlab.add_multicast_route(a, link.dev_a)
            netlab.add_multicast_route(b, link.dev_b)
            for system in systems:
                try:
                    results[system] = run_system(system, sc, link, args.codec)
                except Exception as error:  # noqa: B902 - one failed run must not end the rest
                    results[system] = {'error': repr(error)}
                time.sleep(1.0)
        print_scenario(sc, results)
        checks = targets(sc, results)
        all_pass &= all(t['pass'] for t in checks)
        report['scenarios'].append({'name': sc.name, 'description': sc.description,
                                    'rate_mbit_s': sc.rate_bit_s / 1e6, 'loss': sc.loss,
                                    'results': results, 'targets': checks})
        sys.stdout.flush()
    report['elapsed_s'] = round(time.monotonic() - t0, 1)
    report['machine']['load_average_end'] = [round(x, 2) for x in os.getloadavg()]
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report, indent=2) + '\n')
    print(f"\nall targets {'PASS' if all_pass else 'FAIL'}; {report['elapsed_s']} s; "
          f"load average at the end {report['machine']['load_average_end']}; JSON: {path}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
