"""The connectivity map agrees with the mesh and exports as OccupancyGrid cells and PNG."""

import math
import zlib

from achord_comms_model.comms_class import CommsThresholds
from achord_comms_model.connectivity_map import (bottleneck_grid, colour_image, export_png,
                                                 GridSpec, MapScaling, NONE_RGB, STRONG_RGB,
                                                 WEAK_RGB)
from achord_comms_model.errors import CommsModelError
from achord_comms_model.mesh import Mesh
from achord_comms_model.png import decode_png_size, encode_png
import numpy as np
import pytest


def _mesh():
    mesh = Mesh(now=lambda: 0.0)
    mesh.set_node('base', 'base', (0, 0))
    mesh.set_node('r1', 'radio', (60, 5), tx_power_dbm=23.0)
    mesh.set_node('r2', 'radio', (110, -20), noise_dbm=-85.0)
    mesh.set_node('spot1', 'robot', (200, 0))
    return mesh


def test_every_cell_equals_the_mesh_prediction_for_that_point():
    mesh = _mesh()
    grid = GridSpec(-20.0, -40.0, 2.5, 80, 32)
    pos, bottleneck, tx, noise = mesh.relay_bottlenecks()
    snr = bottleneck_grid(grid, pos, bottleneck, relay_tx_power_dbm=tx, relay_noise_dbm=noise)
    assert snr.shape == (32, 80)
    xs, ys = np.meshgrid(grid.cell_centres_x(), grid.cell_centres_y())
    # spot1 is not infrastructure: compare against a mesh without it.
    mesh.remove_node('spot1')
    expected, _ = mesh.bottleneck_at(np.column_stack([xs.ravel(), ys.ravel()]))
    assert snr.ravel() == pytest.approx(expected, abs=1e-3)


def test_map_ignores_robots_so_it_only_changes_with_radios():
    mesh = _mesh()
    before = mesh.relay_bottlenecks()
    mesh.set_node('spot1', 'robot', (150, 30))
    after = mesh.relay_bottlenecks()
    for a, b in zip(before, after):
        assert np.array_equal(a, b)


def test_without_any_relay_every_cell_is_unknown():
    snr = bottleneck_grid(GridSpec(0, 0, 1, 4, 3), np.zeros((0, 3)), [])
    assert np.isnan(snr).all()
    assert (MapScaling().to_occupancy(snr) == -1).all()


def test_occupancy_scaling_is_0_to_100_with_the_strong_threshold_at_50():
    scaling = MapScaling(full_scale_snr_db=40.0)
    cells = scaling.to_occupancy(np.array([-5.0, 0.0, 10.0, 20.0, 39.9, 80.0, math.nan]))
    assert cells.tolist() == [0, 0, 25, 50, 100, 100, -1]
    assert cells.dtype == np.int8
    assert scaling.from_occupancy(50) == 20.0


def test_png_has_the_strong_weak_none_colours_with_north_up(tmp_path):
    snr = np.array([[25.0, 5.0, -3.0], [25.0, 25.0, 25.0]], dtype=np.float32)
    image = colour_image(snr, thresholds=CommsThresholds())
    # Row 0 of the grid is the southern row and ends up at the bottom of the image.
    assert tuple(image[1, 0]) == STRONG_RGB
    assert tuple(image[1, 1]) == WEAK_RGB
    assert tuple(image[1, 2]) == NONE_RGB
    path = tmp_path / 'map.png'
    size = export_png(str(path), snr)
    data = path.read_bytes()
    assert len(data) == size
    assert decode_png_size(data) == (3, 2)


def test_png_pixels_decompress_back_to_the_image():
    rng = np.random.default_rng(2)
    image = rng.integers(0, 256, (5, 7, 3), dtype=np.uint8)
    data = encode_png(image)
    idat_start = data.index(b'IDAT') + 4
    idat_len = int.from_bytes(data[idat_start - 8:idat_start - 4], 'big')
    raw = zlib.decompress(data[idat_start:idat_start + idat_len])
    rows = np.frombuffer(raw, dtype=np.uint8).reshape(5, 1 + 21)
    assert (rows[:, 0] == 0).all()
    assert np.array_equal(rows[:, 1:].reshape(5, 7, 3), image)


def test_bad_grids_raise_clear_errors():
    with pytest.raises(CommsModelError, match='resolution'):
        GridSpec(0, 0, 0.0, 10, 10)
    with pytest.raises(CommsModelError, match='at least 1 x 1'):
        GridSpec(0, 0, 1.0, 0, 10)
    with pytest.raises(CommsModelError, match='max_cells'):
        GridSpec.covering([[0, 0], [1e5, 1e5]], resolution_m=1.0, margin_m=0.0)
    with pytest.raises(ValueError):
        encode_png(np.zeros((2, 2), dtype=np.uint8))


def test_covering_grid_spans_the_positions_plus_margin():
    grid = GridSpec.covering([[0, 0], [100, 50]], resolution_m=1.0, margin_m=10.0)
    assert (grid.origin_x_m, grid.origin_y_m, grid.width, grid.height) == (-10, -10, 120, 70)
