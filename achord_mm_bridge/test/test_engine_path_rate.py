"""
A bridge fed by a Data Reporter's pacer over an idle path whose hosts are now and then busy.

The mission's robots: the reporter holds the backlog and paces to the rate the bridge
reports, so data seldom waits in the bridge; either host's process is sometimes busy for
tens of milliseconds (many nodes, a loaded machine) and its ACKs come late. Neither is a
queue on the path: with path_rate_control the backlog must drain about as fast as at the
budget.
"""

import heapq

from achord_data_reporter.pacing import LinkPacer
from achord_mm_bridge.engine_config import TimeSensitiveTopic
from achord_mm_bridge.latest_slot import Sample
from achord_mm_bridge.path_rate import PathRateConfig
from achord_mm_bridge.peer_link import topic_id_of
import pytest
from simnet import BottleneckNet, make_pair, SimNet

BUDGET = 60_000.0
POSE = {'pose': TimeSensitiveTopic(2000.0, 1024.0, topic_id_of('geometry_msgs/msg/PoseStamped'))}


class BusyHosts(SimNet):
    """No queue on the path; each host is busy now and then and reads what came in late."""

    def __init__(self, engines, *, busy_p: float, busy_s: tuple[float, float], **kwargs):
        super().__init__(engines, **kwargs)
        self.busy_until = {name: 0.0 for name in engines}
        self.busy_p = busy_p
        self.busy_s = busy_s
        self.next_slot = 0.0

    def step(self) -> None:
        """Every 10 ms each host may turn busy; arrivals wait for its end (in order)."""
        while self.now >= self.next_slot:
            for name in self.busy_until:
                if self.rng.random() < self.busy_p:
                    self.busy_until[name] = max(self.busy_until[name], self.next_slot
                                                + self.rng.uniform(*self.busy_s))
            self.next_slot += 0.01
        self.queue = [(max(t, self.busy_until[addr]) if t <= self.now + 0.01 else t, n,
                       addr, d) for t, n, addr, d in self.queue]
        heapq.heapify(self.queue)
        super().step()


def _drain(path_rate_control: bool, *, seed: int, backlog: int = 900_000,
           limit_s: float = 90.0) -> float:
    """Return how long the reporter's backlog of 6000-byte messages takes to arrive."""
    a, b = make_pair(rate=BUDGET, path_rate_control=path_rate_control, time_sensitive=POSE,
                     path_rate=PathRateConfig(target_delay_s=0.02))
    net = BusyHosts({'a': a, 'b': b}, busy_p=0.4, busy_s=(0.01, 0.04), delay_s=0.008,
                    seed=seed)
    net.max_step_s = 0.005
    pacer = LinkPacer(default_rate_bytes_per_s=BUDGET, window_s=1.0, min_window_bytes=65536,
                      now=0.0)
    left, number = backlog, 0
    next_report = next_feed = next_pose = 0.0
    while net.now < limit_s and sum(len(d.data) for d in b.delivered) < backlog:
        if net.now >= next_report:  # link_status at 1 Hz
            status, = a.stats(net.now)
            pacer.report(connected=status.connected, now=net.now,
                         rate_bytes_per_s=status.send_rate_bytes_per_s,
                         queued_bytes=status.queued_bytes)
            next_report += 1.0
        if net.now >= next_feed:  # the reporter's release every 50 ms
            while left > 0 and pacer.may_send(net.now):
                a.submit('b', 'telemetry', bytes(6000))
                pacer.sent(6000 + 96, net.now)
                left -= 6000
            next_feed += 0.05
        if net.now >= next_pose:  # pose at 5 Hz, time-sensitive
            number += 1
            a.submit_latest('b', Sample(source='a', destination='b', topic='pose',
                                        source_epoch=1, number=number, data=bytes(120),
                                        taken_at=net.now, lifespan_s=0.5))
            next_pose += 0.2
        net.step()
    return net.now


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_a_paced_backlog_drains_over_busy_hosts_about_as_fast_as_at_the_budget(seed):
    at_budget = _drain(False, seed=seed)
    estimated = _drain(True, seed=seed)
    print(f'seed {seed}: {at_budget:.1f} s at the budget, {estimated:.1f} s estimated')
    # Before the fix: 20.7, 32.5 and 32.4 s where the budget took 17.3 s (the rate was cut
    # on late ACKs and seldom grew back: the reporter's pacing keeps data from waiting).
    assert estimated < 1.25 * at_budget


