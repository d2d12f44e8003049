"""Neighbour search with jax-md cell lists over fluid particles and wall anchors (DESIGN.md §3.1).

One list of fluid rows covers both: fluid–fluid pairs and particle–anchor pairs, from which each
particle's candidate wall features are gathered into a fixed number of slots. Both have a
capacity; overflow is a traced flag carried into the state's error bits and cured by the host
driver.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax_md import partition

from ..errors import ErrorBit, flag
from .types import FluidPhysics


class NeighbourList(eqx.Module):
    """The fluid particles' neighbours among all the list's points, [fluid; wall anchors].

    Only the fluid rows are built: an anchor's own neighbours are never used, and in a channel
    the anchors of its walls outnumber the particles (the 3D piston bore: 5,112 anchors and 750
    particles), so jax-md's Dense list over every point spent most of its time on rows nobody
    reads. The points are hashed by jax-md's cell list; each particle's row gathers the 3^dim
    cells round its own, one cell offset at a time, so that the candidates of only one offset
    are held at once.

    Attributes:
        idx: (particles, max_occupancy) point indices within cutoff + skin of each particle at the
            last rebuild, in increasing cell-offset order, padded with ``n_points``.
        reference: (n_points, dim) the points at the last rebuild (m).
        overflow: a cell or a row held more than its capacity at some rebuild since allocation.
        n_points: the list's length, particles plus anchors (the padding index).
        max_occupancy: slots per row.
        cell_list_capacity: slots per cell of the cell list.
    """

    idx: jax.Array
    reference: jax.Array
    overflow: jax.Array
    n_points: int = eqx.field(static=True)
    max_occupancy: int = eqx.field(static=True)
    cell_list_capacity: int = eqx.field(static=True)


def _cell_list(physics: FluidPhysics) -> partition.CellListFns:
    """jax-md's cell list over the list's box with cells at least cutoff + skin wide. A box
    narrower than three cells in some direction is widened to three there: jax-md needs three,
    and the extra cells stay empty (the points lie in the box)."""
    radius = physics.cutoff + physics.skin
    box = np.maximum(np.asarray(physics.box, float), 3.0 * radius)
    return partition.cell_list(box, radius, physics.capacity_multiplier)


def _rows(physics: FluidPhysics, pts, cells: partition.CellList, max_occupancy: int):
    """The fluid rows from the hashed points: (idx, most neighbours any row has)."""
    n, n_points, dim = physics.n_particles, pts.shape[0], pts.shape[1]
    radius_sq = (physics.cutoff + physics.skin) ** 2
    capacity = cells.id_buffer.shape[dim]
    per_side = np.asarray(cells.id_buffer.shape[:dim][::-1])  # cells along x, y(, z)
    hash_of = np.cumprod(np.concatenate([[1], per_side[:-1]]))
    cell_ids = cells.id_buffer.reshape(-1, capacity)
    cell_pos = cells.position_buffer.reshape(-1, capacity, dim)
    own_cell = cells.particle_cell_id[:n]
    x = pts[:n]
    me = jnp.arange(n, dtype=jnp.int32)[:, None]
    rows = jnp.broadcast_to(me, (n, capacity))

    def one_offset(carry, shift):
        idx, count = carry
        flat = jnp.sum(jnp.mod(own_cell + shift, per_side) * hash_of, axis=1)
        ids = cell_ids[flat]  # (n, capacity)
        d_sq = jnp.sum((cell_pos[flat] - x[:, None, :]) ** 2, axis=-1)
        keep = (d_sq < radius_sq) & (ids < n_points) & (ids != me)
        slot = count[:, None] + jnp.cumsum(keep, axis=1, dtype=jnp.int32) - 1
        idx = idx.at[rows, jnp.where(keep, slot, max_occupancy)].set(ids, mode="drop")
        return (idx, count + jnp.sum(keep, axis=1, dtype=jnp.int32)), None

    shifts = np.stack(np.meshgrid(*[[-1, 0, 1]] * dim, indexing="ij"), -1).reshape(-1, dim)
    start = (jnp.full((n, max_occupancy), n_points, jnp.int32), jnp.zeros(n, jnp.int32))
    (idx, count), _ = lax.scan(one_offset, start, jnp.asarray(shifts, jnp.int32))
    return idx, jnp.max(count)


def allocate(physics: FluidPhysics, pts, *, extra_capacity: int = 0) -> NeighbourList:
    """A fresh list for the points ``pts`` (host side, not jittable): cells and rows sized for
    them times ``capacity_multiplier``, plus ``extra_capacity`` slots each. The rows are counted
    first and then built at the width chosen: built as wide as 3^dim cells can fill (27 cells'
    capacity in 3D, some 3,000 slots where wall anchors crowd a cell), the list of 40k particles
    took 0.9 GB to make and a fifth of it to keep."""
    cells = _cell_list(physics).allocate(pts, extra_capacity=extra_capacity)
    dim = pts.shape[1]
    widest = 3**dim * cells.id_buffer.shape[dim]
    _, most = _rows(physics, pts, cells, 0)
    max_occupancy = min(int(int(most) * physics.capacity_multiplier) + extra_capacity, widest,
                        pts.shape[0] - 1)
    idx, _ = _rows(physics, pts, cells, max_occupancy)
    return NeighbourList(idx=idx, reference=pts, overflow=jnp.asarray(bool(cells.did_buffer_overflow)),
                         n_points=pts.shape[0], max_occupancy=max_occupancy,
                         cell_list_capacity=cells.id_buffer.shape[dim])


def widened(nbrs: NeighbourList, max_occupancy: int, cell_list_capacity: int) -> NeighbourList:
    """``nbrs`` with rows of ``max_occupancy`` slots (its own padded with ``n_points``) and
    cells of ``cell_list_capacity`` slots at its next rebuild, both at least its own: the same
    neighbours in a list of a batch's common shape."""
    extra = max_occupancy - nbrs.max_occupancy
    if extra < 0 or cell_list_capacity < nbrs.cell_list_capacity:
        raise ValueError(f"widened: {max_occupancy} slots and cells of {cell_list_capacity} are "
                         f"narrower than the list's {nbrs.max_occupancy} and {nbrs.cell_list_capacity}")
    idx = jnp.pad(nbrs.idx, ((0, 0), (0, extra)), constant_values=nbrs.n_points)
    return dataclasses.replace(nbrs, idx=idx, max_occupancy=max_occupancy,
                               cell_list_capacity=cell_list_capacity)


