"""The comms_model node with real rclpy: positions in, bottleneck SNR, map and predictions out."""

from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
import json
import math
import threading

from achord_common import qos
from achord_common.param_spec import ParameterError
from achord_common.testing import fresh_context
from achord_comms_model.comms_model_node import CommsModelNode
from achord_comms_model.png import decode_png_size
from achord_msgs.msg import BottleneckSnr, BottleneckSnrArray, LinkStatus, MeshNodeState, PeerLink
from achord_msgs.srv import PredictSnr
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import OccupancyGrid
from node_harness import call, namespace, spin_until
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from achord_comms_model.comms_model_node import MAP_QOS  # noqa: I100


@pytest.fixture
def context():
    with fresh_context() as ctx:
        yield ctx


class Harness:
    """comms_model under test plus a probe that publishes positions and listens."""

    def __init__(self, ctx, name, params=()):
        self.namespace = namespace(name)
        args = ['--ros-args', '-r', f'__ns:={self.namespace}']
        for param in ('publish_period_s:=0.1', 'robot_id:=spot1', 'map.resolution_m:=2.0',
                      'map.margin_m:=60.0') + tuple(params):
            args += ['-p', param]
        self.node = CommsModelNode(context=ctx, cli_args=args)
        self.probe = Node('probe', namespace=self.namespace, context=ctx)
        self.bottlenecks = []
        self.maps = []
        self.diagnostics = []
        self.statuses = []
        self.probe.create_subscription(BottleneckSnrArray, 'comms/bottleneck_snr',
                                       self.bottlenecks.append, qos.STATUS)
        self.probe.create_subscription(OccupancyGrid, 'comms/connectivity_map',
                                       self.maps.append, MAP_QOS)
        self.probe.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag,
                                       qos.STATUS)
        self.nodes_pub = self.probe.create_publisher(MeshNodeState, 'mesh/nodes', qos.KEY)
        self.link_pub = self.probe.create_publisher(LinkStatus, 'link_status', qos.STATUS)
        self.predict = self.probe.create_client(PredictSnr, 'comms/predict_snr')
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)

    def _on_diag(self, msg):
        for status in msg.status:
            if status.name.startswith(self.namespace):
                self.diagnostics.append({kv.key: kv.value for kv in status.values})
                self.statuses.append(status)

    def place(self, node_id, kind, x, y=0.0, **extra):
        self.nodes_pub.publish(MeshNodeState(id=node_id, kind=kind,
                                             position=Point(x=float(x), y=float(y)),
                                             tx_power_dbm=math.nan, noise_dbm=math.nan,
                                             **extra))

    def robot_snr(self, robot='spot1'):
        if not self.bottlenecks:
            return None
        for entry in self.bottlenecks[-1].robots:
            if entry.node_id == robot:
                return entry
        return None

    def wait_for(self, predicate, deadline_s=15.0):
        return spin_until(self.executor, predicate, deadline_s)

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.probe.destroy_node()


def _snr_near(h, expected, tol=0.05):
    entry = h.robot_snr()
    return entry is not None and abs(entry.snr_db - expected) < tol


def test_robot_moving_away_loses_bottleneck_snr_and_regains_it_when_a_radio_is_added(context):
    h = Harness(context, 'away')
    try:
        seen = []
        # Predicted SNR with the defaults: 76 dB - 38.3 * log10(d).
        for x in (10.0, 30.0, 60.0, 90.0):
            expected = 76.0 - 38.3 * math.log10(x)
            assert h.wait_for(lambda x=x, e=expected: (h.place('spot1', 2, x), _snr_near(h, e))[1])
            seen.append(h.robot_snr().snr_db)
        assert seen == sorted(seen, reverse=True)
        assert seen[-1] < 2.0
        assert h.robot_snr().comms_class == BottleneckSnr.COMMS_WEAK
        assert list(h.robot_snr().route) == ['spot1', 'base']
        maps_before = len(h.maps)
        h.place('r1', 3, 45.0)
        expected = 76.0 - 38.3 * math.log10(45.0)
        assert h.wait_for(lambda: _snr_near(h, expected))
        entry = h.robot_snr()
        assert entry.snr_db > seen[-1] + 10.0
        assert list(entry.route) == ['spot1', 'r1', 'base']
        assert list(entry.link_measured) == [False, False]
        # The map was recomputed for the new radio, not on every tick.
        assert h.wait_for(lambda: len(h.maps) > maps_before)
        ticks = len(h.bottlenecks)
        assert h.wait_for(lambda: len(h.bottlenecks) >= ticks + 5)
        assert len(h.maps) == maps_before + 1
        grid = h.maps[-1]
        assert grid.info.resolution == pytest.approx(2.0)
        assert max(grid.data) <= 100 and min(grid.data) >= 0
        # The cell of the base is strong: SNR >= 40 dB full scale there.
        col = int((0.0 - grid.info.origin.position.x) / 2.0)
        row = int((0.0 - grid.info.origin.position.y) / 2.0)
        assert grid.data[row * grid.info.width + col] >= 50
    finally:
        h.close()


