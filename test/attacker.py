"""
The attacker of test_system_forgery: forges what a participant without the team key can.

    python test/attacker.py envelopes '<json>'   a local DDS participant on a robot
    python test/attacker.py datagrams '<json>'   anyone on the radio, against a keyless bridge

`envelopes` (spec: namespace, topic, after, copies) reads the robot's real Envelopes on
achord/outbox and, once `after` of `topic` went by, publishes on the same topic `copies`
each of: a forged Envelope with a new epoch (epoch + 1, seq 1, no tag), one with epoch
2^64-1, one with the real epoch and floor 10^9 (a random tag), and on achord/ack_in a
forged Ack covering 10^9 (a random tag). It prints `FORGED {counts}` and stays up (reliable
publishers must live until their data is read) until SIGINT.

`datagrams` (spec: dev, robot, target, port, topic, after, count) sniffs the bridge
datagrams `robot` sends to target:port on `dev` (AF_PACKET), learns their epoch and sequence
numbers, and then sends `count` spoofed DATA datagrams in the name of `robot`, each one
forged Envelope (with an epoch of 2^64-1, with floor 10^9, plain data; each with a random
tag, sent REPEATS times) that the keyless bridge cannot tell from real ones. Prints
`SPOOFED n` and exits.

Every forged payload is a probe payload with seq 777777, so a delivery would show.
"""

from __future__ import annotations

import json
import os
import socket
import struct
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import netlab  # noqa: E402

BOGUS_SEQ = 777777
REPEATS = 3


def _forged_envelope(real, **fields):
    from achord_msgs.msg import Envelope
    payload = netlab.probe_payload(BOGUS_SEQ, 64)
    env = Envelope(source=real['source'], destination=real['destination'],
                   topic=real['topic'], type_name=real['type_name'],
                   data_class=real['data_class'], codec=0, raw_size=len(payload),
                   payload=payload)
    for name, value in fields.items():
        setattr(env, name, value)
    return env


def envelopes(spec: dict) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from achord_common import qos
    from achord_msgs.msg import Ack, Envelope

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('intruder', namespace=spec['namespace'], context=context)
    outbox = node.create_publisher(Envelope, 'achord/outbox', qos.TRANSPORT)
    ack_in = node.create_publisher(Ack, 'achord/ack_in', qos.TRANSPORT)
    seen: list[Envelope] = []
    node.create_subscription(
        Envelope, 'achord/outbox',
        lambda m: seen.append(m) if m.topic == spec['topic'] and m.auth else None,
        qos.TRANSPORT)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    counts = {'new_epoch': 0, 'max_epoch': 0, 'floor': 0, 'ack': 0}
    try:
        # Ready once the bridge takes what this publishes and the reporter its Acks (both
        # matched), and this reads the reporter's outbox: only then may the stream start.
        # The outbox count includes this node's own subscription: the bridge makes it 2 (at
        # 1, forged Envelopes published before the bridge matched were lost, and the test
        # failed now and then on a loaded machine with none of them counted at the base).
        while context.ok() and not (outbox.get_subscription_count() >= 2
                                    and ack_in.get_subscription_count() >= 1
                                    and node.count_publishers('achord/outbox') >= 2):
            executor.spin_once(timeout_sec=0.05)
        print('READY', flush=True)
        while context.ok() and len(seen) < int(spec['after']):
            executor.spin_once(timeout_sec=0.1)
        real = seen[-1]
        names = ('source', 'destination', 'topic', 'type_name', 'data_class')
        fields = {k: getattr(real, k) for k in names}
        for _ in range(int(spec['copies'])):
            outbox.publish(_forged_envelope(fields, epoch=real.epoch + 1, seq=1, floor=1))
            counts['new_epoch'] += 1
            outbox.publish(_forged_envelope(fields, epoch=2**64 - 1, seq=1, floor=1))
            counts['max_epoch'] += 1
            outbox.publish(_forged_envelope(fields, epoch=real.epoch, seq=real.seq + 1,
                                            floor=10**9, auth=os.urandom(16)))
            counts['floor'] += 1
            ack_in.publish(Ack(source=real.destination, destination=real.source,
                               topic=real.topic, cumulative=10**9, epoch=real.epoch,
                               auth=os.urandom(16)))
            counts['ack'] += 1
            executor.spin_once(timeout_sec=0.02)
        print('FORGED ' + json.dumps(counts), flush=True)
        while context.ok():
            executor.spin_once(timeout_sec=0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        context.try_shutdown()
    return 0


def _sniff(dev: str, target: tuple[str, int], robot: str, after: int):
    """Return (epoch, highest seq, highest msg id) of `robot`'s DATA datagrams to target."""
    from achord_mm_bridge.framing import decode, decode_data_payload, FramingError, FrameType
    from achord_mm_bridge.peers import sender_id_of
    wire_id = sender_id_of(robot)
    raw = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.ntohs(0x0003))
    raw.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 * 1024 * 1024)
    raw.bind((dev, 0))
    raw.settimeout(30.0)
    print('READY', flush=True)
    seen, epoch, highest, msg_id = 0, 0, 0, 0
    draining = False
    while True:
        if seen >= after and not draining:
            raw.setblocking(False)  # then read what is buffered: the newest numbers count
            draining = True
        try:
            frame = raw.recv(65535)
        except BlockingIOError:
            break
        if len(frame) < 42 or frame[12:14] != b'\x08\x00' or frame[23] != 17:
            continue
        ihl = (frame[14] & 0x0F) * 4
        dst = socket.inet_ntoa(frame[30:34])
        udp = 14 + ihl
        (dport,) = struct.unpack_from('!H', frame, udp + 2)
        if (dst, dport) != target:
            continue
        try:
            header, payload, _ = decode(frame[udp + 8:], tag_bytes=0)
            segments = decode_data_payload(header, payload)[1] \
                if header.frame_type is FrameType.DATA else []
        except FramingError:
            continue
        if header.sender_id == wire_id and segments:
            seen += 1
            epoch, highest = header.epoch, max(highest, header.seq)
            # A packed datagram carries several messages: the highest id counts.
            msg_id = max(msg_id, *(segment.msg_id for segment in segments))
    raw.close()
    return epoch, highest, msg_id


