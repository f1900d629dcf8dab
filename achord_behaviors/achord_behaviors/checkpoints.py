"""
Where a returning robot goes: strong-comms checkpoints, chosen one step closer to base at a time.

A checkpoint is a place the robot has been where the bottleneck SNR was measured (an IRM node).
Only strong ones (SNR >= T_C) are worth returning to; the base itself is the last resort.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Iterable


@dataclass(frozen=True)
class Checkpoint:
    """A place with known comms quality, measured along the route back to base."""

    name: str
    # Route distance from this checkpoint to the base station, in metres.
    distance_to_base_m: float
    # Bottleneck SNR measured at this checkpoint, in dB.
    snr_db: float
    # Route distance from the robot to this checkpoint, in metres (inf when unknown).
    distance_to_robot_m: float = math.inf

    def __post_init__(self) -> None:
        """Reject distances and SNRs that would make the ordering meaningless."""
        for field, value in (('distance_to_base_m', self.distance_to_base_m),
                             ('distance_to_robot_m', self.distance_to_robot_m)):
            if math.isnan(value) or value < 0:
                raise ValueError(f"checkpoint '{self.name}': {field} = {value!r}, "
                                 'expected a distance >= 0 m')
        if math.isnan(self.snr_db):
            raise ValueError(f"checkpoint '{self.name}': snr_db is NaN, expected a number in dB")

    def is_strong(self, strong_snr_db: float) -> bool:
        """Return whether comms here are strong (SNR >= T_C)."""
        return self.snr_db >= strong_snr_db


BASE = Checkpoint('base', 0.0, math.inf)
"""The base station: always strong, always the closest point to base."""


def first_target(checkpoints: Iterable[Checkpoint], strong_snr_db: float) -> Checkpoint:
    """Return the strong checkpoint nearest the robot (the base when none is strong)."""
    strong = [cp for cp in checkpoints if cp.is_strong(strong_snr_db)]
    if not strong:
        return BASE
    return min(strong, key=lambda cp: (cp.distance_to_robot_m, cp.distance_to_base_m, cp.name))


def closer_to_base(checkpoints: Iterable[Checkpoint], current: Checkpoint,
                   strong_snr_db: float) -> Checkpoint:
    """Return the next strong checkpoint towards base after `current` (the base at the end)."""
    closer = [cp for cp in checkpoints if cp.is_strong(strong_snr_db)
              and cp.distance_to_base_m < current.distance_to_base_m and cp != BASE]
    if not closer:
        return BASE
    # The farthest of the closer ones: one step towards base, not a jump all the way.
    return max(closer, key=lambda cp: (cp.distance_to_base_m, cp.name))
