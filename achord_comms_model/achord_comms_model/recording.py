"""
Recorded link measurements and poses, read from CSV or MCAP and paired into fit samples.

A recording holds what the robots measured (the SNR of each link their radio reports) and
where every mesh member was. The path-loss fit needs one (distance, SNR) pair per measurement:
`pair()` looks up both ends' positions at the measurement's time.

CSV: two files.

    links.csv   stamp_s,node_id,neighbour_id,snr_db[,tx_power_dbm,noise_dbm]
    poses.csv   stamp_s,id,x_m,y_m[,z_m]

`snr_db` is what node_id's radio measured from neighbour_id; the optional columns are the
neighbour's transmit power and node_id's noise floor when they differ from the defaults. A
pose row with an empty `stamp_s` is a fixed position (the base, a dropped radio), valid at
every time.

MCAP (with the `mcap` and `mcap-ros2-support` packages): `achord_msgs/msg/LinkStatus` (one
measurement per peer with a finite `snr_db`), `geometry_msgs/msg/PoseStamped` on the pose
topics (`{id}/pose`, the comms model's default) and `achord_msgs/msg/MeshNodeState` (fixed
positions, with each member's transmit power and noise floor). The messages are decoded from
the schemas in the file, so no generated message type is imported.

Pure: no rclpy. Rows that cannot be used are counted by reason, never silently dropped.
"""

from __future__ import annotations

import bisect
from collections import Counter
import csv
from dataclasses import dataclass, field
import math
import pathlib
import re
from typing import Any, Iterable, Iterator

import numpy as np

from achord_comms_model.errors import CommsModelError

__all__ = ['LinkMeasurement', 'PairedSamples', 'PoseSample', 'Recording', 'RecordingError',
           'pair', 'read_csv', 'read_mcap', 'read_recording']

LINK_COLUMNS = ('stamp_s', 'node_id', 'neighbour_id', 'snr_db')
POSE_COLUMNS = ('stamp_s', 'id', 'x_m', 'y_m')
DEFAULT_POSE_TOPIC = '{id}/pose'
DEFAULT_MAX_POSE_GAP_S = 1.0


class RecordingError(CommsModelError):
    """A recording cannot be read: missing file, wrong columns, not an MCAP file."""


@dataclass(frozen=True)
class LinkMeasurement:
    """The SNR node_id's radio measured from neighbour_id at stamp_s."""

    stamp_s: float
    node_id: str
    neighbour_id: str
    snr_db: float
    # NaN: not recorded (the member's MeshNodeState value or the default applies).
    tx_power_dbm: float = math.nan
    noise_dbm: float = math.nan


@dataclass(frozen=True)
class PoseSample:
    """Where a mesh member was; stamp_s None: a fixed position, valid at every time."""

    stamp_s: float | None
    member_id: str
    x_m: float
    y_m: float
    z_m: float = 0.0


@dataclass
class Recording:
    """What a recording holds, plus the rows it could not use (reason -> count)."""

    links: list[LinkMeasurement] = field(default_factory=list)
    poses: list[PoseSample] = field(default_factory=list)
    # Per member: (tx_power_dbm, noise_dbm) from MeshNodeState, NaN where unknown.
    radio: dict[str, tuple[float, float]] = field(default_factory=dict)
    rejected: Counter[str] = field(default_factory=Counter)


@dataclass(frozen=True)
class PairedSamples:
    """One entry per usable measurement: the link's length and what was measured on it."""

    distance_m: np.ndarray
    snr_db: np.ndarray
    tx_power_dbm: np.ndarray
    noise_dbm: np.ndarray
    # Measurements that found no position for one end (reason -> count).
    unpaired: Counter[str]

    @property
    def path_loss_db(self) -> np.ndarray:
        """Return the path loss of each sample: Tx - noise - SNR, in dB."""
        return self.tx_power_dbm - self.noise_dbm - self.snr_db


# ------------------------------------------------------------------------------- CSV
def _float(text: str | None) -> float:
    return float(text) if text not in (None, '') else math.nan


def _rows(path: pathlib.Path, required: tuple[str, ...]) -> Iterator[tuple[int, dict]]:
    try:
        stream = path.open(newline='', encoding='utf-8')
    except OSError as error:
        raise RecordingError(f'cannot read {path}: {error.strerror}') from None
    with stream:
        try:
            reader = csv.DictReader(row for row in stream if not row.lstrip().startswith('#'))
            columns = [c.strip() for c in reader.fieldnames or []]
            reader.fieldnames = columns
            missing = [c for c in required if c not in columns]
            if missing:
                raise RecordingError(
                    f"{path}: missing column(s) {', '.join(missing)}: expected a header "
                    f"{','.join(required)} (found {','.join(columns) or 'no header'})")
            for number, row in enumerate(reader, start=2):
                yield number, row
        except (UnicodeDecodeError, csv.Error) as error:
            raise RecordingError(f'{path}: not a readable CSV file ({error})') from None


