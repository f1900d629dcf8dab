"""The propagation model passes the numeric checks of DESIGN.md section 2."""

import math

from achord_comms_model.errors import CommsModelError, InvalidDistanceError
from achord_comms_model.propagation import (PathLossModel, shannon_capacity_bps,
                                            spectral_efficiency)
import numpy as np
import pytest

MODEL = PathLossModel()


def test_path_loss_at_10_and_100_m_matches_the_design():
    assert MODEL.path_loss_db(10.0) == pytest.approx(72.30, abs=0.005)
    assert MODEL.path_loss_db(100.0) == pytest.approx(110.60, abs=0.005)


def test_strong_and_zero_db_boundaries_with_20_dbm_tx_and_minus_90_dbm_noise():
    assert MODEL.distance_for_snr_m(20.0, tx_power_dbm=20, noise_dbm=-90) == pytest.approx(
        28.98, abs=0.005)
    assert MODEL.distance_for_snr_m(0.0, tx_power_dbm=20, noise_dbm=-90) == pytest.approx(
        96.46, abs=0.005)


def test_predicted_snr_at_the_boundaries_is_the_threshold():
    snr = MODEL.predicted_snr_db(np.array([28.9828, 96.4571]), tx_power_dbm=20, noise_dbm=-90)
    assert snr == pytest.approx([20.0, 0.0], abs=1e-3)


def test_shannon_spectral_efficiency_at_0_and_20_db():
    assert spectral_efficiency(0.0) == pytest.approx(1.000, abs=0.0005)
    assert spectral_efficiency(20.0) == pytest.approx(6.658, abs=0.0005)
    assert shannon_capacity_bps(20.0, 20e6) == pytest.approx(6.658e6 * 20, rel=1e-4)


def test_vectorized_inputs_give_arrays_and_scalars_give_floats():
    out = MODEL.path_loss_db(np.array([[1.0, 10.0], [100.0, 1000.0]]))
    assert out.shape == (2, 2)
    assert isinstance(MODEL.path_loss_db(3.0), float)
    assert out[1, 1] == pytest.approx(34 + 3 * 38.3)


def test_distances_inside_the_reference_distance_are_clamped_to_it():
    assert MODEL.path_loss_db(0.0) == MODEL.path_loss_db(1.0) == pytest.approx(34.0)


@pytest.mark.parametrize('bad', [-1.0, math.nan, math.inf])
def test_negative_or_non_finite_distances_raise(bad):
    with pytest.raises(InvalidDistanceError):
        MODEL.path_loss_db(bad)
    with pytest.raises(InvalidDistanceError):
        MODEL.predicted_snr_db(np.array([1.0, bad]))


def test_model_rejects_a_non_positive_exponent_or_reference_distance():
    with pytest.raises(CommsModelError):
        PathLossModel(exponent=0.0)
    with pytest.raises(CommsModelError):
        PathLossModel(reference_distance_m=-1.0)
    with pytest.raises(CommsModelError):
        shannon_capacity_bps(10.0, -5.0)
