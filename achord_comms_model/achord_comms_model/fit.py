"""
Fit the path-loss reference and exponent from field samples by linear regression.

With x = 10 * log10(d / d0) the model PL = PL(d0) + eta * x is a straight line, so ordinary
least squares gives both parameters, their standard errors and the fit quality in closed form.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import ArrayLike

from achord_comms_model.errors import InvalidSampleError
from achord_comms_model.propagation import (DEFAULT_NOISE_DBM, DEFAULT_REFERENCE_DISTANCE_M,
                                            DEFAULT_TX_POWER_DBM, PathLossModel)

MIN_SAMPLES = 3


@dataclass(frozen=True)
class PathLossFit:
    """The fitted parameters and how well the line explains the samples."""

    reference_loss_db: float
    exponent: float
    reference_distance_m: float
    # Share of the path-loss variance the line explains (1: perfect).
    r_squared: float
    # Standard deviation of the residuals (the shadowing estimate), in dB.
    residual_std_db: float
    reference_loss_stderr_db: float
    exponent_stderr: float
    samples: int
    # Samples dropped because a value was NaN/inf or a distance <= 0.
    rejected: int

    def model(self) -> PathLossModel:
        """Return the fitted model, ready to predict."""
        return PathLossModel(self.reference_loss_db, self.exponent, self.reference_distance_m)


def fit_from_snr(distance_m: ArrayLike, snr_db: ArrayLike, *,
                 tx_power_dbm: ArrayLike = DEFAULT_TX_POWER_DBM,
                 noise_dbm: ArrayLike = DEFAULT_NOISE_DBM,
                 reference_distance_m: float = DEFAULT_REFERENCE_DISTANCE_M) -> PathLossFit:
    """Fit from (distance, SNR) samples: PL = Tx - noise - SNR."""
    loss = np.asarray(tx_power_dbm, dtype=np.float64) - np.asarray(noise_dbm, dtype=np.float64) \
        - np.asarray(snr_db, dtype=np.float64)
    return fit_path_loss(distance_m, loss, reference_distance_m=reference_distance_m)


def fit_from_rssi(distance_m: ArrayLike, rssi_dbm: ArrayLike, *,
                  tx_power_dbm: ArrayLike = DEFAULT_TX_POWER_DBM,
                  reference_distance_m: float = DEFAULT_REFERENCE_DISTANCE_M) -> PathLossFit:
    """Fit from (distance, received power) samples: PL = Tx - RSSI."""
    loss = np.asarray(tx_power_dbm, dtype=np.float64) - np.asarray(rssi_dbm, dtype=np.float64)
    return fit_path_loss(distance_m, loss, reference_distance_m=reference_distance_m)


def fit_path_loss(distance_m: ArrayLike, path_loss_db: ArrayLike, *,
                  reference_distance_m: float = DEFAULT_REFERENCE_DISTANCE_M) -> PathLossFit:
    """Fit PL(d0) and eta from (distance, path loss) samples; bad samples are counted out."""
    d = np.asarray(distance_m, dtype=np.float64).ravel()
    loss = np.asarray(path_loss_db, dtype=np.float64).ravel()
    if d.shape != loss.shape:
        raise InvalidSampleError(
            f'{d.size} distances but {loss.size} loss values: give one value per sample')
    if not (math.isfinite(reference_distance_m) and reference_distance_m > 0):
        raise InvalidSampleError(f'reference_distance_m = {reference_distance_m} must be > 0')
    good = np.isfinite(d) & np.isfinite(loss) & (d > 0)
    rejected = int(d.size - good.sum())
    d, loss = d[good], loss[good]
    if d.size < MIN_SAMPLES:
        raise InvalidSampleError(
            f'{d.size} usable samples ({rejected} rejected), need at least {MIN_SAMPLES}')
    x = 10.0 * np.log10(d / reference_distance_m)
    x_mean = x.mean()
    sxx = float(((x - x_mean) ** 2).sum())
    if sxx <= 1e-12 * d.size:
        raise InvalidSampleError(
            'all samples are at the same distance: the exponent cannot be determined')
    slope = float(((x - x_mean) * (loss - loss.mean())).sum() / sxx)
    intercept = float(loss.mean() - slope * x_mean)
    residual = loss - (intercept + slope * x)
    ss_res = float((residual ** 2).sum())
    ss_tot = float(((loss - loss.mean()) ** 2).sum())
    dof = d.size - 2
    sigma2 = ss_res / dof if dof > 0 else math.nan
    return PathLossFit(
        reference_loss_db=intercept,
        exponent=slope,
        reference_distance_m=reference_distance_m,
        r_squared=1.0 - ss_res / ss_tot if ss_tot > 0 else 1.0,
        residual_std_db=math.sqrt(sigma2),
        reference_loss_stderr_db=math.sqrt(sigma2 * (1.0 / d.size + x_mean ** 2 / sxx)),
        exponent_stderr=math.sqrt(sigma2 / sxx),
        samples=int(d.size),
        rejected=rejected,
    )
