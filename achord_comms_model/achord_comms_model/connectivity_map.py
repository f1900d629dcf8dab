"""
Predicted bottleneck SNR over a grid, as numbers, an OccupancyGrid payload and a PNG.

A cell's value is the best over relays r (base and radios) of min(bottleneck(r), snr(r, cell)):
what a robot standing there would get. With c_r the link budget minus PL(d0), q the squared
distance over d0^2 and k = 5 * eta, each term is c_r - k * log10(max(q, T_r)) with
T_r = max(1, 10^((c_r - bottleneck(r)) / k)), so the best term is
-k * log10(min_r max(q_r * s_r, T_r * s_r)) with s_r = 10^(-c_r / k): per radio only a
broadcast add, a max and a min over the grid, and one log10 at the end.

OccupancyGrid scaling (documented in the README): value = round(100 * clip(snr, 0, full) /
full) with full = scaling.full_scale_snr_db (default 40 dB, so 1 unit = 0.4 dB and the strong
threshold of 20 dB maps to 50); 0 means no comms (SNR <= 0 dB); -1 marks cells without a
prediction (no base yet).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import os

import numpy as np
from numpy.typing import ArrayLike, NDArray

from achord_comms_model.comms_class import CommsClass, CommsThresholds
from achord_comms_model.errors import CommsModelError
from achord_comms_model.geometry import as_positions
from achord_comms_model.png import encode_png
from achord_comms_model.propagation import (DEFAULT_NOISE_DBM, DEFAULT_TX_POWER_DBM,
                                            PathLossModel)

# RGB colours of the PNG export.
STRONG_RGB = (40, 170, 60)
WEAK_RGB = (240, 180, 30)
NONE_RGB = (70, 70, 80)
RELAY_RGB = (255, 255, 255)


@dataclass(frozen=True)
class GridSpec:
    """Cells of `resolution_m`; cell (row, col) centre = origin + ((col, row) + 0.5) * res."""

    origin_x_m: float
    origin_y_m: float
    resolution_m: float
    width: int
    height: int
    # Height above the origin at which the map is evaluated (robot antenna height), in m.
    z_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ('origin_x_m', 'origin_y_m', 'z_m'):
            if not math.isfinite(getattr(self, name)):
                raise CommsModelError(f'grid {name} = {getattr(self, name)} must be finite')
        if not (math.isfinite(self.resolution_m) and self.resolution_m > 0):
            raise CommsModelError(f'grid resolution_m = {self.resolution_m} must be > 0')
        if self.width < 1 or self.height < 1:
            raise CommsModelError(
                f'grid size {self.width} x {self.height} must be at least 1 x 1 cells')

    def cell_centres_x(self) -> NDArray[np.float64]:
        """Return the x of every column's centre, in m."""
        return self.origin_x_m + (np.arange(self.width) + 0.5) * self.resolution_m

    def cell_centres_y(self) -> NDArray[np.float64]:
        """Return the y of every row's centre, in m."""
        return self.origin_y_m + (np.arange(self.height) + 0.5) * self.resolution_m

    @classmethod
    def covering(cls, positions: ArrayLike, *, resolution_m: float, margin_m: float,
                 z_m: float = 0.0, max_cells: int = 4_000_000) -> 'GridSpec':
        """Return a grid covering the positions plus a margin (the area worth mapping)."""
        pos = as_positions(positions)
        if len(pos) == 0:
            raise CommsModelError('cannot cover an empty set of positions')
        low = pos[:, :2].min(axis=0) - margin_m
        high = pos[:, :2].max(axis=0) + margin_m
        width = max(1, int(math.ceil((high[0] - low[0]) / resolution_m)))
        height = max(1, int(math.ceil((high[1] - low[1]) / resolution_m)))
        if width * height > max_cells:
            raise CommsModelError(
                f'map of {width} x {height} cells at {resolution_m} m exceeds max_cells = '
                f'{max_cells}; raise the resolution or the limit')
        return cls(float(low[0]), float(low[1]), resolution_m, width, height, z_m)


@dataclass(frozen=True)
class MapScaling:
    """How SNR in dB maps onto OccupancyGrid's 0..100."""

    full_scale_snr_db: float = 40.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.full_scale_snr_db) and self.full_scale_snr_db > 0):
            raise CommsModelError(
                f'full_scale_snr_db = {self.full_scale_snr_db} must be finite and > 0')

    def to_occupancy(self, snr_db: NDArray[np.floating]) -> NDArray[np.int8]:
        """Return int8 cells: round(100 * clip(snr, 0, full) / full), -1 where unknown (NaN)."""
        snr = np.asarray(snr_db, dtype=np.float32)
        scaled = np.clip(snr, 0.0, self.full_scale_snr_db) * (100.0 / self.full_scale_snr_db)
        out = np.rint(np.nan_to_num(scaled, nan=0.0)).astype(np.int8)
        out[np.isnan(snr)] = -1
        return out

    def from_occupancy(self, value: int) -> float:
        """Return the SNR (dB) a cell value stands for (lower edge for 0)."""
        return value * self.full_scale_snr_db / 100.0


