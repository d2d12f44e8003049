"""Cubic spline kernel (paper eq. 3) normalised in 2D and 3D.

The paper's "effective radius" ``h`` is the kernel's support radius (h = 2.4 dx in its Table 1), so
the smoothing length of the usual cubic spline is h/2.
"""

from __future__ import annotations

import math

import jax.numpy as jnp


def normalisation(dim: int, support: float) -> float:
    """σ such that ∫ W dV = 1 for the cubic spline of support radius ``support`` (m⁻ᵈⁱᵐ)."""
    hs = 0.5 * support
    if dim == 2:
        return 10.0 / (7.0 * math.pi * hs**2)
    if dim == 3:
        return 1.0 / (math.pi * hs**3)
    raise ValueError(f"dim must be 2 or 3, got {dim}")


def w(r, support: float, dim: int):
    """W(r) (m⁻ᵈⁱᵐ) at distance ``r`` ≥ 0 (m); zero beyond ``support``."""
    q = 2.0 * r / support
    core = 1.0 - 1.5 * q**2 + 0.75 * q**3
    rim = 0.25 * jnp.maximum(2.0 - q, 0.0) ** 3
    return normalisation(dim, support) * jnp.where(q < 1.0, core, rim)


def dw_dr(r, support: float, dim: int):
    """dW/dr (m⁻ᵈⁱᵐ⁻¹), ≤ 0, zero at r = 0 and beyond ``support``."""
    q = 2.0 * r / support
    core = -3.0 * q + 2.25 * q**2
    rim = -0.75 * jnp.maximum(2.0 - q, 0.0) ** 2
    return normalisation(dim, support) * (2.0 / support) * jnp.where(q < 1.0, core, rim)


def inner(a, b):
    """a·b along the last axis (broadcasting), written out component by component. Under ``vmap``
    ``jnp.dot`` of 3-vectors becomes a batched ``dot_general``, which XLA's CPU backend runs as an
    unfused matrix product of contraction length 3, and a ``sum`` is a reduction, which XLA does
    not fuse into the reduction that consumes it: the 3D mirror's 12 bound tests per triple were
    kept in memory (143 MB at 10k particles). Products and sums fuse into their consumer."""
    out = a[..., 0] * b[..., 0]
    for c in range(1, max(a.shape[-1], b.shape[-1])):
        out = out + a[..., c] * b[..., c]
    return out


def safe_norm(d):
    """|d| along the last axis and a distance safe to divide by (never 0), so that padded and self
    pairs carry no NaN into gradients (DESIGN.md §9)."""
    sq = inner(d, d)
    positive = sq > 0.0
    r = jnp.sqrt(jnp.where(positive, sq, 1.0))
    return jnp.where(positive, r, 0.0), jnp.where(positive, r, 1.0)
