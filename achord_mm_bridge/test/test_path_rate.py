"""The path-rate estimate on simulated traces: queueing delay cuts it, random loss does not."""

import random

from achord_mm_bridge.path_rate import PathRate, PathRateConfig, WindowedMin
import pytest

BUDGET = 1e6
BASE_RTT = 0.01


def _run(path: PathRate, now: float, until: float, *, rtt, delivery, backlogged=True,
         step=0.002) -> float:
    # One ACK every `step`; rtt and delivery are functions of the current rate.
    while now < until:
        now = round(now + step, 9)
        path.on_ack(now, rtt_s=rtt(path.send_rate), delivery_rate=delivery(path.send_rate),
                    srtt_s=rtt(path.send_rate), backlogged=backlogged)
    return now


def _bottleneck(capacity: float, loss: float = 0.0):
    # A fluid queue: the round trip grows while we send above capacity (capped at 200 ms).
    state = {'queue_s': 0.0, 'last': None}

    def rtt(rate: float) -> float:
        return BASE_RTT + state['queue_s']

    def delivery(rate: float) -> float:
        state['queue_s'] = min(0.2, max(0.0, state['queue_s'] + 0.002 * (rate - capacity)
                                        / capacity))
        return min(rate, capacity) * (1 - loss)
    return rtt, delivery


def test_random_loss_without_a_queue_leaves_the_rate_at_the_budget():
    path = PathRate(budget_bytes_per_s=BUDGET, now=0.0)
    _run(path, 0.0, 10.0, rtt=lambda r: BASE_RTT, delivery=lambda r: 0.8 * r)
    assert path.send_rate == BUDGET
    assert path.decreases == 0
    assert path.slowdowns == 0  # a path that delivers what it is sent is never slowed


def test_start_up_grows_by_half_per_round_trip_until_a_queue_shows():
    # Not doubling: four robots healed at once, each doubling, sent four times a shared
    # port's rate into it before any sample showed the queue (bench_shared_channel.py).
    path = PathRate(budget_bytes_per_s=BUDGET, now=0.0)
    rates = [path.send_rate]
    now = 0.0
    while path.startup and now < 5.0:
        now = _run(path, now, now + 0.002, rtt=lambda r: BASE_RTT, delivery=lambda r: r)
        if path.send_rate != rates[-1]:
            rates.append(path.send_rate)
    assert rates[0] == BUDGET / 16 and rates[-1] == BUDGET
    assert all(b <= 1.5 * a + 1e-6 for a, b in zip(rates, rates[1:])), rates
    assert len(rates) >= 7  # 1/16 -> 1 at 1.5 x per step takes seven steps, not four


def test_a_small_budget_starts_at_the_initial_floor_not_a_sixteenth():
    # 61 kB/s (a robot's fair share) / 16 is one datagram every 0.3 s, and each start-up
    # step waits for an ACK: the fair-share drain took 1.17-1.21 x ideal; from 16 kB/s 1.05-1.10.
    assert PathRate(budget_bytes_per_s=61e3, now=0.0).send_rate == 16384
    assert PathRate(budget_bytes_per_s=8e3, now=0.0).send_rate == 8e3
    assert PathRate(budget_bytes_per_s=1e6, now=0.0).send_rate == 1e6 / 16


def test_a_queue_that_builds_brings_the_rate_to_the_bottleneck():
    capacity = 200e3  # the sender was not told
    rtt, delivery = _bottleneck(capacity, loss=0.15)
    path = PathRate(budget_bytes_per_s=BUDGET, now=0.0)
    rates = []
    now = 0.0
    for _ in range(100):
        now = _run(path, now, now + 0.1, rtt=rtt, delivery=delivery)
        rates.append(path.send_rate)
    mean = sum(rates[20:]) / len(rates[20:])
    assert 0.6 * capacity < mean < 1.3 * capacity, mean
    assert path.decreases > 0


def test_a_bottleneck_that_clears_gives_the_budget_back_within_the_ramp():
    rtt, delivery = _bottleneck(100e3)
    path = PathRate(budget_bytes_per_s=BUDGET, now=0.0)
    now = _run(path, 0.0, 5.0, rtt=rtt, delivery=delivery)
    assert path.send_rate < 0.3 * BUDGET
    now = _run(path, now, now + 0.5, rtt=lambda r: BASE_RTT, delivery=lambda r: r)
    now = _run(path, now, now + path.config.ramp_s, rtt=lambda r: BASE_RTT,
               delivery=lambda r: r)
    assert path.send_rate == BUDGET


