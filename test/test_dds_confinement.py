"""
DDS stays inside the robot: the bring-up confines discovery to its host.

Two namespaces joined by a veth link, multicast routed over it. A publisher on the far host
(discovery range SUBNET) publishes the robot's shared topic. A control subscriber on the
robot's host, also SUBNET, receives it: plain DDS can cross this link. The robot's bring-up,
started with ROS_AUTOMATIC_DISCOVERY_RANGE unset as a deployment would, sets LOCALHOST before
rclpy.init: its data_reporter, subscribed to the same topic, takes nothing from the far
host (its /diagnostics count 0 local messages) while the control got every message.

This replaces the Fast DDS radio profile (config/fastdds_radio.xml), which put every writer,
the reporter<->bridge hops inside the robot included, behind one 250 kB/s flow controller:
nothing of DDS is meant to reach the radio, so no profile is shipped.
"""

from __future__ import annotations

from achord_common.testing import team_key
import netlab

COUNT = 40
NAME = '/spot1/data_reporter: data reporter'


def test_bring_up_keeps_dds_discovery_on_its_host(tmp_path):
    netlab.require_root()
    exe = netlab.require_executables(('achord_bringup', 'robot'))['robot']
    params = netlab.write_params(str(tmp_path / 'p.yaml'), {
        'robot_id': 'spot1', 'store_dir': '', 'status_period_s': 0.25,
        'key_file': team_key(tmp_path),
        'topic_names': ['data'], 'topics.data.type': 'std_msgs/msg/UInt8MultiArray',
        'topics.data.data_class': 'mission-critical', 'topics.data.destinations': ['base']})
    procs = []
    with netlab.NetLab() as lab:
        robot, far = lab.add_host('robot'), lab.add_host('far')
        link = lab.connect(robot, far)
        netlab.add_multicast_route(robot, link.dev_a)
        netlab.add_multicast_route(far, link.dev_b)
        domain = 73
        deployed = netlab.ros_env(domain)
        deployed.pop('ROS_AUTOMATIC_DISCOVERY_RANGE')  # what the bring-up decides
        try:
            bringup = netlab.NodeProcess(robot, [exe, '--nodes', 'data_reporter', '--ros-args',
                                                 '--params-file', params, '-r', '__ns:=/spot1'],
                                         deployed, str(tmp_path / 'robot.log')).start()
            procs.append(bringup)
            local = netlab.Probe(robot, {'name': 'local', 'namespace': '/spot1',
                                         'diagnostics': True}, netlab.ros_env(domain))
            procs.append(local)
            control = netlab.Probe(robot, {
                'name': 'control', 'namespace': '/spot1',
                'subscribe': [{'topic': 'data', 'qos': 'mission-critical'}]},
                netlab.ros_env(domain, across_hosts=True))
            procs.append(control)
            assert netlab.wait_until(lambda: local.diagnostics.get(NAME), 30), bringup.log()
            sender = netlab.Probe(far, {
                'name': 'far_sender', 'namespace': '/spot1',
                'publish': [{'topic': 'data', 'qos': 'mission-critical', 'count': COUNT,
                             'rate_hz': 20, 'size': 200, 'match_timeout_s': 20}]},
                netlab.ros_env(domain, across_hosts=True))
            procs.append(sender)
            assert netlab.wait_until(lambda: len(control.seqs('data')) == COUNT, 30), \
                (sender.matched, sender.other[-5:])
            netlab.wait_until(lambda: sender.done.get('data') is not None, 10)
            # What the reporter took, from reports made after every message was sent.
            assert local.await_reports(NAME), bringup.log()
            values = local.diagnostics[NAME]
            print(f"control across the link received {len(control.seqs('data'))}/{COUNT}; "
                  f"the bring-up's reporter took {values.get('local_messages', '0')}")
            assert int(values.get('local_messages', '0')) == 0
            assert sender.matched.get('data') == 1  # the control only, never the reporter
            assert 'warning' not in bringup.log().lower()
        finally:
            for proc in reversed(procs):
                if isinstance(proc, netlab.NodeProcess):
                    proc.stop()
                else:
                    proc.close()