#: The ``vmap`` axis name of a sweep's members (:func:`jaxfsi.sweep`).
MEMBERS_AXIS = "members"


def any_member(flag):
    """``flag`` OR-ed over a sweep's members where the code runs under their ``vmap`` axis
    (:data:`MEMBERS_AXIS`), else ``flag``. A ``lax.cond`` whose predicate differs between
    members becomes a ``select`` that runs both branches for all of them at every step; with
    one predicate for the batch it stays a branch. (Checked when traced: psum raises NameError
    outside the axis.)"""
    try:
        return lax.psum(flag.astype(jnp.int32), MEMBERS_AXIS) > 0
    except NameError:
        return flag


def update(physics: FluidPhysics, nbrs: NeighbourList, pts) -> NeighbourList:
    """The list ``nbrs`` brought up to the points ``pts`` (traceable): rebuilt at its capacities
    once any point has moved half the skin since the last rebuild, as is otherwise. In a sweep
    every member's list is rebuilt when any member's is due (:func:`any_member`): a list rebuilt
    early holds the same pairs, in the order of the new positions' cells."""

    def rebuild(_):
        cells = _cell_list(physics).update(pts, nbrs.cell_list_capacity)
        idx, most = _rows(physics, pts, cells, nbrs.max_occupancy)
        overflow = nbrs.overflow | cells.did_buffer_overflow | (most > nbrs.max_occupancy)
        return idx, pts, overflow

    moved_sq = jnp.max(jnp.sum((pts - nbrs.reference) ** 2, axis=1))
    idx, reference, overflow = lax.cond(any_member(moved_sq > (0.5 * physics.skin) ** 2), rebuild,
                                        lambda _: (nbrs.idx, nbrs.reference, nbrs.overflow), None)
    return dataclasses.replace(nbrs, idx=idx, reference=reference, overflow=overflow)