def test_a_removed_base_turns_the_latched_map_unknown(context):
    # The map is latched: when the base went, the last map (strong comms around it) stayed,
    # where the README promises -1 (nothing known) without a base.
    h = Harness(context, 'nobase')
    try:
        assert h.wait_for(lambda: bool(h.maps))
        known = h.maps[-1]
        assert min(known.data) >= 0
        h.place('base', 1, 0.0, removed=True)
        assert h.wait_for(lambda: len(h.maps) > 1)
        grid = h.maps[-1]
        assert set(grid.data) == {-1}
        assert (grid.info.width, grid.info.height) == (known.info.width, known.info.height)
        h.place('base', 1, 10.0)
        assert h.wait_for(lambda: len(h.maps) > 2 and min(h.maps[-1].data) >= 0)
    finally:
        h.close()


def test_diagnostics_warn_while_the_mesh_has_no_base(context):
    # Without a base every bottleneck SNR is unknown: 'ok' hid that from the operator.
    h = Harness(context, 'nobase_diag')
    try:
        assert h.wait_for(lambda: bool(h.statuses))
        assert h.statuses[-1].level == DiagnosticStatus.OK
        h.place('base', 1, 0.0, removed=True)
        assert h.wait_for(lambda: h.diagnostics[-1].get('bases') == '0')
        assert h.statuses[-1].level == DiagnosticStatus.WARN
        assert "no base 'base' in the mesh" in h.statuses[-1].message
        h.place('base', 1, 10.0)
        assert h.wait_for(lambda: h.diagnostics[-1].get('bases') == '1')
        assert h.statuses[-1].level == DiagnosticStatus.OK
    finally:
        h.close()


def test_predict_snr_answers_for_hypothetical_positions(context):
    h = Harness(context, 'predict')
    try:
        h.place('r1', 3, 45.0)
        assert h.wait_for(lambda: h.node.mesh.infrastructure_version >= 2)
        request = PredictSnr.Request(positions=[Point(x=90.0), Point(x=5.0)],
                                     tx_power_dbm=math.nan, noise_dbm=math.nan)
        response = call(h.executor, h.predict, request)
        assert response.success
        far, near = response.results
        assert list(far.route) == ['?', 'r1', 'base']
        assert far.snr_db == pytest.approx(76.0 - 38.3 * math.log10(45.0), abs=1e-6)
        assert near.comms_class == BottleneckSnr.COMMS_STRONG
        bad = call(h.executor, h.predict, PredictSnr.Request(
            positions=[Point(x=math.nan)], tx_power_dbm=math.nan, noise_dbm=math.nan))
        assert not bad.success and 'not finite' in bad.message
    finally:
        h.close()


def test_measured_link_status_overrides_the_prediction(context):
    h = Harness(context, 'measured')
    try:
        assert h.wait_for(lambda: (h.place('spot1', 2, 10.0), h.robot_snr() is not None)[1])
        peer = PeerLink(peer='base', connected=True, snr_db=3.5)
        assert h.wait_for(lambda: (h.link_pub.publish(LinkStatus(robot='spot1', peers=[peer])),
                                   _snr_near(h, 3.5, 1e-9))[1])
        assert list(h.robot_snr().link_measured) == [True]
    finally:
        h.close()


def test_bad_mesh_messages_are_counted_in_diagnostics(context):
    h = Harness(context, 'bad')
    try:
        h.place('x1', 3, math.nan)
        h.place('x2', 7, 1.0)
        h.place('', 3, 1.0)
        assert h.wait_for(lambda: h.diagnostics and
                          h.diagnostics[-1].get('mesh_node_rejected') == '3')
        assert 'x1' not in {n.id for n in h.node.mesh.nodes()}
    finally:
        h.close()


