"""The regression recovers the path-loss parameters and says how good the fit is."""

import math

from achord_comms_model.errors import InvalidSampleError
from achord_comms_model.fit import fit_from_rssi, fit_from_snr, fit_path_loss
from achord_comms_model.propagation import PathLossModel
import numpy as np
import pytest

SEED = 20261213


def _samples(n, shadowing_db, seed, model=PathLossModel(40.0, 2.9)):
    rng = np.random.default_rng(seed)
    d = 10.0 ** rng.uniform(0.0, 2.3, n)
    snr = model.predicted_snr_db(d) + rng.normal(0.0, shadowing_db, n)
    return d, snr


def test_noise_free_samples_are_recovered_exactly_with_r_squared_one():
    d = np.array([1.0, 3.0, 10.0, 50.0, 200.0])
    fit = fit_from_snr(d, PathLossModel().predicted_snr_db(d))
    assert fit.reference_loss_db == pytest.approx(34.0)
    assert fit.exponent == pytest.approx(3.83)
    assert fit.r_squared == pytest.approx(1.0)
    assert fit.residual_std_db == pytest.approx(0.0, abs=1e-9)


def test_500_samples_with_4_db_shadowing_recover_both_parameters_within_2_percent():
    print(f'seed={SEED}')
    d, snr = _samples(500, 4.0, SEED)
    fit = fit_from_snr(d, snr)
    assert fit.exponent == pytest.approx(2.9, rel=0.02)
    assert fit.reference_loss_db == pytest.approx(40.0, rel=0.02)
    assert fit.residual_std_db == pytest.approx(4.0, rel=0.15)
    assert 0.5 < fit.r_squared < 1.0
    # The true values lie within a few standard errors.
    assert abs(fit.exponent - 2.9) < 4 * fit.exponent_stderr
    assert abs(fit.reference_loss_db - 40.0) < 4 * fit.reference_loss_stderr_db


def test_rssi_samples_fit_the_same_as_snr_samples():
    d, snr = _samples(50, 2.0, 7)
    by_snr = fit_from_snr(d, snr, tx_power_dbm=20, noise_dbm=-90)
    by_rssi = fit_from_rssi(d, snr - 90.0, tx_power_dbm=20)
    assert by_rssi.exponent == pytest.approx(by_snr.exponent)
    assert by_rssi.reference_loss_db == pytest.approx(by_snr.reference_loss_db)


def test_bad_samples_are_counted_out_not_fitted():
    d, snr = _samples(30, 1.0, 3)
    d = np.append(d, [math.nan, -4.0, 0.0, 5.0])
    snr = np.append(snr, [10.0, 10.0, 10.0, math.inf])
    fit = fit_from_snr(d, snr)
    assert fit.rejected == 4
    assert fit.samples == 30


def test_too_few_or_degenerate_samples_raise_a_clear_error():
    with pytest.raises(InvalidSampleError, match='at least 3'):
        fit_path_loss([1.0, 2.0], [34.0, 40.0])
    with pytest.raises(InvalidSampleError, match='same distance'):
        fit_path_loss([5.0, 5.0, 5.0], [50.0, 51.0, 52.0])
    with pytest.raises(InvalidSampleError, match='one value per sample'):
        fit_path_loss([1.0, 2.0, 3.0], [34.0, 40.0])


def test_fitted_model_predicts_like_the_parameters():
    d, snr = _samples(100, 1.0, 11)
    fit = fit_from_snr(d, snr)
    assert fit.model().path_loss_db(10.0) == pytest.approx(
        fit.reference_loss_db + 10 * fit.exponent)
