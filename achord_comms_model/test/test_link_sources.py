"""Link sources: seeded simulation, and a radio's HTTP/JSON API served by a real local server."""

from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
import math
import pathlib
import threading

from achord_comms_model.errors import LinkSourceError
from achord_comms_model.link_poller import LinkPoller
from achord_comms_model.link_sources import (RadioApiLinkSource, SimulatedLinkSource,
                                             SourceState)
from achord_comms_model.mesh import Mesh
import numpy as np
import pytest

DATA = pathlib.Path(__file__).parent / 'data'


class RecordedRadio:
    """A real HTTP server on 127.0.0.1 that serves recorded radio responses by path."""

    def __init__(self):
        self.responses = {}
        radio = self

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self):  # noqa: N802 - http.server's name
                body = radio.responses.get(self.path)
                if body is None:
                    self.send_error(404)
                    return
                self.send_response(200)
                self.send_header('Content-Type', 'application/json')
                self.send_header('Content-Length', str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args):
                pass

        self.server = ThreadingHTTPServer(('127.0.0.1', 0), Handler)
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    def url(self, path):
        return f'http://127.0.0.1:{self.server.server_address[1]}{path}'

    def close(self):
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def radio():
    server = RecordedRadio()
    server.responses['/neighbors'] = (DATA / 'radio_neighbors_ok.json').read_bytes()
    server.responses['/truncated'] = (DATA / 'radio_neighbors_truncated.json').read_bytes()
    yield server
    server.close()


class Clock:
    def __init__(self):
        self.t = 1000.0

    def __call__(self):
        return self.t


def test_radio_api_reports_fresh_neighbours_and_counts_the_rest(radio):
    clock = Clock()
    source = RadioApiLinkSource(radio.url('/neighbors'), node_id='r1', now=clock,
                                stale_after_s=5.0,
                                neighbour_ids={'02:00:00:aa:00:07': 'spot1'})
    report = source.poll()
    assert report.state is SourceState.OK
    by_id = {s.neighbour_id: s for s in report.samples}
    assert set(by_id) == {'base', 'spot1'}
    assert by_id['base'].snr_db == 31.5 and by_id['base'].loss == 0.01
    assert by_id['base'].stamp_s == pytest.approx(999.8)
    # SNR from signal and noise when the radio gives no SNR.
    assert by_id['spot1'].snr_db == pytest.approx(21.0)
    assert source.counters['neighbours_stale'] == 1
    assert source.counters['neighbours_without_snr'] == 1
    assert source.counters['neighbours_malformed'] == 2
    assert source.seconds_since_ok() == 0.0


def test_truncated_json_is_malformed_not_guessed(radio):
    source = RadioApiLinkSource(radio.url('/truncated'), node_id='r1', now=Clock())
    report = source.poll()
    assert report.state is SourceState.MALFORMED and report.samples == ()
    assert source.counters['polls_malformed'] == 1


def test_http_error_and_closed_port_are_unreachable(radio):
    clock = Clock()
    source = RadioApiLinkSource(radio.url('/neighbors'), node_id='r1', now=clock,
                                stale_after_s=5.0)
    assert source.poll().state is SourceState.OK
    missing = RadioApiLinkSource(radio.url('/nope'), node_id='r1', now=clock)
    assert missing.poll().state is SourceState.UNREACHABLE
    port = radio.server.server_address[1]
    radio.close()
    clock.t += 30.0
    dead = source.poll()
    assert dead.state is SourceState.UNREACHABLE and dead.samples == ()
    assert 'last good poll 30.0 s ago' in dead.message
    assert source.seconds_since_ok() == 30.0
    assert str(port) in dead.message


def test_a_radio_claiming_another_identity_is_malformed(radio):
    source = RadioApiLinkSource(radio.url('/neighbors'), node_id='r9', now=Clock())
    report = source.poll()
    assert report.state is SourceState.MALFORMED
    assert "expected 'r9'" in report.message


def test_bad_configuration_raises():
    with pytest.raises(LinkSourceError, match='http'):
        RadioApiLinkSource('ftp://x', node_id='r1', now=Clock())
    with pytest.raises(LinkSourceError):
        SimulatedLinkSource(Mesh(now=Clock()), node_id='a', shadowing_std_db=-1.0,
                            rng=np.random.default_rng(0), now=Clock())


def _mesh():
    mesh = Mesh(now=Clock())
    mesh.set_node('base', 'base', (0, 0))
    mesh.set_node('r1', 'radio', (40, 0))
    mesh.set_node('far', 'radio', (2000, 0))
    return mesh


def test_simulated_source_is_prediction_plus_seeded_shadowing():
    seed = 1234
    print(f'seed={seed}')
    mesh = _mesh()
    reports = [SimulatedLinkSource(mesh, node_id='r1', shadowing_std_db=4.0,
                                   rng=np.random.default_rng(seed), now=Clock()).poll()
               for _ in range(2)]
    assert reports[0] == reports[1]
    samples = reports[0].samples
    assert [s.neighbour_id for s in samples] == ['base']
    predicted = mesh.predicted_link_snr('r1', 'base')
    assert samples[0].snr_db != predicted
    assert abs(samples[0].snr_db - predicted) < 20.0


def test_simulated_shadowing_has_the_configured_spread():
    mesh = _mesh()
    source = SimulatedLinkSource(mesh, node_id='r1', shadowing_std_db=4.0,
                                 rng=np.random.default_rng(99), now=Clock())
    values = np.array([source.poll().samples[0].snr_db for _ in range(2000)])
    assert values.std() == pytest.approx(4.0, rel=0.08)
    assert values.mean() == pytest.approx(mesh.predicted_link_snr('r1', 'base'), abs=0.4)
    assert source.counters['links_below_sensitivity'] == 2000


def test_simulated_source_without_a_local_position_is_stale_not_guessed():
    source = SimulatedLinkSource(_mesh(), node_id='spot9', shadowing_std_db=1.0,
                                 rng=np.random.default_rng(0), now=Clock())
    report = source.poll()
    assert report.state is SourceState.STALE and report.samples == ()


def test_poller_thread_delivers_reports_from_the_radio(radio):
    source = RadioApiLinkSource(radio.url('/neighbors'), node_id='r1', now=Clock())
    poller = LinkPoller(source, period_s=0.01)
    poller.start()
    try:
        report = None
        for _ in range(500):
            report = poller.take()
            if report is not None:
                break
            threading.Event().wait(0.01)
        assert report is not None and report.state is SourceState.OK
    finally:
        poller.stop()
    assert not math.isnan(report.samples[0].snr_db)


def test_a_report_names_the_neighbours_of_a_member_at_either_end_of_a_sample():
    from achord_comms_model.link_sources import LinkReport, LinkSample, SourceState
    samples = tuple(LinkSample(a, b, 20.0, math.nan, 0.0, 1.0) for a, b in
                    [('spot1', 'r1'), ('base', 'spot1'), ('r1', 'r2')])
    report = LinkReport('radio', SourceState.OK, samples, 1.0)
    assert report.neighbours_of('spot1') == {'r1', 'base'}
    assert report.neighbours_of('spot9') == set()
