"""
A recording of measured links and poses from the simulator's channel model, for `fit`.

Robots drive out from the base along straight tunnels and back; every period each robot's
radio measures the SNR of every other member it hears (the base, its teammates, fixed radios):
the channel model's SNR at that distance plus log-normal shadowing, reported only above 0 dB,
as a radio reports only the links it hears. Written in the CSV layout `fit` reads
(achord_comms_model/recording.py), so a fit can be checked against the parameters the
recording was made with. Pure: no rclpy; the RNG is seeded.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
import math
import pathlib
from typing import Sequence

import numpy as np

from achord_sim.radio_channel import ChannelModel

Point = tuple[float, float]


@dataclass(frozen=True)
class LinkRecording:
    """Rows of links.csv and poses.csv."""

    # (stamp_s, node_id, neighbour_id, snr_db)
    links: list[tuple[float, str, str, float]]
    # (stamp_s or None for a fixed member, id, x_m, y_m)
    poses: list[tuple[float | None, str, float, float]]


def record_links(channel: ChannelModel, *, robots: int = 3, duration_s: float = 120.0,
                 period_s: float = 1.0, speed_mps: float = 1.0, radios: Sequence[Point] = (),
                 base: Point = (0.0, 0.0), shadowing_std_db: float = 4.0,
                 seed: int = 1) -> LinkRecording:
    """Return what the robots' radios measure while the robots drive out and back."""
    rng = np.random.default_rng(seed)
    fixed = {'base': base, **{f'radio{i}': tuple(p) for i, p in enumerate(radios)}}
    headings = [2.0 * math.pi * i / robots for i in range(robots)]
    out_s = duration_s / 2.0
    links: list[tuple[float, str, str, float]] = []
    poses: list[tuple[float | None, str, float, float]] = [
        (None, member, float(p[0]), float(p[1])) for member, p in fixed.items()]
    for step in range(int(duration_s / period_s) + 1):
        t = step * period_s
        travelled = speed_mps * (t if t <= out_s else duration_s - t)
        where = {f'spot{i + 1}': (base[0] + (1.0 + travelled) * math.cos(h),
                                  base[1] + (1.0 + travelled) * math.sin(h))
                 for i, h in enumerate(headings)}
        poses += [(t, robot, x, y) for robot, (x, y) in where.items()]
        members = {**fixed, **where}
        for robot, at in where.items():
            for other, there in members.items():
                if other == robot:
                    continue
                snr = channel.snr_db(math.dist(at, there)) + rng.normal(0.0, shadowing_std_db)
                if snr > 0.0:
                    links.append((t, robot, other, round(float(snr), 3)))
    return LinkRecording(links, poses)


def write_csv(recording: LinkRecording, links_path: str | pathlib.Path,
              poses_path: str | pathlib.Path) -> None:
    """Write the recording as links.csv and poses.csv."""
    with open(links_path, 'w', newline='', encoding='utf-8') as stream:
        writer = csv.writer(stream)
        writer.writerow(['stamp_s', 'node_id', 'neighbour_id', 'snr_db'])
        writer.writerows(recording.links)
    with open(poses_path, 'w', newline='', encoding='utf-8') as stream:
        writer = csv.writer(stream)
        writer.writerow(['stamp_s', 'id', 'x_m', 'y_m'])
        writer.writerows(('' if t is None else t, member, round(x, 3), round(y, 3))
                         for t, member, x, y in recording.poses)
