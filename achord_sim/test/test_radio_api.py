import http.client
import json
import math
import socket
import time

from achord_comms_model.link_sources import RadioApiLinkSource, SourceState
from achord_sim.mesh_channel import build_snapshot
from achord_sim.radio_api import RadioApiServer
from achord_sim.radio_channel import ChannelModel
import pytest

CHANNEL = ChannelModel()
MEMBERS = {'base': (0.0, 0.0), 'r1/radio0': (60.0, 0.0), 'r1': (120.0, 0.0), 'far': (900.0, 0.0)}


def _snapshot():
    return build_snapshot(MEMBERS, channel=CHANNEL,
                          snr_db=lambda a, b: CHANNEL.snr_db(math.dist(a, b)))


@pytest.fixture
def server():
    snapshot = _snapshot()
    api = RadioApiServer(lambda: snapshot).start()
    try:
        yield api, snapshot
    finally:
        api.stop()


def _get(address, path):
    connection = http.client.HTTPConnection(*address, timeout=5.0)
    try:
        connection.request('GET', path)
        response = connection.getresponse()
        return response.status, json.loads(response.read())
    finally:
        connection.close()


def test_the_link_source_reads_what_the_channel_applies(server):
    api, snapshot = server
    for member in ('base', 'r1/radio0', 'r1'):
        source = RadioApiLinkSource(api.url(member), node_id=member, now=time.monotonic)
        report = source.poll()
        assert report.state is SourceState.OK, report.message
        neighbours = snapshot.neighbours(member)
        assert {s.neighbour_id for s in report.samples} == set(neighbours)
        for sample in report.samples:
            hop = snapshot.hop(member, sample.neighbour_id)
            assert (sample.snr_db, sample.loss) == (hop.snr_db, hop.loss)
    assert {s.neighbour_id for s in RadioApiLinkSource(
        api.url('r1/radio0'), node_id='r1/radio0', now=time.monotonic).poll().samples} == \
        {'base', 'r1'}
    isolated = RadioApiLinkSource(api.url('far'), node_id='far', now=time.monotonic).poll()
    assert isolated.state is SourceState.OK and isolated.samples == ()


def test_the_document_follows_the_schema(server):
    api, snapshot = server
    status, body = _get(api.address, '/r1%2Fradio0')
    assert status == 200 and body['node'] == 'r1/radio0'
    assert [n['id'] for n in body['neighbors']] == ['base', 'r1']
    hop = snapshot.hop('r1/radio0', 'base')
    assert body['neighbors'][0] == {'id': 'base', 'snr_db': hop.snr_db, 'loss': hop.loss,
                                    'age_s': 0.0}


@pytest.mark.parametrize('path,status', [('/nobody', 404), ('/', 400), ('/r1/', 400),
                                         ('/%ff', 400), ('*', 400), ('/base?x=1', 200)])
def test_bad_requests_get_json_errors_and_the_server_keeps_serving(server, path, status):
    api, _ = server
    got, body = _get(api.address, path)
    assert got == status
    assert ('error' in body) == (status != 200)
    assert _get(api.address, '/base')[0] == 200


def test_a_failing_or_missing_snapshot_is_503():
    def broken():
        raise RuntimeError('world not ready')
    for snapshot in (broken, lambda: None):
        api = RadioApiServer(snapshot).start()
        try:
            status, body = _get(api.address, '/base')
            assert status == 503 and 'error' in body
        finally:
            api.stop()


@pytest.mark.parametrize('method, body', [('POST', b'x' * 100), ('PUT', b'{'),
                                          ('DELETE', None), ('BREW', None)])
def test_other_methods_get_a_json_error_and_are_counted(server, method, body):
    api, _ = server
    connection = http.client.HTTPConnection(*api.address, timeout=5.0)
    try:
        connection.request(method, '/base', body=body)
        response = connection.getresponse()
        assert response.status == 501
        assert response.getheader('Content-Type') == 'application/json'
        assert 'expected GET /<member>' in json.loads(response.read())['error']
    finally:
        connection.close()
    assert api.counters['bad_requests'] == 1
    assert _get(api.address, '/base')[0] == 200


def test_a_client_that_goes_quiet_is_disconnected_and_counted():
    snapshot = _snapshot()
    api = RadioApiServer(lambda: snapshot, request_timeout_s=0.2).start()
    try:
        with socket.create_connection(api.address, timeout=30.0) as silent, \
                socket.create_connection(api.address, timeout=30.0) as half:
            half.sendall(b'GET /base HTTP/1.1\r\n')  # and never the rest
            assert silent.recv(1) == b''  # the server hung up (the deadline is the timeout)
            assert half.recv(1) == b''
        assert api.counters['timeouts'] == 2
        assert _get(api.address, '/base')[0] == 200
    finally:
        api.stop()
