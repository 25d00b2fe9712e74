"""Procedural textures that are functions of world (surface) coordinates.

Because every texel is a function of where the surface point is, a feature seen from two
frames moves exactly as the geometry says. Each octave of the multi-scale noise fades out
once it is finer than the pixel footprint, a cheap prefilter that keeps distant surfaces from
aliasing (a real lens and sensor also average over the footprint).
"""

from __future__ import annotations

import numpy as np

_MASK = np.uint32(0xFFFFFFFF)


def _hash(ix: np.ndarray, iy: np.ndarray, seed: int) -> np.ndarray:
    """Integer lattice hash → floats in [0, 1). Written by hand: numpy has no hash noise."""
    x = ix.astype(np.int64).astype(np.uint32)
    y = iy.astype(np.int64).astype(np.uint32)
    h = (
        x * np.uint32(0x8DA6B343)
        ^ y * np.uint32(0xD8163841)
        ^ np.uint32(seed * 0x9E3779B1 & 0xFFFFFFFF)
    )
    h ^= h >> np.uint32(15)
    h *= np.uint32(0x2C1B3C6D)
    h ^= h >> np.uint32(12)
    h *= np.uint32(0x297A2D39)
    h ^= h >> np.uint32(15)
    return h.astype(np.float64) * (1.0 / 4294967296.0)


def value_noise(u: np.ndarray, v: np.ndarray, seed: int = 0) -> np.ndarray:
    """Smooth value noise in [0, 1) on a unit lattice (C¹, cubic fade)."""
    fu = np.floor(u)
    fv = np.floor(v)
    su = u - fu
    sv = v - fv
    su = su * su * (3.0 - 2.0 * su)
    sv = sv * sv * (3.0 - 2.0 * sv)
    iu = fu.astype(np.int64)
    iv = fv.astype(np.int64)
    n00 = _hash(iu, iv, seed)
    n10 = _hash(iu + 1, iv, seed)
    n01 = _hash(iu, iv + 1, seed)
    n11 = _hash(iu + 1, iv + 1, seed)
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
        Noise with mean 0.5; octaves finer than about two footprints blend to their mean.
    """
    total = np.zeros(np.broadcast_shapes(np.shape(u), np.shape(footprint)))
    norm = 0.0
    amplitude = 1.0
    size = scale
    for octave in range(octaves):
        weight = np.clip(size / (2.0 * footprint) - 0.5, 0.0, 1.0)
        if np.any(weight > 0):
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