def datagrams(spec: dict) -> int:
    from rclpy.serialization import serialize_message
    from achord_mm_bridge.compact_messages import compact
    from achord_mm_bridge.names import full_header
    from achord_mm_bridge.framing import (
        Channel, encode_segment_header, FrameType, make_flags, pack_short_header, segment_flags)
    from achord_mm_bridge.peer_link import topic_id_of
    from achord_mm_bridge.peers import sender_id_of

    target = (spec['target'], int(spec['port']))
    epoch, highest, msg_id = _sniff(spec['dev'], target, spec['robot'], int(spec['after']))
    real = {'source': spec['robot'], 'destination': spec['destination'],
            'topic': spec['topic'], 'type_name': 'std_msgs/msg/UInt8MultiArray',
            'data_class': 1}
    variants = [dict(epoch=2**64 - 1, seq=1, floor=1), dict(epoch=1, seq=5, floor=10**9),
                dict(epoch=1, seq=3, floor=1)]
    flags = make_flags(FrameType.DATA, authenticated=False)
    seg_flags = segment_flags(0, Channel.ENVELOPE)
    out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sent = 0
    for i in range(int(spec['count'])):
        forged = _forged_envelope(real, **variants[i % len(variants)], auth=os.urandom(16))
        _, names, body = compact(serialize_message(forged), is_ack=False)
        body = full_header(names, None) + body  # names in full (framing version 5)
        # Sequence numbers and message ids ahead of the real ones, inside the receiver's
        # windows (2048 datagrams), so the keyless bridge takes them for real ones: far
        # enough ahead that a sniffer running late on a loaded machine is still ahead.
        # One whole message in one segment, no piggybacked ACK (framing version 5).
        segment = encode_segment_header(seg_flags, msg_id + 1000 + i, topic_id_of(spec['topic']),
                                        len(body), 0, len(body)) + body
        # (framing version 6: the sniffed epoch and seq are the header's low 32 bits.)
        datagram = pack_short_header(flags, sender_id_of(spec['robot']), epoch,
                                     highest + 1000 + i) + segment
        # Three times each, spread out: the link drops some (loss, a full tbf queue behind
        # the real stream) and the bridge counts the copies that cross twice as replays.
        for _ in range(REPEATS):
            out.sendto(datagram, target)
            time.sleep(0.05)
        sent += 1
    print(f'SPOOFED {sent} epoch {epoch} after seq {highest}', flush=True)
    return 0


if __name__ == '__main__':
    mode, spec_text = sys.argv[1], sys.argv[2]
    sys.exit({'envelopes': envelopes, 'datagrams': datagrams}[mode](json.loads(spec_text)))
