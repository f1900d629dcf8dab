"""Conversions between the bridge core's figures and achord_msgs / diagnostic_msgs."""

from __future__ import annotations

import math
from typing import Iterable, Mapping, Sequence

from achord_common.health import Level, Problem, summary, worst

from achord_msgs.msg import LinkStatus, PeerLink
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from std_msgs.msg import Header

from achord_mm_bridge.peer_link import LinkStats


def to_link_status(robot: str, links: Iterable[LinkStats], stamp: Time, *,
                   max_message_bytes: int = 0) -> LinkStatus:
    """Build link_status from per-peer figures (and the largest message carried)."""
    msg = LinkStatus()
    msg.header.stamp = stamp
    msg.robot = robot
    msg.max_message_bytes = max_message_bytes
    for link in links:
        msg.peers.append(PeerLink(
            peer=link.peer, connected=link.connected, rtt_s=float(link.rtt_s),
            loss=float(link.loss), goodput_bytes_per_s=float(link.goodput_bytes_per_s),
            queued_bytes=int(link.queued_bytes),
            send_rate_bytes_per_s=float(link.send_rate_bytes_per_s),
            tokens_bytes=float(link.tokens_bytes), snr_db=math.nan,
            last_heard_age_s=float(link.last_heard_age_s),
            path_rate_bytes_per_s=float(link.path_rate_bytes_per_s),
            budget_bytes_per_s=float(link.budget_bytes_per_s),
            min_rtt_s=float(link.min_rtt_s)))
    return msg


def lossy_peers(links: Iterable[LinkStats], *, warn_loss: float,
                warn_retx_per_new: float) -> list[str]:
    """Return 'peer (why)' for every connected peer whose loss or retransmissions are high."""
    found = []
    for link in links:
        if not link.connected:
            continue
        why = []
        if link.loss > warn_loss:
            why.append(f'loss {link.loss:.2f}')
        if link.retx_per_new > warn_retx_per_new:
            why.append(f'{link.retx_per_new:.1f} retransmissions per new datagram')
        if why:
            found.append(f"{link.peer} ({', '.join(why)})")
    return sorted(found)


def to_diagnostics(name: str, robot: str, links: Iterable[LinkStats],
                   counters: Mapping[str, int], stamp: Time, *, authenticated: bool,
                   security: str = '', address: str = '', problems: Sequence[Problem] = (),
                   warn_loss: float = 0.3, warn_retx_per_new: float = 1.0) -> DiagnosticArray:
    """
    Build the bridge's /diagnostics entry: health, per-peer state and every counter.

    `problems` (growing rejection counters, stranded data: achord_common.health)
    come first in the message; running without authentication, unreachable peers and peers
    with high loss or many retransmissions WARN. `address` is where the socket is bound
    (host:port; the port the kernel picked when bind_port is 0).
    """
    links = list(links)
    down = [link.peer for link in links if not link.connected]
    lossy = lossy_peers(links, warn_loss=warn_loss, warn_retx_per_new=warn_retx_per_new)
    status = DiagnosticStatus(name=name, hardware_id=robot)
    found = list(problems)
    if not authenticated:
        found.append(Problem(Level.WARN,
                             'NOT authenticated (allow_unauthenticated: true, no key_file)'))
    if down:
        found.append(Problem(Level.WARN, 'unreachable: ' + ', '.join(sorted(down))))
    if lossy:
        found.append(Problem(Level.WARN, 'high loss towards ' + ', '.join(lossy)))
    found.sort(key=lambda p: -p.level)
    status.level = bytes([int(worst(found))])
    status.message = summary(found, f'{len(links)} peers connected')
    values = [KeyValue(key='authenticated', value=str(authenticated).lower())]
    if security:
        values.append(KeyValue(key='datagram_security', value=security))
    if address:
        values.append(KeyValue(key='address', value=address))
    for link in links:
        p = f'peer.{link.peer}.'
        values += [KeyValue(key=p + 'connected', value=str(link.connected).lower()),
                   KeyValue(key=p + 'rtt_s', value=f'{link.rtt_s:.4f}'),
                   KeyValue(key=p + 'loss', value=f'{link.loss:.3f}'),
                   KeyValue(key=p + 'goodput_bytes_per_s',
                            value=f'{link.goodput_bytes_per_s:.0f}'),
                   KeyValue(key=p + 'queued_bytes', value=str(link.queued_bytes)),
                   KeyValue(key=p + 'sent_datagrams', value=str(link.sent_datagrams)),
                   KeyValue(key=p + 'retransmitted', value=str(link.retransmitted)),
                   KeyValue(key=p + 'timeouts', value=str(link.timeouts)),
                   KeyValue(key=p + 'paused', value=str(link.paused).lower()),
                   KeyValue(key=p + 'budget_bytes_per_s', value=f'{link.budget_bytes_per_s:.0f}'),
                   KeyValue(key=p + 'path_rate_bytes_per_s',
                            value=f'{link.path_rate_bytes_per_s:.0f}'),
                   KeyValue(key=p + 'delivery_rate_bytes_per_s',
                            value=f'{link.delivery_rate_bytes_per_s:.0f}'),
                   KeyValue(key=p + 'min_rtt_s', value=f'{link.min_rtt_s:.4f}'),
                   KeyValue(key=p + 'queue_delay_s', value=f'{link.queue_delay_s:.4f}'),
                   KeyValue(key=p + 'retx_per_new', value=f'{link.retx_per_new:.3f}'),
                   KeyValue(key=p + 'spurious_retransmissions',
                            value=str(link.spurious_retransmissions)),
                   KeyValue(key=p + 'rto_backoffs', value=str(link.rto_backoffs)),
                   KeyValue(key=p + 'rate_decreases', value=str(link.rate_decreases)),
                   KeyValue(key=p + 'datagram_bytes', value=str(link.datagram_bytes)),
                   KeyValue(key=p + 'pmtu_state', value=link.pmtu_state)]
    values += [KeyValue(key=key, value=str(counters[key])) for key in sorted(counters)]
    status.values = values
    return DiagnosticArray(header=Header(stamp=stamp), status=[status])
