"""The channel turns SNR into loss and rate; airtime spaces and loses datagrams as told."""

import random

from achord_sim.airtime import Airtime
from achord_sim.radio_channel import ChannelModel
import pytest


def test_channel_follows_the_design_boundaries():
    channel = ChannelModel()
    assert channel.snr_db(28.98) == pytest.approx(20.0, abs=0.01)
    assert channel.snr_db(96.46) == pytest.approx(0.0, abs=0.01)
    assert channel.loss(20.0) < 1e-4
    assert channel.loss(3.0) == pytest.approx(0.5)
    assert channel.loss(0.0) == 1.0 and channel.rate_bytes_per_s(-1.0) == 0.0
    assert channel.rate_bytes_per_s(30.0) == channel.max_rate_bytes_per_s
    assert 0 < channel.rate_bytes_per_s(1.0) < channel.rate_bytes_per_s(5.0)


def test_airtime_spaces_datagrams_at_the_link_rate_and_tail_drops():
    air = Airtime(random.Random(1), max_queue_s=0.25, latency_s=0.0)
    air.set_quality(loss=0.0, rate_bytes_per_s=1000.0)
    arrivals = [air.admit(0.0, 100) for _ in range(3)]
    assert arrivals == pytest.approx([0.1, 0.2, 0.3])
    assert air.admit(0.0, 100) is None  # would wait 0.3 s > 0.25 s
    assert air.counters.queue_drops == 1
    air.set_quality(loss=0.0, rate_bytes_per_s=0.0)
    assert air.admit(10.0, 100) is None and air.counters.link_down_drops == 1


def test_lost_frames_still_use_airtime():
    air = Airtime(random.Random(7), latency_s=0.0)
    air.set_quality(loss=1.0, rate_bytes_per_s=1000.0)
    assert air.admit(0.0, 100) is None
    air.set_quality(loss=0.0, rate_bytes_per_s=1000.0)
    assert air.admit(0.0, 100) == pytest.approx(0.2)
