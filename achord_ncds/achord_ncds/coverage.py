"""
Predicted coverage of a radio, and how much two radios' coverage overlaps.

A radio is worth dropping where it adds coverage. Its strong-comms disc is where the predicted
SNR from it stays at or above T_C (strong_snr_db): radius r = the distance at which the
path-loss model's SNR falls to T_C (28.98 m for 20 dBm, -90 dBm noise, T_C 20 dB and the
fitted log-distance model). A candidate drop is redundant when the lens its disc shares with
an existing (or intended) radio's disc is at least a fraction of its own disc's area: a fixed
spacing would ignore that radios carry further in some deployments than in others.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Iterable

from achord_comms_model.propagation import PathLossModel


def strong_radius_m(model: PathLossModel, *, strong_snr_db: float, tx_power_dbm: float,
                    noise_dbm: float) -> float:
    """Return the distance at which the predicted SNR from a radio falls to strong_snr_db."""
    return float(model.distance_for_snr_m(strong_snr_db, tx_power_dbm=tx_power_dbm,
                                          noise_dbm=noise_dbm))


def lens_area_m2(distance_m: float, r1_m: float, r2_m: float) -> float:
    """Return the area two discs (radii r1, r2, centres distance_m apart) share, in m^2."""
    d = abs(distance_m)
    if d >= r1_m + r2_m:
        return 0.0
    if d <= abs(r1_m - r2_m):
        return math.pi * min(r1_m, r2_m) ** 2  # one disc inside the other
    a1 = math.acos(max(-1.0, min(1.0, (d * d + r1_m * r1_m - r2_m * r2_m) / (2 * d * r1_m))))
    a2 = math.acos(max(-1.0, min(1.0, (d * d + r2_m * r2_m - r1_m * r1_m) / (2 * d * r2_m))))
    kite = 0.5 * math.sqrt(max(0.0, (-d + r1_m + r2_m) * (d + r1_m - r2_m)
                               * (d - r1_m + r2_m) * (d + r1_m + r2_m)))
    return r1_m * r1_m * a1 + r2_m * r2_m * a2 - kite


@dataclass(frozen=True)
class Disc:
    """The strong-comms disc of a radio (or the base, or a radio someone intends to drop)."""

    x_m: float
    y_m: float
    # Who placed it: '' for own radios and the base, else the teammate's robot id.
    owner: str = ''


@dataclass(frozen=True)
class Coverage:
    """Every radio has the same strong radius; a candidate overlapping too much is skipped."""

    radius_m: float
    # A candidate is skipped when it shares at least this fraction of its disc's area.
    max_overlap: float

    def __post_init__(self) -> None:
        """Refuse a radius or a fraction that makes the overlap test meaningless."""
        if not (math.isfinite(self.radius_m) and self.radius_m > 0):
            raise ValueError(f'coverage radius_m = {self.radius_m!r}, expected > 0')
        if not 0 < self.max_overlap <= 1:
            raise ValueError(f'max_coverage_overlap = {self.max_overlap!r}, expected 0 < f <= 1')

    def overlap(self, x_m: float, y_m: float, other: Disc) -> float:
        """Return the fraction of a candidate disc at (x, y) that other's disc covers."""
        d = math.hypot(x_m - other.x_m, y_m - other.y_m)
        return lens_area_m2(d, self.radius_m, self.radius_m) / (math.pi * self.radius_m ** 2)

    def overlaps(self, x_m: float, y_m: float, other: Disc) -> bool:
        """Return whether a candidate at (x, y) is redundant next to other."""
        return self.overlap(x_m, y_m, other) >= self.max_overlap

    def first_overlapping(self, x_m: float, y_m: float,
                          discs: Iterable[Disc]) -> Disc | None:
        """Return the first disc a candidate at (x, y) overlaps too much, if any."""
        return next((d for d in discs if self.overlaps(x_m, y_m, d)), None)
