"""
Log-distance path loss, predicted SNR and Shannon capacity (DESIGN.md section 2).

Every function takes scalars or numpy arrays and returns the same shape, so the mesh and the
connectivity map evaluate thousands of links in one call.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from achord_comms_model.errors import CommsModelError, InvalidDistanceError

DEFAULT_REFERENCE_LOSS_DB = 34.0
DEFAULT_EXPONENT = 3.83
DEFAULT_REFERENCE_DISTANCE_M = 1.0
DEFAULT_TX_POWER_DBM = 20.0
DEFAULT_NOISE_DBM = -90.0


@dataclass(frozen=True)
class PathLossModel:
    """
    PL(d) = PL(d0) + 10 * eta * log10(d / d0); distances below d0 count as d0.

    The model is not meant for the near field, and clamping keeps a radio at the robot's own
    position finite instead of infinite.
    """

    reference_loss_db: float = DEFAULT_REFERENCE_LOSS_DB
    exponent: float = DEFAULT_EXPONENT
    reference_distance_m: float = DEFAULT_REFERENCE_DISTANCE_M

    def __post_init__(self) -> None:
        if not math.isfinite(self.reference_loss_db):
            raise CommsModelError(
                f'reference_loss_db = {self.reference_loss_db} must be finite')
        if not (math.isfinite(self.exponent) and self.exponent > 0):
            raise CommsModelError(f'exponent = {self.exponent} must be finite and > 0')
        if not (math.isfinite(self.reference_distance_m) and self.reference_distance_m > 0):
            raise CommsModelError(
                f'reference_distance_m = {self.reference_distance_m} must be finite and > 0')

    @property
    def db_per_decade(self) -> float:
        """Return the loss added per tenfold distance, in dB."""
        return 10.0 * self.exponent

    def path_loss_db(self, distance_m: ArrayLike) -> NDArray[np.float64] | float:
        """Return the path loss at the given distances, in dB."""
        d = check_distances(distance_m)
        ratio = np.maximum(d, self.reference_distance_m) / self.reference_distance_m
        return _same_shape(self.reference_loss_db + self.db_per_decade * np.log10(ratio),
                           distance_m)

    def path_loss_from_squared_db(self, distance2_m2: NDArray[np.float64]) -> NDArray[np.float64]:
        """Return the path loss from squared distances (no sqrt, no checks: hot paths)."""
        d0_2 = self.reference_distance_m ** 2
        return self.reference_loss_db + 0.5 * self.db_per_decade * np.log10(
            np.maximum(distance2_m2, d0_2) / d0_2)

    def predicted_snr_db(self, distance_m: ArrayLike, *,
                         tx_power_dbm: ArrayLike = DEFAULT_TX_POWER_DBM,
                         noise_dbm: ArrayLike = DEFAULT_NOISE_DBM
                         ) -> NDArray[np.float64] | float:
        """Return SNR = Tx(i) - PL(d(i, j)) - noise(j), in dB."""
        snr = np.asarray(tx_power_dbm) - np.asarray(self.path_loss_db(distance_m)) \
            - np.asarray(noise_dbm)
        return _same_shape(snr, distance_m, tx_power_dbm, noise_dbm)

    def distance_for_snr_m(self, snr_db: ArrayLike, *,
                           tx_power_dbm: float = DEFAULT_TX_POWER_DBM,
                           noise_dbm: float = DEFAULT_NOISE_DBM) -> NDArray[np.float64] | float:
        """
        Return the distance at which the predicted SNR falls to snr_db (a boundary), in m.

        Boundaries inside d0 return d0, since the model is flat there.
        """
        loss = tx_power_dbm - noise_dbm - np.asarray(snr_db, dtype=np.float64)
        exponent = (loss - self.reference_loss_db) / self.db_per_decade
        d = self.reference_distance_m * np.power(10.0, np.maximum(exponent, 0.0))
        return _same_shape(d, snr_db)


def check_distances(distance_m: ArrayLike) -> NDArray[np.float64]:
    """Return distances as an array, or raise InvalidDistanceError for negative/NaN/inf."""
    d = np.asarray(distance_m, dtype=np.float64)
    bad = ~np.isfinite(d) | (d < 0)
    if bad.any():
        sample = d[bad].flat[0]
        raise InvalidDistanceError(
            f'distance {sample} m is invalid: distances must be finite and >= 0 '
            f'({int(bad.sum())} of {d.size} bad)')
    return d


def spectral_efficiency(snr_db: ArrayLike) -> NDArray[np.float64] | float:
    """Return the Shannon limit log2(1 + SNR) with SNR linear, in bit/s/Hz."""
    snr = np.asarray(snr_db, dtype=np.float64)
    return _same_shape(np.log2(1.0 + np.power(10.0, snr / 10.0)), snr_db)


def shannon_capacity_bps(snr_db: ArrayLike, bandwidth_hz: float) -> NDArray[np.float64] | float:
    """Return C = B * log2(1 + SNR), in bit/s."""
    if not (math.isfinite(bandwidth_hz) and bandwidth_hz >= 0):
        raise CommsModelError(f'bandwidth_hz = {bandwidth_hz} must be finite and >= 0')
    return _same_shape(bandwidth_hz * np.asarray(spectral_efficiency(snr_db)), snr_db)


def _same_shape(result: NDArray[np.float64], *inputs: ArrayLike
                ) -> NDArray[np.float64] | float:
    """Give scalars back for scalar inputs, arrays otherwise."""
    if all(np.ndim(value) == 0 for value in inputs):
        return float(result)
    return np.asarray(result, dtype=np.float64)