def read_csv(links: str | pathlib.Path, poses: str | pathlib.Path) -> Recording:
    """Read a links CSV and a poses CSV (formats in the module docstring)."""
    recording = Recording()
    for _, row in _rows(pathlib.Path(links), LINK_COLUMNS):
        try:
            sample = LinkMeasurement(float(row['stamp_s']), row['node_id'].strip(),
                                     row['neighbour_id'].strip(), float(row['snr_db']),
                                     _float(row.get('tx_power_dbm')), _float(row.get('noise_dbm')))
        except (TypeError, ValueError):
            recording.rejected['malformed_link_rows'] += 1
            continue
        if not (sample.node_id and sample.neighbour_id and math.isfinite(sample.stamp_s)
                and math.isfinite(sample.snr_db)):
            recording.rejected['malformed_link_rows'] += 1
            continue
        recording.links.append(sample)
    for _, row in _rows(pathlib.Path(poses), POSE_COLUMNS):
        try:
            stamp = (row['stamp_s'] or '').strip()
            pose = PoseSample(float(stamp) if stamp else None, row['id'].strip(),
                              float(row['x_m']), float(row['y_m']),
                              float(row.get('z_m') or 0.0))
        except (TypeError, ValueError):
            recording.rejected['malformed_pose_rows'] += 1
            continue
        if not pose.member_id or not all(map(math.isfinite, (pose.x_m, pose.y_m, pose.z_m))) \
                or (pose.stamp_s is not None and not math.isfinite(pose.stamp_s)):
            recording.rejected['malformed_pose_rows'] += 1
            continue
        recording.poses.append(pose)
    return recording


# ------------------------------------------------------------------------------- MCAP
def _stamp_s(msg: Any, log_time_ns: int) -> float:
    header = getattr(msg, 'header', None)
    stamp = getattr(header, 'stamp', None)
    if stamp is not None and (stamp.sec or stamp.nanosec):
        return stamp.sec + stamp.nanosec * 1e-9
    return log_time_ns * 1e-9


def _pose_topic_pattern(template: str) -> re.Pattern[str]:
    if template.count('{id}') != 1:
        raise RecordingError(f"pose topic template '{template}' must contain {{id}} once")
    before, after = template.split('{id}')
    return re.compile('^/?' + re.escape(before.lstrip('/')) + r'(?P<id>[^/]+)'
                      + re.escape(after) + '$')


def read_mcap(path: str | pathlib.Path, *, pose_topic: str = DEFAULT_POSE_TOPIC) -> Recording:
    """Read an MCAP recording of LinkStatus, pose and MeshNodeState topics."""
    try:
        from mcap.exceptions import McapError
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory
    except ImportError as error:
        raise RecordingError(f'reading MCAP needs the mcap and mcap-ros2-support packages '
                             f'({error}); or give the recording as CSV') from None
    topic = _pose_topic_pattern(pose_topic)
    recording = Recording()
    try:
        stream = pathlib.Path(path).open('rb')
    except OSError as error:
        raise RecordingError(f'cannot read {path}: {error.strerror}') from None
    with stream:
        try:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            for schema, channel, message, msg in reader.iter_decoded_messages():
                _add_message(recording, schema.name if schema else '', channel.topic, msg,
                             message.log_time, topic)
        except (McapError, ValueError, EOFError) as error:
            raise RecordingError(f'{path}: not a readable MCAP file ({error})') from None
    return recording


def _add_message(recording: Recording, schema: str, topic_name: str, msg: Any,
                 log_time_ns: int, pose_topic: re.Pattern[str]) -> None:
    if schema == 'achord_msgs/msg/LinkStatus':
        stamp = _stamp_s(msg, log_time_ns)
        for peer in msg.peers:
            if not (math.isfinite(peer.snr_db) and peer.peer and msg.robot):
                recording.rejected['links_without_snr'] += 1
                continue
            recording.links.append(LinkMeasurement(stamp, msg.robot, peer.peer,
                                                   float(peer.snr_db)))
    elif schema == 'geometry_msgs/msg/PoseStamped':
        match = pose_topic.match(topic_name)
        if match is None:
            recording.rejected['poses_on_other_topics'] += 1
            return
        p = msg.pose.position
        recording.poses.append(PoseSample(_stamp_s(msg, log_time_ns), match['id'],
                                          float(p.x), float(p.y), float(p.z)))
    elif schema == 'achord_msgs/msg/MeshNodeState':
        if msg.removed:
            return
        p = msg.position
        recording.poses.append(PoseSample(None, msg.id, float(p.x), float(p.y), float(p.z)))
        recording.radio[msg.id] = (float(msg.tx_power_dbm), float(msg.noise_dbm))
    else:
        recording.rejected['other_messages'] += 1