def test_the_rate_grows_only_while_data_waits():
    path = PathRate(budget_bytes_per_s=BUDGET, now=0.0)
    start = path.send_rate
    _run(path, 0.0, 5.0, rtt=lambda r: BASE_RTT, delivery=lambda r: r / 10, backlogged=False)
    assert path.send_rate == start


def test_a_path_delivering_under_half_of_the_rate_is_overloaded_even_without_delay():
    # A queue full before the first sample: the minimum RTT already holds it.
    path = PathRate(budget_bytes_per_s=BUDGET, now=0.0)
    path.rate = BUDGET
    path.startup = False
    _run(path, 0.0, 0.55, rtt=lambda r: 0.2, delivery=lambda r: 100e3)
    assert path.overloads >= 1
    assert path.send_rate < 0.25 * BUDGET


def test_an_overload_cuts_the_rate_in_one_interval():
    # Several robots healed at once overfill a shared queue within a round trip: waiting
    # for a second interval to confirm let it overflow. A real overload stays cut.
    path = PathRate(budget_bytes_per_s=BUDGET, now=0.0)
    path.rate, path.startup = BUDGET, False
    now = _run(path, 0.0, 0.05, rtt=lambda r: BASE_RTT, delivery=lambda r: r)
    assert path.send_rate == BUDGET
    now = _run(path, now, now + path.config.min_interval_s + BASE_RTT + 0.041,
               rtt=lambda r: BASE_RTT, delivery=lambda r: 100e3)
    assert path.overloads == 1 and path.send_rate < 0.25 * BUDGET
    _run(path, now, now + 0.2, rtt=lambda r: BASE_RTT, delivery=lambda r: min(r, 100e3))
    assert path.undos == 0 and path.send_rate < 0.25 * BUDGET


def _at_budget() -> tuple[PathRate, float]:
    path = PathRate(budget_bytes_per_s=BUDGET, now=0.0)
    path.rate, path.startup = BUDGET, False
    return path, _run(path, 0.0, 0.05, rtt=lambda r: BASE_RTT, delivery=lambda r: r)


@pytest.mark.parametrize('case', ['app-limited samples', 'drained between',
                                  'sent under the rate'])
def test_a_sender_short_of_data_is_no_overload(case):
    # A stream at half the link (the steady benchmark): each 8 KB message waits a moment,
    # the ACKs around it find nothing waiting, and the delivery samples are the stream's
    # pace, a third of the rate: cut on them, it lost 20-30 times in 30 s what it needed.
    path, now = _at_budget()
    sent = 0.0
    for i in range(500):
        now += 0.002
        sent += 0.3 * BUDGET * 0.002 if case == 'sent under the rate' else BUDGET * 0.002
        path.on_ack(now, rtt_s=BASE_RTT, delivery_rate=0.3 * BUDGET, srtt_s=BASE_RTT,
                    backlogged=case != 'drained between' or i % 4 == 0,
                    app_limited=case == 'app-limited samples',
                    sent_bytes=sent if case == 'sent under the rate' else None)
    assert path.overloads == 0 and path.send_rate == BUDGET


def test_the_same_samples_from_a_sender_at_its_rate_are_an_overload():
    # The control of the test above: data waiting at every ACK, samples not app-limited,
    # the link sending at its rate.
    path, now = _at_budget()
    for _ in range(100):
        now += 0.002
        path.on_ack(now, rtt_s=BASE_RTT, delivery_rate=0.3 * BUDGET, srtt_s=BASE_RTT,
                    backlogged=True, app_limited=False, sent_bytes=now * BUDGET)
    assert path.overloads >= 1 and path.send_rate < 0.5 * BUDGET


def test_a_cut_on_one_interval_of_noise_is_undone_by_the_next_samples():
    # One interval's ACKs bunched on a slow link read as an overload; the next delivery
    # sample shows the path carried the old rate: the rate goes back at once.
    path = PathRate(budget_bytes_per_s=BUDGET, now=0.0)
    path.rate, path.startup = BUDGET, False
    now = _run(path, 0.0, 0.05, rtt=lambda r: BASE_RTT, delivery=lambda r: r)
    while path.overloads == 0 and now < 1.0:  # low samples until the cut, no further
        now += 0.002
        path.on_ack(now, rtt_s=BASE_RTT, delivery_rate=100e3, srtt_s=BASE_RTT,
                    backlogged=True)
    assert path.send_rate < 0.25 * BUDGET
    now += 0.002
    path.on_ack(now, rtt_s=BASE_RTT, delivery_rate=0.9 * BUDGET, srtt_s=BASE_RTT,
                backlogged=True)
    # (Two intervals under half of the rate also started a probe: it resumes at the budget.)
    assert path.undos == 1 and path.sustained_rate == BUDGET
    _run(path, now, now + 0.2, rtt=lambda r: BASE_RTT, delivery=lambda r: r)
    assert path.send_rate == BUDGET