def _steady(seed: int, duration_s: float = 15.0) -> tuple[object, list[float]]:
    """Run a stream at about half of a 250 kB/s path with 10 % loss (the steady benchmark)."""
    a, b = make_pair(rate=243_750.0)
    net = BottleneckNet({'a': a, 'b': b}, bottleneck='b', rate=250_000.0, loss=0.1,
                        seed=seed, delay_s=0.0005)
    net.max_step_s = 0.002
    assert net.run_until(lambda: a.links['b'].session_ok, limit_s=5)
    start = net.now
    # Key 2 KB at 40 Hz and mission-critical 8 KB at 4 Hz: each 8 KB message waits in the
    # bridge for a moment, the ACKs around it find nothing waiting.
    due = sorted([(start + i / 40, 2048) for i in range(int(duration_s * 40))]
                 + [(start + i / 4 + 0.001, 8192) for i in range(int(duration_s * 4))])
    sent_at: list[float] = []
    latency: list[float] = []
    next_stats = start + 1.0
    while len(latency) < len(due) and net.now < start + duration_s + 10:
        while len(sent_at) < len(due) and due[len(sent_at)][0] <= net.now:
            size = due[len(sent_at)][1]
            a.submit('b', 'telemetry', len(sent_at).to_bytes(4, 'big') + bytes(size - 4))
            sent_at.append(net.now)
        net.step()
        while len(latency) < len(b.delivered):  # (a deque)
            number = int.from_bytes(b.delivered[len(latency)].data[:4], 'big')
            latency.append(net.now - sent_at[number])
        if net.now >= next_stats:  # link_status at 1 Hz: the loss estimate
            a.stats(net.now)
            next_stats += 1.0
    return a.links['b'], latency


@pytest.mark.parametrize('seed', [1, 6])
def test_a_stream_at_half_the_path_is_never_cut(seed):
    # Nothing queues on this path (the sender stays under the port's rate): any cut is on
    # noise. Cut on delivery samples of a sender short of data, the code before cut it 13-21
    # times in 30 s (to 14-17 kB/s, a ninth of the stream), latency p50 20-37 ms against 11.
    link, latency = _steady(seed)
    assert len(latency) == 660
    assert link.path.decreases == 0, (link.path.overloads, link.path.slowdowns)
    assert link.link_bucket.rate == link.path.send_rate == 243_750.0
    assert sorted(latency)[len(latency) // 2] < 0.02


def test_a_slowdown_ended_by_a_resume_gives_the_bucket_its_rate_back():
    # The link fell silent for an RTO during a slowdown (paused), then the peer answered: the
    # restart ended the slowdown but the link's bucket kept the slowdown's quarter rate, and
    # with the estimate at the budget nothing moved it again (30 s at 2.4 kB/s in one run).
    a, b = make_pair(rate=243_750.0)
    net = SimNet({'a': a, 'b': b}, delay_s=0.001)
    assert net.run_until(lambda: a.links['b'].session_ok, limit_s=5)
    link = a.links['b']
    link.path.rate, link.path.startup = 243_750.0, False
    link.path._start_slowdown(net.now, 0.5)
    link.apply_rate()
    assert link.path.slowed and link.link_bucket.rate < 100_000
    for _ in range(20):
        a.submit('b', 't', bytes(4000))
    net.cut = True
    assert net.run_until(lambda: link.paused == 'silence', limit_s=0.9)
    assert link.path.slowed
    net.cut = False
    assert net.run_until(lambda: not link.paused, limit_s=1)
    assert not link.path.slowed
    assert link.link_bucket.rate == link.path.send_rate == 243_750.0
