"""The mission's deployment is generated from one template for any team size."""

import pathlib

from achord_sim import deployment
import pytest
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[2]
TEMPLATE = ROOT / 'config' / 'mission.yaml'


def _expand(count: int, tmp_path: pathlib.Path) -> dict:
    template = deployment.load_template(TEMPLATE)
    layout = deployment.Layout('base', deployment.robot_ids(count), 7400)
    return deployment.expand(template, layout, run_dir=tmp_path, key_file=tmp_path / 'k',
                             world_file=tmp_path / 'w.yaml', base_position=(1.0, 2.0))


def params(doc: dict, name: str) -> dict:
    return doc[name]['ros__parameters']


@pytest.mark.parametrize('count', [1, 4, 8])
def test_every_robot_gets_every_node_with_its_own_ports_and_store(count, tmp_path):
    doc = _expand(count, tmp_path)
    robots = deployment.robot_ids(count)
    ports = {params(doc, f'/{m}/mm_bridge')['bind_port'] for m in ('base',) + robots}
    assert len(ports) == count + 1
    stores = {params(doc, f'/{m}/data_reporter')['store_dir'] for m in ('base',) + robots}
    assert len(stores) == count + 1
    for robot in robots:
        for node in ('comms_model', 'irm_server', 'ncds_driver', 'return_to_comms',
                     'goal_arbiter', 'explorer', 'traffic_generator'):
            assert params(doc, f'/{robot}/{node}')['robot_id'] == robot


def test_peers_are_addressed_on_the_simulated_mesh_and_authenticated(tmp_path):
    doc = _expand(3, tmp_path)
    layout = deployment.Layout('base', deployment.robot_ids(3), 7400)
    spot2 = params(doc, '/spot2/mm_bridge')
    assert spot2['peer_ids'] == ['base', 'spot1', 'spot3']
    assert spot2['peers.base.port'] == layout.mesh_port('base')
    assert spot2['peers.spot3.port'] == layout.mesh_port('spot3')
    assert spot2['key_file'] == str(tmp_path / 'k')
    for member in ('base', 'spot1', 'spot2'):
        assert doc[f'/{member}/mm_bridge']['ros__parameters']['key_file'] == str(tmp_path / 'k')
        assert doc[f'/{member}/data_reporter']['ros__parameters']['key_file'] == str(
            tmp_path / 'k')
    mission = deployment.load_template(TEMPLATE)['mission']
    assert spot2['peers.base.rate_bytes_per_s'] == mission['budget_to_base_bytes_per_s']
    assert spot2['peers.spot1.rate_bytes_per_s'] == mission['budget_to_teammate_bytes_per_s']
    world = params(doc, '/world')
    assert world['mesh.spot2.bridge_port'] == spot2['bind_port']
    assert world['mesh.spot2.mesh_port'] == layout.mesh_port('spot2')
    assert params(doc, '/spot2/comms_model')['link_source.url'].endswith(
        f':{layout.radio_api_port}/spot2')


def test_irm_deltas_go_to_the_whole_team_and_mission_data_to_the_base(tmp_path):
    doc = _expand(3, tmp_path)
    spot1 = params(doc, '/spot1/data_reporter')
    assert spot1['topics.irm_delta.destinations'] == ['base', 'spot2', 'spot3']
    assert spot1['topics.irm_delta.remote_topic'] == 'irm/delta_in'
    assert spot1['topics.telemetry.destinations'] == ['base']
    base = params(doc, '/base/data_reporter')
    assert base['topic_names'] == ['artifacts', 'telemetry', 'irm_delta']
    assert base['topics.telemetry.destinations'] == []
    assert base['topics.telemetry.qos.depth'] >= 1000  # deep enough for a released burst
    assert base['topics.irm_delta.destinations'] == ['spot1', 'spot2', 'spot3']
    assert params(doc, '/spot1/return_to_comms')['backlog_destinations'] == ['base']


def test_the_monitor_expects_what_the_generators_send(tmp_path):
    doc = _expand(2, tmp_path)
    monitor = params(doc, '/base/mission_monitor')
    traffic = params(doc, '/spot1/traffic_generator')
    assert monitor['robots'] == ['spot1', 'spot2']
    assert monitor['telemetry_count'] == traffic['telemetry_count']
    assert monitor['artifact_count'] == traffic['artifact_count']


def test_the_generated_file_is_a_ros_parameter_file(tmp_path):
    text = deployment.dump(_expand(2, tmp_path))
    doc = yaml.safe_load(text)
    assert all(set(block) == {'ros__parameters'} for block in doc.values())


@pytest.mark.parametrize('count', [0, 9])
def test_team_size_out_of_range_is_refused(count):
    with pytest.raises(deployment.DeploymentError, match='out of range 1..8'):
        deployment.robot_ids(count)


