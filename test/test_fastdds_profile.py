"""
The Fast DDS radio profile in config/ loads and rate-limits DDS writers.

A publisher process with the profile active sends 200 kB against a 250 kB/s budget to a
subscriber process; Fast DDS prints an error for a profile it cannot use, and a flow-limited
writer cannot deliver faster than its budget, so both the syntax and the effect are checked
on the real middleware. Only a lower bound on the time is asserted: a loaded machine can make
delivery slower, never faster than the budget.
"""

import os
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
PROFILE = ROOT / 'config' / 'fastdds_radio.xml'
COUNT, SIZE = 20, 10_000

CHILD = r'''
import sys, time
import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import UInt8MultiArray
from achord_data_reporter import qos
role, count, size = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
rclpy.init()
node = rclpy.create_node(f'flow_{role}', namespace='/fastdds_profile_test')
executor = SingleThreadedExecutor()
executor.add_node(node)
deadline = time.monotonic() + 60.0
if role == 'sub':
    got = []
    node.create_subscription(UInt8MultiArray, 'blob', lambda m: got.append(time.monotonic()),
                             qos.MISSION_CRITICAL)
    print('READY', flush=True)
    while len(got) < count and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    print(f'RECEIVED {len(got)} IN {got[-1] - got[0] if got else -1:.3f}', flush=True)
else:
    pub = node.create_publisher(UInt8MultiArray, 'blob', qos.MISSION_CRITICAL)
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    payload = UInt8MultiArray(data=bytes(size))
    for _ in range(count):
        pub.publish(payload)
    time.sleep(3.0)  # keep the writer alive while the flow controller drains
rclpy.shutdown()
'''


def _run(profile: pathlib.Path | None) -> tuple[int, float, str]:
    env = dict(os.environ)
    env.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)
    env['FASTDDS_BUILTIN_TRANSPORTS'] = 'UDPv4'  # shared memory would not be paced
    pub_env = dict(env)
    if profile is not None:
        pub_env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(profile)
        pub_env['RMW_FASTRTPS_PUBLICATION_MODE'] = 'ASYNCHRONOUS'  # the rmw forces sync else
    args = [str(COUNT), str(SIZE)]
    sub = subprocess.Popen([sys.executable, '-c', CHILD, 'sub'] + args, env=env,
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert sub.stdout.readline().strip() == 'READY'
        pub = subprocess.run([sys.executable, '-c', CHILD, 'pub'] + args, env=pub_env,
                             capture_output=True, text=True, timeout=90)
        out, _ = sub.communicate(timeout=90)
    finally:
        if sub.poll() is None:
            sub.kill()
    logs = pub.stdout + pub.stderr + out
    line = [ln for ln in out.splitlines() if ln.startswith('RECEIVED')]
    assert line, logs
    _, count, _, seconds = line[0].split()
    return int(count), float(seconds), pub.stdout + pub.stderr


def test_radio_profile_parses_and_paces_writers():
    count, seconds, pub_logs = _run(PROFILE)
    assert 'Error' not in pub_logs, pub_logs
    assert count == COUNT
    budget_s = (COUNT - 1) * SIZE / 250_000  # the first message leaves at once
    assert seconds >= 0.8 * budget_s, f'{COUNT} x {SIZE} B took {seconds:.3f} s: not paced'
