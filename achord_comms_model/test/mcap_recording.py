"""Write small MCAP recordings for the tests, as `ros2 bag record -s mcap` would."""

import pathlib
import re

from ament_index_python.packages import get_package_share_directory
from mcap_ros2.writer import Writer

_PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16',
               'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}


def _msg_text(datatype):
    package, _, name = datatype.split('/')
    return (pathlib.Path(get_package_share_directory(package)) / 'msg' / f'{name}.msg').read_text()


def msgdef(datatype):
    """Return the full ROS 2 message definition (with its dependencies) of a type."""
    seen, order, todo = set(), [], [datatype]
    while todo:
        current = todo.pop(0)
        if current in seen:
            continue
        seen.add(current)
        order.append(current)
        package = current.split('/')[0]
        for line in _msg_text(current).splitlines():
            tokens = line.split('#')[0].split()
            if len(tokens) < 2 or '=' in tokens[1]:
                continue  # a blank line, a comment or a constant
            field_type = re.sub(r'<=\d+$', '', re.sub(r'\[.*\]$', '', tokens[0]))
            if field_type in _PRIMITIVES:
                continue
            if '/' not in field_type:
                field_type = f'{package}/{field_type}'
            todo.append(field_type.replace('/', '/msg/', 1))
    parts = [_msg_text(datatype)]
    for dep in order[1:]:
        parts.append('=' * 80 + f"\nMSG: {dep.replace('/msg/', '/')}\n" + _msg_text(dep))
    return '\n'.join(parts)


def _stamp(t):
    return {'sec': int(t), 'nanosec': int(round((t - int(t)) * 1e9))}


def write_mcap(path, *, links, poses, fixed):
    """links: (t, robot, [(peer, snr_db)]); poses: (t, id, x, y); fixed: (id, x, y, tx, noise)."""
    with open(path, 'wb') as stream:
        writer = Writer(stream)
        link_schema = writer.register_msgdef('achord_msgs/msg/LinkStatus',
                                             msgdef('achord_msgs/msg/LinkStatus'))
        pose_schema = writer.register_msgdef('geometry_msgs/msg/PoseStamped',
                                             msgdef('geometry_msgs/msg/PoseStamped'))
        node_schema = writer.register_msgdef('achord_msgs/msg/MeshNodeState',
                                             msgdef('achord_msgs/msg/MeshNodeState'))
        for member, x, y, tx, noise in fixed:
            writer.write_message('/spot1/mesh/nodes', node_schema, {
                'header': {'stamp': _stamp(0.0), 'frame_id': 'map'}, 'id': member, 'kind': 1,
                'position': {'x': x, 'y': y, 'z': 0.0}, 'tx_power_dbm': tx,
                'noise_dbm': noise, 'removed': False}, log_time=0)
        for t, member, x, y in poses:
            writer.write_message(f'/{member}/pose', pose_schema, {
                'header': {'stamp': _stamp(t), 'frame_id': 'map'},
                'pose': {'position': {'x': x, 'y': y, 'z': 0.0},
                         'orientation': {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 1.0}}},
                log_time=int(t * 1e9))
        for t, robot, peers in links:
            writer.write_message(f'/{robot}/link_status', link_schema, {
                'header': {'stamp': _stamp(t), 'frame_id': ''}, 'robot': robot,
                'peers': [{'peer': peer, 'connected': True, 'rtt_s': 0.01, 'loss': 0.0,
                           'goodput_bytes_per_s': 0.0, 'queued_bytes': 0,
                           'send_rate_bytes_per_s': 0.0, 'tokens_bytes': 0.0, 'snr_db': snr,
                           'last_heard_age_s': 0.1} for peer, snr in peers]},
                log_time=int(t * 1e9))
        writer.finish()