def read_recording(paths: Iterable[str | pathlib.Path], *,
                   pose_topic: str = DEFAULT_POSE_TOPIC) -> Recording:
    """Read `links.csv poses.csv` or one or more `.mcap` files into one recording."""
    paths = [pathlib.Path(p) for p in paths]
    if paths and all(p.suffix == '.mcap' for p in paths):
        merged = Recording()
        for p in paths:
            part = read_mcap(p, pose_topic=pose_topic)
            merged.links += part.links
            merged.poses += part.poses
            merged.radio.update(part.radio)
            merged.rejected.update(part.rejected)
        return merged
    if len(paths) == 2 and all(p.suffix == '.csv' for p in paths):
        return read_csv(*paths)
    raise RecordingError('give a links CSV and a poses CSV (links.csv poses.csv), or .mcap '
                         f"files; got: {' '.join(map(str, paths)) or 'nothing'}")


# ------------------------------------------------------------------------------- pairing
class _Track:
    """One member's positions over time (or one fixed position)."""

    def __init__(self) -> None:
        self.fixed: tuple[float, float, float] | None = None
        self.stamps: list[float] = []
        self.points: list[tuple[float, float, float]] = []

    def at(self, stamp_s: float, max_gap_s: float) -> tuple[float, float, float] | None:
        if self.stamps:
            i = bisect.bisect_left(self.stamps, stamp_s)
            best = min((j for j in (i - 1, i) if 0 <= j < len(self.stamps)),
                       key=lambda j: abs(self.stamps[j] - stamp_s))
            if abs(self.stamps[best] - stamp_s) <= max_gap_s:
                return self.points[best]
        return self.fixed


def pair(recording: Recording, *, tx_power_dbm: float, noise_dbm: float,
         max_pose_gap_s: float = DEFAULT_MAX_POSE_GAP_S) -> PairedSamples:
    """
    Return the (distance, SNR) sample of every measurement whose two ends have a position.

    A moving member's position is its pose nearest in time, at most max_pose_gap_s away; a
    fixed one's is valid at every time. Transmit power and noise floor come from the
    measurement's own columns, else the members' MeshNodeState, else the defaults given.
    """
    tracks: dict[str, _Track] = {}
    timed = sorted((p for p in recording.poses if p.stamp_s is not None),
                   key=lambda p: p.stamp_s or 0.0)
    for pose in recording.poses:
        if pose.stamp_s is None:
            tracks.setdefault(pose.member_id, _Track()).fixed = (pose.x_m, pose.y_m, pose.z_m)
    for pose in timed:
        track = tracks.setdefault(pose.member_id, _Track())
        track.stamps.append(float(pose.stamp_s or 0.0))
        track.points.append((pose.x_m, pose.y_m, pose.z_m))
    rows: list[tuple[float, float, float, float]] = []
    unpaired: Counter[str] = Counter()
    for link in recording.links:
        ends = []
        for member in (link.node_id, link.neighbour_id):
            track = tracks.get(member)
            ends.append(None if track is None else track.at(link.stamp_s, max_pose_gap_s))
        if ends[0] is None or ends[1] is None:
            unpaired['no_pose_for_' + ('node' if ends[0] is None else 'neighbour')] += 1
            continue
        tx = link.tx_power_dbm
        if not math.isfinite(tx):
            tx = recording.radio.get(link.neighbour_id, (math.nan, math.nan))[0]
        noise = link.noise_dbm
        if not math.isfinite(noise):
            noise = recording.radio.get(link.node_id, (math.nan, math.nan))[1]
        rows.append((math.dist(ends[0], ends[1]), link.snr_db,
                     tx if math.isfinite(tx) else tx_power_dbm,
                     noise if math.isfinite(noise) else noise_dbm))
    table = np.array(rows, dtype=np.float64).reshape(-1, 4)
    return PairedSamples(table[:, 0], table[:, 1], table[:, 2], table[:, 3], unpaired)
