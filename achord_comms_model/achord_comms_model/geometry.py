"""Position checks shared by every core: one place decides what a usable position is."""

from __future__ import annotations

from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from achord_comms_model.errors import InvalidPositionError

Position = tuple[float, float, float]


def as_position(value: Sequence[float], *, what: str = 'position') -> Position:
    """Return a finite (x, y, z) in metres; 2-D input gets z = 0."""
    coords = [float(c) for c in value]
    if len(coords) == 2:
        coords.append(0.0)
    if len(coords) != 3:
        raise InvalidPositionError(f'{what} has {len(coords)} coordinates, expected 2 or 3')
    if not all(np.isfinite(coords)):
        raise InvalidPositionError(f'{what} = {tuple(coords)} is not finite (NaN or inf)')
    return (coords[0], coords[1], coords[2])


def as_positions(values: ArrayLike, *, what: str = 'positions') -> NDArray[np.float64]:
    """Return an (n, 3) float array of finite positions; (n, 2) input gets z = 0."""
    array = np.asarray(values, dtype=np.float64)
    if array.ndim == 1 and array.size in (2, 3):
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] not in (2, 3):
        raise InvalidPositionError(f'{what} have shape {array.shape}, expected (n, 2) or (n, 3)')
    if array.shape[1] == 2:
        array = np.hstack([array, np.zeros((array.shape[0], 1))])
    bad = ~np.isfinite(array).all(axis=1)
    if bad.any():
        index = int(np.flatnonzero(bad)[0])
        raise InvalidPositionError(
            f'{what}[{index}] = {tuple(array[index])} is not finite (NaN or inf); '
            f'{int(bad.sum())} of {len(array)} rows are bad')
    return array


def distance(a: Position, b: Position) -> float:
    """Return the Euclidean distance between two positions, in metres."""
    return float(np.sqrt(sum((p - q) ** 2 for p, q in zip(a, b))))