def test_two_senders_sharing_a_bottleneck_converge_to_equal_shares():
    capacity = 300e3
    paths = [PathRate(budget_bytes_per_s=BUDGET, now=0.0) for _ in range(2)]
    paths[0].rate, paths[0].startup = 0.9 * BUDGET, False  # one starts far ahead
    queue = [0.0]
    now = 0.0
    shares = []
    while now < 30.0:
        now = round(now + 0.002, 9)
        total = sum(p.send_rate for p in paths)
        queue[0] = min(0.2, max(0.0, queue[0] + 0.002 * (total - capacity) / capacity))
        for p in paths:
            p.on_ack(now, rtt_s=BASE_RTT + queue[0],
                     delivery_rate=p.send_rate * min(1.0, capacity / total),
                     srtt_s=BASE_RTT + queue[0], backlogged=True)
        if now > 20:
            shares.append(paths[0].send_rate / total)
    mean = sum(shares) / len(shares)
    assert 0.4 < mean < 0.6, mean


def test_budget_caps_the_rate_and_a_new_budget_applies():
    path = PathRate(budget_bytes_per_s=BUDGET, now=0.0)
    _run(path, 0.0, 3.0, rtt=lambda r: BASE_RTT, delivery=lambda r: r)
    path.set_budget(50e3)
    assert path.send_rate == 50e3


def test_windowed_min_forgets_an_old_minimum():
    w = WindowedMin(10.0)
    w.add(0.01, 0.0)
    w.add(0.2, 5.0)
    assert w.value == 0.01
    w.add(0.2, 12.0)
    assert w.value == 0.01  # previous window still counts
    w.add(0.2, 22.0)
    assert w.value == 0.2


def test_bad_tuning_is_refused():
    with pytest.raises(ValueError):
        PathRateConfig(decrease=1.5)
    with pytest.raises(ValueError):
        PathRateConfig(slowdown_fraction=1.0)
    with pytest.raises(ValueError):
        PathRateConfig(startup_growth=1.0)
    with pytest.raises(ValueError):
        PathRateConfig(initial_min_bytes_per_s=-1.0)
    with pytest.raises(ValueError):
        PathRateConfig(undo_samples=-1)
    with pytest.raises(ValueError):
        PathRate(budget_bytes_per_s=0.0, now=0.0)


def _share_a_bottleneck(paths, starts, *, capacity, until, loss=0.0, queue_cap_s=0.2,
                        step=0.002):
    # A fluid FIFO all paths share: it grows while they send above capacity, drops what
    # does not fit (capped at queue_cap_s) and, like the radio, loses `loss` at random.
    # Returns each path's send rates sampled every step once all have started.
    queue = 0.0
    now = 0.0
    trace = [[] for _ in paths]
    while now < until:
        now = round(now + step, 9)
        live = [p for p, s in zip(paths, starts) if now >= s]
        total = sum(p.send_rate for p in live)
        queue = min(queue_cap_s, max(0.0, queue + step * (total - capacity) / capacity))
        for p in live:
            p.on_ack(now, rtt_s=BASE_RTT + queue,
                     delivery_rate=p.send_rate * min(1.0, capacity / total) * (1 - loss),
                     srtt_s=BASE_RTT + queue, backlogged=True)
        if now >= max(starts):
            for seen, p in zip(trace, paths):
                seen.append(p.send_rate)
    return trace


def _jain(values):
    return sum(values) ** 2 / (len(values) * sum(v * v for v in values))


def _latecomer_runs(config=PathRateConfig()):
    # The first sender fills the queue alone; the others' first round trips already hold
    # it, so their minimum round trip is inflated by the whole queue (a latecomer). Nine
    # arrival times: this fluid model is deterministic and its senders synchronised, so one
    # timing decides by a hair (a sender at 1.5 or 2 x per round trip in start-up each miss
    # in one or two of the nine).
    capacity = 250e3
    runs = []
    for second, third in [(a, b) for a in (0.8, 1.0, 1.1) for b in (1.2, 1.35, 1.5)]:
        paths = [PathRate(budget_bytes_per_s=8 * capacity, now=0.0, config=config)
                 for _ in range(3)]
        trace = _share_a_bottleneck(paths, [0.0, second, third], capacity=capacity,
                                    until=30.0, loss=0.1)
        means = [sum(t[-5000:]) / 5000 for t in trace]  # the last 10 s
        runs.append((paths, means))
    return capacity, runs


