"""Procedural textures that are functions of world (surface) coordinates.

Because every texel is a function of where the surface point is, a feature seen from two
frames moves exactly as the geometry says. Each octave of the multi-scale noise fades out
once it is finer than the pixel footprint, a cheap prefilter that keeps distant surfaces from
aliasing (a real lens and sensor also average over the footprint).
"""

from __future__ import annotations

import functools

import numpy as np

TABLE_SIZE = 1024  # lattice cells per side of the shared random table (power of two)


@functools.lru_cache(maxsize=1)
def _table() -> np.ndarray:
    """The random lattice values, ``(TABLE_SIZE + 1)²`` float32 with a wrapped border.

    A fixed table (its own seed, independent of any simulation seed) replaces a per-point
    integer hash: four gathers per octave are several times cheaper than hashing, and the
    pattern repeats only every 1024 lattice cells.
    """
    values = np.random.default_rng(20240613).random((TABLE_SIZE, TABLE_SIZE), dtype=np.float32)
    return np.pad(values, ((0, 1), (0, 1)), mode="wrap")


def _offset(seed: int) -> tuple[float, float]:
    """Lattice offset selecting an independent-looking region of the table for ``seed``."""
    golden = 0.6180339887498949
    return (
        (seed * golden % 1.0) * TABLE_SIZE,
        ((seed * golden * golden + 0.5) % 1.0) * TABLE_SIZE,
    )


def value_noise(u: np.ndarray, v: np.ndarray, seed: int = 0) -> np.ndarray:
    """Smooth value noise in [0, 1) on a unit lattice (C¹, cubic fade), float32."""
    table = _table()
    du, dv = _offset(seed)
    u = np.asarray(u, dtype=np.float64) + du
    v = np.asarray(v, dtype=np.float64) + dv
    fu = np.floor(u)
    fv = np.floor(v)
    su = (u - fu).astype(np.float32)
    sv = (v - fv).astype(np.float32)
    su = su * su * (3.0 - 2.0 * su)
    sv = sv * sv * (3.0 - 2.0 * sv)
    mask = TABLE_SIZE - 1
    iu = fu.astype(np.int64) & mask
    iv = fv.astype(np.int64) & mask
    flat = table.reshape(-1)
    index = iu * (TABLE_SIZE + 1) + iv
    n00 = flat.take(index)
    n01 = flat.take(index + 1)
    n10 = flat.take(index + (TABLE_SIZE + 1))
    n11 = flat.take(index + (TABLE_SIZE + 2))
    top = n00 + (n10 - n00) * su
    bottom = n01 + (n11 - n01) * su
    return top + (bottom - top) * sv


def fbm(
    u: np.ndarray,
    v: np.ndarray,
    footprint: np.ndarray,
    scale: float,
    octaves: int,
    seed: int = 0,
    gain: float = 0.6,
) -> np.ndarray:
    """Multi-scale noise in [0, 1] of surface coordinates ``(u, v)`` in metres.

    Args:
        u, v: surface coordinates (m), any matching shapes.
        footprint: the pixel footprint on the surface (m), broadcastable to ``u``.
        scale: the coarsest feature size (m); octave ``i`` has size ``scale / 2**i``.
        octaves: number of octaves.
        seed: selects an independent noise pattern.
        gain: amplitude ratio between successive octaves.

    Returns:
        Noise with mean 0.5; an octave fades out between 4 and 2 footprints (below the
        sampling limit it would only alias).
    """
    total = np.zeros(np.broadcast_shapes(np.shape(u), np.shape(footprint)), dtype=np.float32)
    norm = 0.0
    amplitude = 1.0
    size = scale
    for octave in range(octaves):
        weight = np.clip(size / (2.0 * footprint) - 1.0, 0.0, 1.0).astype(np.float32)
        if weight.max(initial=0.0) > 0:
            noise = value_noise(u / size, v / size, seed * 131 + octave)
            total += amplitude * (0.5 + weight * (noise - 0.5))
        else:
            total += amplitude * 0.5
        norm += amplitude
        amplitude *= gain
        size *= 0.5
    return total / norm


def band(distance: np.ndarray, half_width: float, footprint: np.ndarray) -> np.ndarray:
    """Anti-aliased coverage in [0, 1] of a stripe ``|distance| < half_width`` (m)."""
    return np.clip((half_width - np.abs(distance)) / np.maximum(footprint, 1e-3) + 0.5, 0.0, 1.0)


def grid_lines(
    coord: np.ndarray, period: float, half_width: float, footprint: np.ndarray
) -> np.ndarray:
    """Coverage of periodic lines (tile seams, window frames) along one coordinate."""
    offset = coord - period * np.round(coord / period)
    return band(offset, half_width, footprint) * np.clip(period / (4.0 * footprint), 0.0, 1.0)
