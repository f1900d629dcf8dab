"""Strong / weak / none comms: one definition used by the IRM, the map and the messages."""

from __future__ import annotations

from dataclasses import dataclass
import enum
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from achord_comms_model.errors import CommsModelError

DEFAULT_STRONG_SNR_DB = 20.0
DEFAULT_WEAK_SNR_DB = 0.0


class CommsClass(enum.IntEnum):
    """Values equal achord_msgs/IrmNode.COMMS_*."""

    NONE = 0
    WEAK = 1
    STRONG = 2


@dataclass(frozen=True)
class CommsThresholds:
    """SNR >= strong_snr_db is strong (T_C), weak_snr_db <= SNR < T_C weak, below (or NaN) none."""

    strong_snr_db: float = DEFAULT_STRONG_SNR_DB
    weak_snr_db: float = DEFAULT_WEAK_SNR_DB

    def __post_init__(self) -> None:
        if not (math.isfinite(self.strong_snr_db) and math.isfinite(self.weak_snr_db)):
            raise CommsModelError('comms thresholds must be finite')
        if self.weak_snr_db > self.strong_snr_db:
            raise CommsModelError(
                f'weak_snr_db = {self.weak_snr_db} must be <= strong_snr_db = '
                f'{self.strong_snr_db}')

    def classify(self, snr_db: float) -> CommsClass:
        """Return the class of one SNR value (NaN: none, as nothing is known to work)."""
        if snr_db >= self.strong_snr_db:
            return CommsClass.STRONG
        if snr_db >= self.weak_snr_db:
            return CommsClass.WEAK
        return CommsClass.NONE

    def classify_array(self, snr_db: ArrayLike) -> NDArray[np.int8]:
        """Return CommsClass values for an array of SNRs."""
        snr = np.asarray(snr_db, dtype=np.float64)
        out = np.full(snr.shape, CommsClass.NONE, dtype=np.int8)
        with np.errstate(invalid='ignore'):
            out[snr >= self.weak_snr_db] = CommsClass.WEAK
            out[snr >= self.strong_snr_db] = CommsClass.STRONG
        return out