def bottleneck_grid(grid: GridSpec, relay_positions: ArrayLike, relay_bottleneck_db: ArrayLike,
                    *, model: PathLossModel = PathLossModel(),
                    relay_tx_power_dbm: ArrayLike = DEFAULT_TX_POWER_DBM,
                    relay_noise_dbm: ArrayLike = DEFAULT_NOISE_DBM,
                    tx_power_dbm: float = DEFAULT_TX_POWER_DBM,
                    noise_dbm: float = DEFAULT_NOISE_DBM) -> NDArray[np.float32]:
    """
    Return the (height, width) predicted bottleneck SNR in dB; NaN everywhere without relays.

    relay_bottleneck_db is each relay's own bottleneck to base (+inf for the base); tx and
    noise without the relay_ prefix belong to the robot that would stand in the cell.
    """
    pos = as_positions(relay_positions, what='relay positions') if np.size(relay_positions) \
        else np.zeros((0, 3))
    n = len(pos)
    bottleneck = np.broadcast_to(np.asarray(relay_bottleneck_db, dtype=np.float64), (n,))
    relay_tx = np.broadcast_to(np.asarray(relay_tx_power_dbm, dtype=np.float64), (n,))
    relay_noise = np.broadcast_to(np.asarray(relay_noise_dbm, dtype=np.float64), (n,))
    usable = bottleneck > -np.inf
    if not usable.any():
        return np.full((grid.height, grid.width), np.nan, dtype=np.float32)
    k = 0.5 * model.db_per_decade
    d0_2 = model.reference_distance_m ** 2
    xs = grid.cell_centres_x()
    ys = grid.cell_centres_y()
    best = np.full((grid.height, grid.width), np.inf, dtype=np.float32)
    work = np.empty_like(best)
    for r in np.flatnonzero(usable):
        budget = min(relay_tx[r] - noise_dbm, tx_power_dbm - relay_noise[r])
        c = budget - model.reference_loss_db
        # Work in log10 of the scale factors so extreme budgets cannot under/overflow.
        log_s = -c / k
        log_t = max(0.0, (c - bottleneck[r]) / k) if math.isfinite(bottleneck[r]) else 0.0
        floor = np.float32(10.0 ** (log_t + log_s))
        scale = 10.0 ** log_s / d0_2
        ax = ((xs - pos[r, 0]) ** 2 * scale).astype(np.float32)
        ay = (((ys - pos[r, 1]) ** 2 + (grid.z_m - pos[r, 2]) ** 2) * scale).astype(np.float32)
        np.add(ay[:, None], ax[None, :], out=work)
        np.maximum(work, floor, out=work)
        np.minimum(best, work, out=best)
    np.log10(best, out=best)
    best *= np.float32(-k)
    return best


def colour_image(snr_db: NDArray[np.floating], *,
                 thresholds: CommsThresholds = CommsThresholds(),
                 grid: GridSpec | None = None,
                 relay_positions: ArrayLike | None = None) -> NDArray[np.uint8]:
    """Return an RGB image (north up) coloured strong / weak / none, relays as white dots."""
    classes = thresholds.classify_array(snr_db)
    palette = np.zeros((3, 3), dtype=np.uint8)
    palette[CommsClass.NONE] = NONE_RGB
    palette[CommsClass.WEAK] = WEAK_RGB
    palette[CommsClass.STRONG] = STRONG_RGB
    image = palette[classes]
    if grid is not None and relay_positions is not None and np.size(relay_positions):
        pos = as_positions(relay_positions)
        cols = np.floor((pos[:, 0] - grid.origin_x_m) / grid.resolution_m).astype(int)
        rows = np.floor((pos[:, 1] - grid.origin_y_m) / grid.resolution_m).astype(int)
        for row, col in zip(rows, cols):
            image[max(row - 1, 0):row + 2, max(col - 1, 0):col + 2] = RELAY_RGB
    return np.ascontiguousarray(image[::-1])


def export_png(path: str, snr_db: NDArray[np.floating], **kwargs: object) -> int:
    """Write the coloured map to a PNG file atomically (viewers never see half); return bytes."""
    data = encode_png(colour_image(snr_db, **kwargs))  # type: ignore[arg-type]
    partial = f'{path}.partial'
    with open(partial, 'wb') as stream:
        stream.write(data)
    os.replace(partial, path)
    return len(data)
