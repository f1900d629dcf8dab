"""
Where measured link SNRs come from: pluggable sources behind one `poll()` interface.

- `SimulatedLinkSource`: the model's prediction plus seeded Gaussian shadowing, for simulation
  and tests without radios.
- `RadioApiLinkSource`: polls a mesh radio's HTTP/JSON management interface (schema below).

A poll that fails, or a neighbour the radio has not heard for too long, is reported with its
state and counted; it never turns into a guessed value. Polling blocks on the network, so the
node runs sources in `link_poller.LinkPoller`'s thread, not in a callback.

Radio JSON schema (GET <url>), field names as served by the radio adapter:

    {"node": "r1",                       # the radio's own id (optional, checked if given)
     "neighbors": [                      # or "neighbours"
       {"id": "spot1",                   # neighbour id (mapped through neighbour_ids)
        "snr_db": 23.5,                  # or "signal_dbm" and "noise_dbm": snr = signal - noise
        "noise_dbm": -92.0,              # optional, dBm
        "loss": 0.02,                    # optional, frame loss 0..1
        "age_s": 0.4}]}                  # optional, seconds since the radio last heard it
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
import enum
import json
import math
from typing import Any, Callable, Mapping, Protocol
import urllib.error
import urllib.request

import numpy as np

from achord_comms_model.errors import LinkSourceError
from achord_comms_model.mesh import Mesh


class SourceState(enum.Enum):
    """Health of a link source, as shown in /diagnostics."""

    NEVER_POLLED = 'never_polled'
    OK = 'ok'
    # The last good poll is older than stale_after_s (the radio answers nothing usable).
    STALE = 'stale'
    UNREACHABLE = 'unreachable'
    MALFORMED = 'malformed'


@dataclass(frozen=True)
class LinkSample:
    """One measured link as the local radio sees it."""

    node_id: str
    neighbour_id: str
    snr_db: float
    # NaN when the radio does not report them.
    noise_dbm: float
    loss: float
    stamp_s: float


@dataclass(frozen=True)
class LinkReport:
    """What one poll produced."""

    source: str
    state: SourceState
    samples: tuple[LinkSample, ...]
    stamp_s: float
    message: str = ''

    def neighbours_of(self, node_id: str) -> set[str]:
        """Return the members the report says `node_id` hears (either end of a sample)."""
        return {s.neighbour_id if s.node_id == node_id else s.node_id for s in self.samples
                if node_id in (s.node_id, s.neighbour_id)}


class LinkSource(Protocol):
    """Anything that can be polled for link samples."""

    name: str
    counters: Counter[str]

    def poll(self) -> LinkReport:
        """Return the links measured now (or why there are none)."""


class SimulatedLinkSource:
    """
    Predicted SNR of every link from node_id, plus N(0, shadowing_std_db) per poll and link.

    Links below min_snr_db are not reported, like a radio that cannot decode a neighbour.
    """

    def __init__(self, mesh: Mesh, *, node_id: str, shadowing_std_db: float,
                 rng: np.random.Generator, now: Callable[[], float],
                 min_snr_db: float = -5.0) -> None:
        if not (math.isfinite(shadowing_std_db) and shadowing_std_db >= 0):
            raise LinkSourceError(
                f'shadowing_std_db = {shadowing_std_db} must be finite and >= 0')
        self.name = f'simulated:{node_id}'
        self.counters: Counter[str] = Counter()
        self._mesh = mesh
        self._node_id = node_id
        self._sigma = shadowing_std_db
        self._rng = rng
        self._now = now
        self._min_snr_db = min_snr_db

    def poll(self) -> LinkReport:
        """Return noisy predictions of every link of the local node."""
        stamp = self._now()
        if self._node_id not in {n.id for n in self._mesh.nodes()}:
            self.counters['polls_without_local_node'] += 1
            return LinkReport(self.name, SourceState.STALE, (), stamp,
                              f"local node '{self._node_id}' has no position yet")
        samples = []
        for node in self._mesh.nodes():
            if node.id == self._node_id:
                continue
            snr = self._mesh.predicted_link_snr(self._node_id, node.id)
            snr += float(self._rng.normal(0.0, self._sigma)) if self._sigma > 0 else 0.0
            if snr < self._min_snr_db:
                self.counters['links_below_sensitivity'] += 1
                continue
            samples.append(LinkSample(self._node_id, node.id, snr, node.noise_dbm, 0.0, stamp))
        self.counters['polls'] += 1
        return LinkReport(self.name, SourceState.OK, tuple(samples), stamp)


class RadioApiLinkSource:
    """Polls a mesh radio's HTTP/JSON management interface for per-neighbour link quality."""

    def __init__(self, url: str, *, node_id: str, now: Callable[[], float],
                 timeout_s: float = 1.0, stale_after_s: float = 5.0,
                 neighbour_ids: Mapping[str, str] | None = None) -> None:
        if not url.startswith(('http://', 'https://')):
            raise LinkSourceError(f"radio url '{url}' must start with http:// or https://")
        if not (timeout_s > 0 and stale_after_s > 0):
            raise LinkSourceError(
                f'timeout_s = {timeout_s} and stale_after_s = {stale_after_s} must be > 0')
        self.name = f'radio_api:{url}'
        self.counters: Counter[str] = Counter()
        self.url = url
        self._node_id = node_id
        self._now = now
        self._timeout_s = timeout_s
        self._stale_after_s = stale_after_s
        self._neighbour_ids = dict(neighbour_ids or {})
        self._last_ok_s: float | None = None
        # Management interfaces sit on the local network: never route them through a proxy.
        self._opener = urllib.request.build_opener(urllib.request.ProxyHandler({}))

    def poll(self) -> LinkReport:
        """GET the radio's neighbour table; failures come back as a state, never as values."""
        stamp = self._now()
        self.counters['polls'] += 1
        try:
            with self._opener.open(self.url, timeout=self._timeout_s) as response:
                body = response.read()
        except (urllib.error.URLError, OSError, ValueError) as error:
            self.counters['polls_unreachable'] += 1
            return self._failed(SourceState.UNREACHABLE, stamp, f'{self.url}: {error}')
        try:
            document = json.loads(body)
            samples = self._parse(document, stamp)
        except (ValueError, TypeError, KeyError) as error:
            self.counters['polls_malformed'] += 1
            return self._failed(SourceState.MALFORMED, stamp, f'{self.url}: {error}')
        self._last_ok_s = stamp
        self.counters['polls_ok'] += 1
        return LinkReport(self.name, SourceState.OK, tuple(samples), stamp)

    def _failed(self, state: SourceState, stamp: float, message: str) -> LinkReport:
        if self._last_ok_s is not None and stamp - self._last_ok_s > self._stale_after_s:
            message += f' (last good poll {stamp - self._last_ok_s:.1f} s ago)'
        return LinkReport(self.name, state, (), stamp, message)

    def seconds_since_ok(self) -> float:
        """Return the age of the last good poll, in s (inf if never)."""
        return math.inf if self._last_ok_s is None else self._now() - self._last_ok_s

    def _parse(self, document: Any, stamp: float) -> list[LinkSample]:
        if not isinstance(document, dict):
            raise TypeError(f'expected a JSON object, got {type(document).__name__}')
        reported_node = document.get('node')
        if reported_node is not None and reported_node != self._node_id and \
                self._neighbour_ids.get(str(reported_node)) != self._node_id:
            raise ValueError(f"radio says it is '{reported_node}', expected '{self._node_id}'")
        entries = document.get('neighbors', document.get('neighbours'))
        if not isinstance(entries, list):
            raise KeyError("no 'neighbors' list in the response")
        samples = []
        for entry in entries:
            sample = self._sample(entry, stamp)
            if sample is not None:
                samples.append(sample)
        return samples

    def _sample(self, entry: Any, stamp: float) -> LinkSample | None:
        """Return one neighbour's sample, or None (counted) if it is stale or unusable."""
        if not isinstance(entry, dict) or not isinstance(entry.get('id'), str):
            self.counters['neighbours_malformed'] += 1
            return None
        noise = _number(entry.get('noise_dbm'))
        snr = _number(entry.get('snr_db'))
        if math.isnan(snr):
            snr = _number(entry.get('signal_dbm')) - noise
        if not math.isfinite(snr):
            self.counters['neighbours_without_snr'] += 1
            return None
        age = _number(entry.get('age_s'))
        if math.isfinite(age) and age > self._stale_after_s:
            self.counters['neighbours_stale'] += 1
            return None
        loss = _number(entry.get('loss'))
        if not math.isnan(loss) and not 0.0 <= loss <= 1.0:
            self.counters['neighbours_malformed'] += 1
            return None
        neighbour = self._neighbour_ids.get(entry['id'], entry['id'])
        sample_stamp = stamp - age if math.isfinite(age) and age >= 0 else stamp
        return LinkSample(self._node_id, neighbour, snr, noise, loss, sample_stamp)


def _number(value: Any) -> float:
    """Return a JSON number as float; missing or non-numeric values become NaN."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return math.nan
    return float(value)
