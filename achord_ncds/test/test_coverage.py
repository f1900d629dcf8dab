"""Coverage discs: the strong radius from the path-loss model, and the lens-area overlap."""

import math

from achord_comms_model.propagation import PathLossModel
from achord_ncds.coverage import Coverage, Disc, lens_area_m2, strong_radius_m
from achord_ncds.drop_scheduler import DEFAULT_COVERAGE_RADIUS_M
import pytest


def test_default_strong_radius_is_where_the_predicted_snr_falls_to_tc():
    r = strong_radius_m(PathLossModel(), strong_snr_db=20.0, tx_power_dbm=20.0,
                        noise_dbm=-90.0)
    assert r == pytest.approx(28.98, abs=0.005)
    assert r == DEFAULT_COVERAGE_RADIUS_M
    assert PathLossModel().predicted_snr_db(r) == pytest.approx(20.0)


def test_more_power_covers_further():
    model = PathLossModel()
    assert strong_radius_m(model, strong_snr_db=20.0, tx_power_dbm=30.0, noise_dbm=-90.0) > \
        strong_radius_m(model, strong_snr_db=20.0, tx_power_dbm=20.0, noise_dbm=-90.0)


@pytest.mark.parametrize('d, r1, r2', [(0.0, 5.0, 5.0), (3.0, 5.0, 5.0), (7.0, 5.0, 3.0),
                                       (9.9, 5.0, 5.0), (1.0, 5.0, 2.0)])
def test_lens_area_matches_a_numeric_count(d, r1, r2):
    n = 400
    step = 2 * r1 / n
    inside = 0
    for i in range(n):
        for j in range(n):
            x, y = -r1 + (i + 0.5) * step, -r1 + (j + 0.5) * step
            if x * x + y * y <= r1 * r1 and (x - d) ** 2 + y * y <= r2 * r2:
                inside += 1
    assert lens_area_m2(d, r1, r2) == pytest.approx(inside * step * step, rel=0.02)


def test_lens_area_limits():
    assert lens_area_m2(10.0, 5.0, 5.0) == 0.0
    assert lens_area_m2(0.0, 5.0, 5.0) == pytest.approx(math.pi * 25.0)
    assert lens_area_m2(1.0, 5.0, 1.0) == pytest.approx(math.pi)  # small disc inside


def test_half_overlap_of_equal_discs_is_at_0_808_radii():
    cov = Coverage(DEFAULT_COVERAGE_RADIUS_M, 0.5)
    base = Disc(0.0, 0.0)
    assert cov.overlaps(23.4, 0.0, base) and not cov.overlaps(23.5, 0.0, base)
    assert cov.overlap(0.0, 0.0, base) == pytest.approx(1.0)
    assert cov.overlap(2 * DEFAULT_COVERAGE_RADIUS_M, 0.0, base) == 0.0


@pytest.mark.parametrize('radius, fraction, message', [
    (0.0, 0.5, 'coverage radius_m = 0.0'), (10.0, 0.0, 'max_coverage_overlap = 0.0'),
    (10.0, 1.5, 'max_coverage_overlap = 1.5')])
def test_meaningless_coverage_is_refused(radius, fraction, message):
    with pytest.raises(ValueError, match=message):
        Coverage(radius, fraction)
