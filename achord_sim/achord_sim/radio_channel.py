"""
What a radio link does to datagrams at a given SNR: how many it loses and how fast it carries.

The SNR comes from the comms model's path loss (one model for the whole suite); this module
adds the two things a simulated link needs on top: a frame error rate that rises smoothly
as SNR falls to zero, and a rate from Shannon capacity with a MAC efficiency, capped.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from achord_comms_model.propagation import PathLossModel, shannon_capacity_bps


@dataclass(frozen=True)
class ChannelModel:
    """Maps distance to SNR, SNR to loss and rate; defaults follow DESIGN.md section 2."""

    path_loss: PathLossModel = PathLossModel()
    tx_power_dbm: float = 20.0
    noise_dbm: float = -90.0
    loss_midpoint_db: float = 3.0
    loss_width_db: float = 1.5
    bandwidth_hz: float = 1e6
    mac_efficiency: float = 0.5
    max_rate_bytes_per_s: float = 250_000.0

    def __post_init__(self) -> None:
        if not self.loss_width_db > 0:
            raise ValueError(f'loss_width_db = {self.loss_width_db} must be > 0')
        if not 0 < self.mac_efficiency <= 1:
            raise ValueError(f'mac_efficiency = {self.mac_efficiency} must be in (0, 1]')
        if not self.max_rate_bytes_per_s > 0:
            raise ValueError(f'max_rate_bytes_per_s = {self.max_rate_bytes_per_s} must be > 0')

    def snr_db(self, distance_m: float) -> float:
        """Return the predicted SNR of a link of this length, in dB."""
        return float(self.path_loss.predicted_snr_db(
            distance_m, tx_power_dbm=self.tx_power_dbm, noise_dbm=self.noise_dbm))

    def loss(self, snr_db: float) -> float:
        """Return the probability that a datagram is lost at this SNR (1 when SNR <= 0 dB)."""
        if snr_db <= 0.0:
            return 1.0
        x = (snr_db - self.loss_midpoint_db) / self.loss_width_db
        return 1.0 / (1.0 + math.exp(min(50.0, x)))

    def rate_bytes_per_s(self, snr_db: float) -> float:
        """Return the bytes per second the link carries at this SNR (0 when SNR <= 0 dB)."""
        if snr_db <= 0.0:
            return 0.0
        capacity = float(shannon_capacity_bps(snr_db, self.bandwidth_hz))
        return min(self.max_rate_bytes_per_s, capacity * self.mac_efficiency / 8.0)