def test_wrong_parameters_name_the_parameter(context):
    with pytest.raises(ParameterError, match="'comms.weak_snr_db'"):
        CommsModelNode(context=context, cli_args=[
            '--ros-args', '-p', 'comms.weak_snr_db:=30.0'])
    with pytest.raises(ParameterError, match="'link_source.url'"):
        CommsModelNode(context=context, cli_args=[
            '--ros-args', '-p', 'link_source.kind:=radio_api'])
    with pytest.raises(ParameterError, match="'link_source.kind'"):
        CommsModelNode(context=context, cli_args=[
            '--ros-args', '-p', 'link_source.kind:=psychic'])


@pytest.mark.parametrize('args, name', [
    (['-p', 'pose_robots:=[spot1]', '-p', 'pose_topic:=bad topic/{id}'], "'pose_topic'"),
    (['-p', "pose_robots:=['sp ot']"], "'pose_robots' entry 'sp ot'"),
    (['-p', "pose_robots:=['']"], "'pose_robots'"),
    (['-p', 'pose_robots:=[spot1, spot1]'], "'pose_robots'"),
    (['-p', "link_source.neighbour_ids:=['aa=base', 'aa=r1']"], "'link_source.neighbour_ids'"),
    (['-p', 'map.frame_id:=""'], "'map.frame_id' must not be empty"),
    (['-p', "map.frame_id:=' '"], "'map.frame_id' must not be empty"),
])
def test_unusable_pose_topics_and_id_lists_stop_the_node_naming_the_parameter(
        context, args, name):
    # A pose topic that is no valid ROS name was a traceback (InvalidTopicNameException); an
    # empty or repeated robot id, one radio id mapped twice (the last silently won), or a map
    # in no frame (rviz cannot place it), ran.
    with pytest.raises(ParameterError, match=name):
        CommsModelNode(context=context, cli_args=['--ros-args', *args])


class _Radio:
    """A real HTTP server on 127.0.0.1 answering like spot1's mesh radio."""

    def __init__(self, document):
        body = json.dumps(document).encode()

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self):  # noqa: N802 - http.server's name
                self.send_response(200)
                self.send_header('Content-Length', str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args):
                pass

        self.server = ThreadingHTTPServer(('127.0.0.1', 0), Handler)
        threading.Thread(target=self.server.serve_forever, daemon=True).start()
        self.url = f'http://127.0.0.1:{self.server.server_address[1]}/neighbors'

    def close(self):
        if self.server is not None:
            self.server.shutdown()
            self.server.server_close()
            self.server = None


def test_radio_api_source_feeds_measured_snr_into_the_mesh(context):
    radio = _Radio({'node': 'spot1', 'neighbors': [
        {'id': 'aa:bb', 'snr_db': 7.25, 'noise_dbm': -93.0, 'loss': 0.1, 'age_s': 0.1}]})
    h = Harness(context, 'radio', params=(
        'link_source.kind:=radio_api', f'link_source.url:={radio.url}',
        'link_source.period_s:=0.1', 'link_source.neighbour_ids:=["aa:bb=base"]'))
    try:
        assert h.wait_for(lambda: (h.place('spot1', 2, 10.0), _snr_near(h, 7.25, 1e-9))[1])
        assert list(h.robot_snr().link_measured) == [True]
        radio.close()
        assert h.wait_for(lambda: h.diagnostics and
                          h.diagnostics[-1].get('link_source_state') == 'unreachable')
        assert int(h.diagnostics[-1]['source.polls_ok']) >= 1
        assert h.wait_for(lambda: int(h.diagnostics[-1].get('source.polls_unreachable', 0)) >= 1)
    finally:
        h.close()
        radio.close()


def test_poses_feed_the_mesh_and_the_map_is_written_as_png(context, tmp_path):
    png = tmp_path / 'map.png'
    h = Harness(context, 'pose', params=('pose_robots:=["spot7"]', f'map.png_path:={png}'))
    pose_pub = h.probe.create_publisher(PoseStamped, 'spot7/pose', qos.TIME_SENSITIVE)
    try:
        pose = PoseStamped()
        pose.pose.position.x = 20.0
        expected = 76.0 - 38.3 * math.log10(20.0)
        assert h.wait_for(lambda: (pose_pub.publish(pose), h.robot_snr('spot7') is not None)[1])
        assert h.robot_snr('spot7').snr_db == pytest.approx(expected)
        assert h.wait_for(lambda: png.exists() and png.stat().st_size > 0)
        assert h.wait_for(lambda: h.maps and decode_png_size(png.read_bytes()) == (
            h.maps[-1].info.width, h.maps[-1].info.height))
    finally:
        h.close()
