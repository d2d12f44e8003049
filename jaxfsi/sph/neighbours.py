"""Neighbour search with jax-md cell lists over fluid particles and wall anchors (DESIGN.md §3.1).

One Dense list covers both: fluid–fluid pairs and particle–anchor pairs, from which each particle's
candidate wall features are gathered into a fixed number of slots. Both have a capacity; overflow
is a traced flag carried into the state's error bits and cured by the host driver.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax_md import partition, space

from ..errors import ErrorBit, flag
from .types import FluidPhysics


def neighbor_fn(physics: FluidPhysics) -> partition.NeighborListFns:
    """jax-md's allocate/update pair for this scene's box and cutoff."""
    displacement, _ = space.free()
    return partition.neighbor_list(
        displacement,
        jnp.asarray(physics.box),
        r_cutoff=physics.cutoff,
        dr_threshold=physics.skin,
        capacity_multiplier=physics.capacity_multiplier,
        format=partition.Dense,
    )


def list_positions(physics: FluidPhysics, x_fluid, anchors):
    """Positions handed to the list: shifted into [0, box) and clipped there, because the cell
    list cannot hash points outside its box (escape is flagged separately)."""
    pts = x_fluid if anchors is None else jnp.concatenate([x_fluid, anchors.astype(x_fluid.dtype)])
    pts = pts - jnp.asarray(physics.origin, pts.dtype)
    upper = jnp.asarray(physics.box, pts.dtype) * (1.0 - 1e-6)
    return jnp.clip(pts, 0.0, upper)


def candidates(idx_fluid_rows, n_fluid: int, anchor_features, n_features: int, capacity: int):
    """Each asked-about particle's distinct wall features, from the anchors among its neighbours.

    Args:
        idx_fluid_rows: (R, K) neighbour indices into [fluid; anchors] of R particles (all of
            them, or only the near-wall rows; padding = list length).
        anchor_features: (A, M) feature ids per anchor, padded with ``n_features``.
    Returns:
        (R, capacity) feature ids padded with ``n_features``, and the CANDIDATE_OVERFLOW bit.
    """
    n_anchors = anchor_features.shape[0]
    a = idx_fluid_rows - n_fluid
    is_anchor = (a >= 0) & (a < n_anchors)
    feats = jnp.where(is_anchor[..., None], anchor_features[jnp.clip(a, 0, n_anchors - 1)], n_features)
    feats = feats.reshape(feats.shape[0], -1).astype(jnp.int32)
    # The distinct ids in increasing order, one minimum per slot: C passes over the row are much
    # cheaper than sorting it (a row holds every anchor slot times the ids each anchor names).
    out = []
    last = jnp.full((feats.shape[0], 1), -1, jnp.int32)
    for _ in range(capacity):
        last = jnp.min(jnp.where(feats > last, feats, n_features), axis=1, keepdims=True)
        out.append(last)
    overflow = jnp.any((feats > last) & (feats < n_features))
    return jnp.concatenate(out, axis=1), flag(overflow, ErrorBit.CANDIDATE_OVERFLOW)