def test_latecomers_that_start_behind_a_full_queue_still_get_an_equal_share():
    capacity, runs = _latecomer_runs()
    jains = sorted(_jain(means) for _, means in runs)
    found = sum(max(p.min_rtt.value for p in paths) < BASE_RTT + 0.005 for paths, _ in runs)
    print(f'latecomers: Jain {[round(j, 3) for j in jains]}, all found the empty path in '
          f'{found} of {len(runs)}')
    assert all(p.slowdowns > 0 for paths, _ in runs for p in paths)
    assert found >= 6, found
    assert jains[len(jains) // 2] >= 0.95 and jains[0] >= 0.85, jains
    assert all(0.7 * capacity < sum(means) < 1.5 * capacity for _, means in runs)


def test_without_slowdowns_latecomers_never_find_the_empty_path():
    # What the slowdowns are for: the same runs without them (one after 10^6 slowdowns'
    # length) leave the latecomers' minimum inflated and the shares uneven.
    capacity, runs = _latecomer_runs(PathRateConfig(slowdown_spacing=1e6,
                                                    probe_spacing_max_s=1e6))
    jains = sorted(_jain(means) for _, means in runs)
    found = sum(max(p.min_rtt.value for p in paths) < BASE_RTT + 0.005 for paths, _ in runs)
    print(f'no slowdowns: Jain {[round(j, 3) for j in jains]}, found {found} of {len(runs)}')
    assert found < 6 or jains[len(jains) // 2] < 0.95


def test_three_senders_that_start_together_share_equally():
    capacity = 250e3
    paths = [PathRate(budget_bytes_per_s=8 * capacity, now=0.0) for _ in range(3)]
    trace = _share_a_bottleneck(paths, [0.0, 0.0, 0.0], capacity=capacity, until=10.0,
                                loss=0.1)
    means = [sum(t[-2500:]) / 2500 for t in trace]
    assert _jain(means) >= 0.95, means
    assert 0.7 * capacity < sum(means) < 1.5 * capacity, means


def _busy_host_trace(path: PathRate, *, seed: int, until: float, busy_p: float = 0.5,
                     feeder: float | None = None) -> list[float]:
    # An idle path of 20 ms; one ACK per 1228-byte datagram at the rate (a slow link's
    # interval holds one ACK). Half the ACKs come late by 20-50 ms: either host was busy
    # (a process of many nodes on a loaded machine), which no rate of ours changes.
    # `feeder`: data never waits, a feeder hands that share of the rate (it paces to it);
    # None: data always waits. Returns the rate after every ACK past a third of the time.
    rng = random.Random(seed)
    now, sent, rates = 0.0, 0.0, []
    while now < until:
        gap = 1228 / path.send_rate
        now += gap
        sent += 1228 if feeder is None else feeder * path.send_rate * gap
        late = rng.uniform(0.02, 0.05) if rng.random() < busy_p else 0.0
        path.on_ack(now, rtt_s=0.02 + late, delivery_rate=path.send_rate, srtt_s=0.04,
                    backlogged=feeder is None, sent_bytes=sent)
        if now > until / 3:
            rates.append(path.send_rate)
    return rates


@pytest.mark.parametrize('seed', [1, 2, 3, 4, 5])
def test_a_busy_host_is_not_a_queue(seed):
    # The current delay is the smallest of the last few round trips (one late ACK is not a
    # queue): before that, a slow link decided on single samples and lost 10-30 % of the
    # budget on an idle path.
    path = PathRate(budget_bytes_per_s=60e3, now=0.0, config=PathRateConfig(target_delay_s=0.02))
    rates = _busy_host_trace(path, seed=seed, until=30.0)
    assert sum(rates) / len(rates) > 0.95 * 60e3


def test_a_feeder_that_paces_to_the_rate_lets_it_grow():
    # The Data Reporter paces to the rate the bridge reports (less overheads): data never
    # waits in the bridge, yet the link is what limits it. A link using half of its rate or
    # more may grow (TCP's congestion-window validation); one used less may not.
    cfg = PathRateConfig(target_delay_s=0.02)
    paced = PathRate(budget_bytes_per_s=60e3, now=0.0, config=cfg)
    rates = _busy_host_trace(paced, seed=1, until=30.0, feeder=0.75)
    assert sum(rates) / len(rates) > 0.9 * 60e3
    idle = PathRate(budget_bytes_per_s=60e3, now=0.0, config=cfg)
    start = idle.send_rate
    _busy_host_trace(idle, seed=1, until=30.0, feeder=0.2)
    assert idle.send_rate <= start
    assert idle.increases == 0


def test_a_slowdown_is_not_what_a_feeder_should_pace_to():
    # The slowdown holds the link at a quarter for two round trips; what a feeder paces to
    # (sustained_rate) stays the rate it resumes at.
    rtt, delivery = _bottleneck(100e3)
    path = PathRate(budget_bytes_per_s=BUDGET, now=0.0)
    now, seen = 0.0, []
    while now < 10.0:
        now = _run(path, now, now + 0.002, rtt=rtt, delivery=delivery)
        if path.slowed:
            seen.append((path.send_rate, path.sustained_rate))
    assert path.slowdowns > 0 and seen
    assert all(sustained > rate for rate, sustained in seen)
    assert all(sustained <= BUDGET for _, sustained in seen)


def test_heavy_random_loss_is_not_an_overload():
    # At 4 dB a hop loses 40-50 %: the path delivers under half of what is sent with no
    # queue at all. Against what survives the measured loss, it delivers all of it.
    path = PathRate(budget_bytes_per_s=BUDGET, now=0.0)
    _run(path, 0.0, 10.0, rtt=lambda r: BASE_RTT, delivery=lambda r: 0.45 * r)
    assert path.overloads > 0  # told nothing of the loss, it reads as an overload
    path = PathRate(budget_bytes_per_s=BUDGET, now=0.0)
    now, rates = 0.0, []
    while now < 60.0:
        now = round(now + 0.002, 9)
        path.on_ack(now, rtt_s=BASE_RTT, delivery_rate=0.45 * path.send_rate, srtt_s=BASE_RTT,
                    backlogged=True, loss=0.55)
        rates.append(path.send_rate)
    assert path.overloads == 0
    assert path.sustained_rate == BUDGET
    # So much short of the rate, it might be a queue the delay does not show (a minimum taken
    # behind it): the path is probed, ever more rarely as the probes find nothing (delivering
    # under half, the first few come sooner: after 1, 2, 4, 8 times a slowdown's length).
    assert 0 < path.slowdowns <= 14
    assert sum(rates[5000:]) / len(rates[5000:]) > 0.98 * BUDGET


def _share_a_tail_drop_queue(paths, *, starts, capacity, until, cross, seed, loss=0.1,
                             queue_cap_s=0.33, step=0.002, status_s=0.5):
    # A FIFO of `capacity` holding queue_cap_s of it that drops what does not fit (tbf), with
    # `cross(now)` bytes/s of traffic that does not slow down (a robot at its budget with
    # path_rate_control off) and random loss after it. Each path is told the loss it suffered,
    # smoothed as link_status smooths it; its delivery-rate samples come from ACKs that
    # arrive in bursts (an interval's largest reads up to a fifth above what it delivered).
    rng = random.Random(seed)
    queue, now = 0.0, 0.0
    reported = [0.0] * len(paths)
    sent = [0.0] * len(paths)
    got = [0.0] * len(paths)
    next_status = status_s
    trace = [[] for _ in paths]
    while now < until:
        now = round(now + step, 9)
        live = [i for i, s in enumerate(starts) if now >= s]
        total = sum(paths[i].send_rate for i in live) + cross(now)
        room = (queue_cap_s - queue) * capacity + capacity * step
        kept = min(1.0, room / (total * step))
        queue = max(0.0, queue + (min(total * step, room) - capacity * step) / capacity)
        for i in live:
            p = paths[i]
            sent[i] += p.send_rate * step
            got[i] += p.send_rate * kept * (1 - loss) * step
            delivery = p.send_rate * min(1.0, capacity / total) * (1 - loss)
            p.on_ack(now, rtt_s=BASE_RTT + queue,
                     delivery_rate=delivery * (1 + 0.3 * (rng.random() - 0.3)),
                     srtt_s=BASE_RTT + queue, backlogged=True, loss=reported[i])
        if now >= next_status:
            next_status += status_s
            for i in live:
                if sent[i] > 0:
                    reported[i] = 0.7 * reported[i] + 0.3 * (1 - got[i] / sent[i])
                sent[i] = got[i] = 0.0
        for seen, p in zip(trace, paths):
            seen.append(p.send_rate)
    return trace


@pytest.mark.parametrize('seed', [1, 2])
def test_a_minimum_round_trip_taken_behind_a_full_queue_does_not_hide_it(seed):
    # Traffic that never slows down keeps the tail-dropping queue full from 1 s to 4 s; the
    # third robot starts behind it at 2 s, so every round trip it ever measured holds the
    # whole queue. When that traffic stops the queue it keeps full itself hides from it: its
    # queueing delay reads zero and its loss, all tail drop, discounts the overload rule. Its
    # slowdowns are sized to what the path delivered, so the queue drains and it learns the
    # empty path's round trip (before: the estimate stayed at the budget, 24 x its share, and
    # once their own minimum aged out the other two joined it).
    capacity = 250e3
    paths = [PathRate(budget_bytes_per_s=8 * capacity, now=0.0,
                      config=PathRateConfig(target_delay_s=0.02)) for _ in range(3)]
    trace = _share_a_tail_drop_queue(paths, starts=[0.0, 0.0, 2.0], capacity=capacity,
                                     until=30.0, seed=seed,
                                     cross=lambda now: 2 * capacity if 1.0 <= now < 4.0 else 0.0)
    means = [sum(t[-5000:]) / 5000 for t in trace]  # the last 10 s
    print(f'behind a full queue: Jain {_jain(means):.3f}, mean rates {[round(m) for m in means]}, '
          f'min RTT {[round(p.min_rtt.value, 3) for p in paths]}, '
          f'slowdowns {[p.slowdowns for p in paths]}')
    assert max(p.min_rtt.value for p in paths) < BASE_RTT + 0.005  # all found the empty path
    assert _jain(means) >= 0.95, means
    assert 0.7 * capacity < sum(means) < 1.5 * capacity, means


def test_a_latecomer_probed_in_vain_behind_other_traffic_is_probed_again_soon():
    # The third robot's first probe comes while traffic that never slows down keeps the
    # queue full (1-4 s): it finds nothing. At LEDBAT++'s spacing (nine slowdowns' length)
    # the next came at 10 s, and in between that robot sent at its budget, 24 x its share,
    # into the queue it kept full itself (the star lab's robot held 10 x for a whole drain).
    # Delivering under half of its rate, it is probed after twice the slowdown's length.
    capacity = 250e3
    paths = [PathRate(budget_bytes_per_s=8 * capacity, now=0.0,
                      config=PathRateConfig(target_delay_s=0.02)) for _ in range(3)]
    trace = _share_a_tail_drop_queue(paths, starts=[0.0, 0.0, 2.0], capacity=capacity,
                                     until=8.0, seed=1,
                                     cross=lambda now: 2 * capacity if 1.0 <= now < 4.0 else 0.0)
    assert paths[2].min_rtt.value < BASE_RTT + 0.005  # found the empty path before 8 s
    after = sorted(trace[2][2000:4000])  # 4-8 s, once the other traffic stopped
    assert after[len(after) // 2] < 3 * capacity / 3, after[len(after) // 2]


def test_a_slow_links_noisy_delivery_samples_are_not_an_overload():
    # A link at its budget of 61 kB/s, below its share: about one ACK per interval, and one
    # ACK's delivery sample swings from a third to three times the rate (the shared-channel
    # bench's fair-share robots). Low ones in a row read as an overload that cut the link
    # (a robot drained 1.3 x slower than the others); the last four samples' largest do not.
    means = []
    for seed in range(1, 11):
        rng = random.Random(seed)
        path = PathRate(budget_bytes_per_s=61e3, now=0.0,
                        config=PathRateConfig(target_delay_s=0.02))
        now, rates = 0.0, []
        while now < 30.0:
            now += 1228 / path.send_rate
            low = rng.random() < 0.25
            sample = path.send_rate * (rng.uniform(0.3, 0.4) if low else rng.uniform(0.9, 3.6))
            path.on_ack(now, rtt_s=0.006 + rng.uniform(0.0, 0.003), delivery_rate=sample,
                        srtt_s=0.007, backlogged=True, loss=0.03)
            if now > 5.0:
                rates.append(path.send_rate)
        means.append(sum(rates) / len(rates) / 61e3)
    print(f'noisy delivery samples: mean rate / budget {[round(m, 3) for m in means]}')
    # Before: 0.81-1.0, 0.925 on average.
    assert min(means) > 0.95 and sum(means) / len(means) > 0.98, means