def list_positions(physics: FluidPhysics, x_fluid, anchors):
    """Positions handed to the list: shifted into [0, box) and clipped there, because the cell
    list cannot hash points outside its box (escape is flagged separately)."""
    pts = x_fluid if anchors is None else jnp.concatenate([x_fluid, anchors.astype(x_fluid.dtype)])
    pts = pts - jnp.asarray(physics.origin, pts.dtype)
    upper = jnp.asarray(physics.box, pts.dtype) * (1.0 - 1e-6)
    return jnp.clip(pts, 0.0, upper)


#: Bits per word of the candidate feature sets (:func:`candidates`).
WORD_BITS = 64


def candidates(idx_fluid_rows, n_fluid: int, anchor_features, n_features: int, capacity: int):
    """Each asked-about particle's distinct wall features, from the anchors among its neighbours.

    Args:
        idx_fluid_rows: (R, K) neighbour indices into [fluid; anchors] of R particles (all of
            them, or only the near-wall rows; padding = list length).
        anchor_features: (A, M) feature ids per anchor, padded with ``n_features``.
    Returns:
        (R, capacity) feature ids in increasing order, padded with ``n_features``, and the
        CANDIDATE_OVERFLOW bit.

    Where the features fit in fewer words of WORD_BITS than an anchor names features (M), each
    anchor's features are a bit set, a row's the OR of its anchors' (:func:`_candidates_by_bits`),
    read off lowest bit first: K·W words per row instead of the K·M ids that the C minimum
    passes of :func:`_candidates_by_passes` read C times each (in the 3D dam break, 1 word against
    7 ids). Many features (a coupled scene's member surfaces) take the passes, whose cost does not
    grow with the feature count. Both give the same slots.
    """
    words = -(-n_features // WORD_BITS)
    if words < anchor_features.shape[1]:
        return _candidates_by_bits(idx_fluid_rows, n_fluid, anchor_features, n_features, capacity)
    return _candidates_by_passes(idx_fluid_rows, n_fluid, anchor_features, n_features, capacity)


def _candidates_by_passes(idx_fluid_rows, n_fluid: int, anchor_features, n_features: int,
                          capacity: int):
    """:func:`candidates` by C minimum passes over every id of every anchor of the row."""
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


def _bit_or(x, axis: int):
    return lax.reduce(x, np.uint64(0), lax.bitwise_or, (axis,))


def _candidates_by_bits(idx_fluid_rows, n_fluid: int, anchor_features, n_features: int,
                        capacity: int):
    """:func:`candidates` from bit sets of W = ⌈F / WORD_BITS⌉ words per anchor and per row."""
    n_anchors = anchor_features.shape[0]
    n_words = -(-n_features // WORD_BITS)
    f = anchor_features.astype(jnp.int32)
    named = f < n_features  # the padding id sets no bit
    bit = jnp.where(named, jnp.left_shift(jnp.uint64(1), (f % WORD_BITS).astype(jnp.uint64)),
                    jnp.uint64(0))
    in_word = (f // WORD_BITS)[..., None] == jnp.arange(n_words)  # (A, M, W)
    anchor_bits = _bit_or(jnp.where(in_word, bit[..., None], jnp.uint64(0)), 1)  # (A, W)
    # A row slot that is not an anchor reads the empty set appended at index A.
    anchor_bits = jnp.concatenate([anchor_bits, jnp.zeros((1, n_words), jnp.uint64)])
    a = idx_fluid_rows - n_fluid
    a = jnp.where((a >= 0) & (a < n_anchors), a, n_anchors)
    row_bits = _bit_or(anchor_bits[a], 1)  # (R, W)

    out = []
    for _ in range(capacity):
        has = row_bits != 0
        word = jnp.argmax(has, axis=1)  # the first word with a bit left
        value = jnp.take_along_axis(row_bits, word[:, None], axis=1)[:, 0]
        lowest = value & (~value + jnp.uint64(1))
        index = lax.population_count(lowest - jnp.uint64(1)).astype(jnp.int32)
        out.append(jnp.where(jnp.any(has, axis=1), word.astype(jnp.int32) * WORD_BITS + index,
                             n_features))
        row_bits = jnp.where(jnp.arange(n_words) == word[:, None], row_bits ^ lowest[:, None],
                             row_bits)
    overflow = jnp.any(row_bits != 0)
    return jnp.stack(out, axis=1), flag(overflow, ErrorBit.CANDIDATE_OVERFLOW)