def test_a_template_without_a_section_names_it(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('mission: {}\nrobot: {}\nbase: {}\n')
    with pytest.raises(deployment.DeploymentError, match="no 'world:'"):
        deployment.load_template(bad)
    bad.write_text('mission: [\n')
    with pytest.raises(deployment.DeploymentError, match='not valid YAML'):
        deployment.load_template(bad)


def test_a_shared_topic_with_an_unknown_destination_is_refused():
    with pytest.raises(deployment.DeploymentError, match="'base' or 'team'"):
        deployment.shared_topics({'shared_topics': {
            'x': {'type': 'std_msgs/msg/String', 'data_class': 'key', 'to': 'everyone'}}})


def test_ordered_mission_critical_reaches_the_base_reporter_and_key_cannot_ask(tmp_path):
    template = deployment.load_template(TEMPLATE)
    template['mission']['shared_topics']['artifacts']['ordered'] = True
    layout = deployment.Layout('base', deployment.robot_ids(2), 7400)
    doc = deployment.expand(template, layout, run_dir=tmp_path, key_file=tmp_path / 'k',
                            world_file=tmp_path / 'w.yaml', base_position=(0.0, 0.0))
    assert params(doc, '/base/data_reporter')['topics.artifacts.ordered'] is True
    assert 'topics.telemetry.ordered' not in params(doc, '/base/data_reporter')
    default = _expand(2, tmp_path)
    assert 'topics.artifacts.ordered' not in params(default, '/base/data_reporter')
    template['mission']['shared_topics']['telemetry']['ordered'] = True
    with pytest.raises(deployment.DeploymentError,
                       match=r"telemetry'.ordered is for mission-critical"):
        deployment.expand(template, layout, run_dir=tmp_path, key_file=tmp_path / 'k',
                          world_file=tmp_path / 'w.yaml', base_position=(0.0, 0.0))


def test_the_run_writes_its_raw_logs_into_the_run_directory(tmp_path):
    doc = _expand(2, tmp_path)
    assert params(doc, '/base/mission_monitor')['log_path'] == str(tmp_path / 'deliveries.jsonl')
    assert params(doc, '/base/mission_recorder')['mcap_path'] == str(tmp_path / 'mission.mcap')
    assert params(doc, '/world')['track_path'] == str(tmp_path / 'world_track.jsonl')
    assert params(doc, '/spot2/traffic_generator')['log_path'] == \
        str(tmp_path / 'traffic_spot2.json')


def test_the_robots_pose_crosses_to_the_base_through_the_bridges_alone(tmp_path):
    doc = _expand(2, tmp_path)
    spot1 = params(doc, '/spot1/mm_bridge')
    assert spot1['topics.pose.data_class'] == 'time-sensitive'
    assert spot1['topics.pose.destinations'] == ['base']
    assert spot1['topics.pose.type'] == 'geometry_msgs/msg/PoseStamped'
    base = params(doc, '/base/mm_bridge')
    assert base['topics.pose.destinations'] == [] and 'pose' in base['topic_names']
    assert 'pose' not in params(doc, '/spot1/data_reporter')['topic_names']
    assert 'pose' not in params(doc, '/base/mission_recorder')['received_topics']
    mission = deployment.load_template(TEMPLATE)['mission']
    shares = sum(float(t['rate_bytes_per_s']) for t in mission['shared_topics'].values())
    assert shares <= mission['budget_to_base_bytes_per_s']  # the bridge checks it at start


@pytest.mark.parametrize('change, match', [
    (lambda d: d['robot'].update(mm_bridge=[1, 2]), r"'robot.mm_bridge' must be a mapping"),
    (lambda d: d['base'].update(irm_server='x'), r"'base.irm_server' must be a mapping"),
    (lambda d: d['mission'].update(republish_depth=None),
     r"'mission.republish_depth' = None must be an integer"),
    (lambda d: d['mission'].update(budget_to_base_bytes_per_s='lots'),
     r"'mission.budget_to_base_bytes_per_s' = 'lots' must be a number"),
    (lambda d: d['mission'].update(start_stagger_s=[1]),
     r"'mission.start_stagger_s' = \[1\] must be a number"),
    (lambda d: d['mission'].update(robots='four'),
     r"'mission.robots' = 'four' must be an integer"),
    (lambda d: d['mission'].update(seed=True), r"'mission.seed' = True must be an integer"),
    (lambda d: d['mission'].update(timeout_s=float('nan')), r"'mission.timeout_s'"),
    (lambda d: d['mission'].update(robot=4), r"unknown key 'mission.robot'"),
    (lambda d: d['mission']['shared_topics']['artifacts'].update(type=None),
     r"artifacts'.type = None must be a full ROS type name"),
    (lambda d: d['mission']['shared_topics']['telemetry'].update(data_class='keyy'),
     r"telemetry'.data_class = 'keyy' must be one of key, mission-critical"),
])
def test_a_template_entry_of_the_wrong_kind_is_refused_naming_it(tmp_path, change, match):
    doc = yaml.safe_load(TEMPLATE.read_text())
    change(doc)
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump(doc))
    with pytest.raises(deployment.DeploymentError, match=match):
        template = deployment.load_template(bad)
        layout = deployment.Layout('base', deployment.robot_ids(2), 7400)
        deployment.expand(template, layout, run_dir=tmp_path, key_file=tmp_path / 'k',
                          world_file=tmp_path / 'w.yaml', base_position=(0.0, 0.0))


def test_an_empty_node_block_is_the_node_with_its_defaults(tmp_path):
    doc = yaml.safe_load(TEMPLATE.read_text())
    doc['robot']['traffic_generator'] = None
    path = tmp_path / 'empty.yaml'
    path.write_text(yaml.safe_dump(doc))
    template = deployment.load_template(path)
    assert template['robot']['traffic_generator'] == {}
    # What `mission --artifact-bytes` does to it: it failed on None.
    template['robot'].setdefault('traffic_generator', {})['artifact_bytes'] = 100
