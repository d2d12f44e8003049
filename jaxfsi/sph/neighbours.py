"""Neighbour search over fluid particles and wall anchors with a sorted cell list (DESIGN.md §3.1).

One Dense list covers both: fluid–fluid pairs and particle–anchor pairs, from which each particle's
candidate wall features are gathered into a fixed number of slots. Both have a capacity; overflow
is a traced flag carried into the state's error bits and cured by the host driver.

The cell list holds the points sorted by cell, with each cell's start and count: no per-cell
buffer, so a tall domain's empty cells cost two integers each. The candidates of a particle (every
point of the 3ᵈ cells around its own, up to the cell capacity each) are filtered by distance and
packed into the list's width a block of particles at a time, so that the candidates — in 3D some
two thousand per particle, with their positions 50 kB — are never held for all particles at once
(they were 3.7 GB of the 3D dam break's peak at 39k particles with jax-md's Dense cell list).
"""

from __future__ import annotations

import itertools
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from ..errors import ErrorBit, flag
from .pairs import in_blocks
from .types import FluidPhysics

#: Bytes each candidate of the list (a point of a cell around a particle) holds while it is
#: screened: its index, its position, its separation and squared distance, its packed slot.
CANDIDATE_BYTES = 64


class CellGrid(NamedTuple):
    """The static geometry of a list.

    Attributes:
        cells: (dim,) cells per side; each at least the list's cutoff wide.
        width: (dim,) cell width (m).
        cutoff: list cutoff: support reach plus the skin (m).
        threshold: displacement since the last build (m) beyond which the list is rebuilt: half
            the skin, so that no pair can have come within the support unseen.
        n_rows: points that get a row of neighbours (the fluid particles, listed first); the
            anchors' rows are padding (nothing asks for an anchor's neighbours).
    """

    cells: tuple[int, ...]
    width: tuple[float, ...]
    cutoff: float
    threshold: float
    n_rows: int


class NeighbourList(eqx.Module):
    """The neighbours within ``grid.cutoff`` of every fluid particle, among fluid particles and
    anchors.

    Attributes:
        idx: (M, K) neighbour indices into the M listed points (padding = M), self excluded; rows
            past ``grid.n_rows`` (the anchors') are all padding.
        reference_position: (M, dim) the points at the last build (m).
        overflow: a row had more than K neighbours or a cell more than the cell capacity.
        max_occupancy: K, the list's width.
        cell_list_capacity: points screened per cell.
        grid: the cell geometry.
    """

    idx: Int[Array, "m k"]
    reference_position: Float[Array, "m d"]
    overflow: Bool[Array, ""]
    max_occupancy: int = eqx.field(static=True)
    cell_list_capacity: int = eqx.field(static=True)
    grid: CellGrid = eqx.field(static=True)

    @property
    def did_buffer_overflow(self):
        return self.overflow

    def update(self, position):
        """The list for ``position`` (M, dim): rebuilt when some point moved farther than
        ``grid.threshold`` since the last build, else this one (traceable)."""
        moved = jnp.any(jnp.sum((position - self.reference_position) ** 2, axis=1)
                        > self.grid.threshold**2)
        return jax.lax.cond(moved, lambda: _rebuilt(self, position), lambda: self)


def grid_for(physics: FluidPhysics) -> CellGrid:
    """Cells at least the cutoff plus the skin wide over this scene's box."""
    cutoff = physics.cutoff + physics.skin
    box = np.asarray(physics.box, float)
    cells = np.maximum(np.floor(box / cutoff), 1).astype(int)
    return CellGrid(cells=tuple(int(c) for c in cells), width=tuple(float(w) for w in box / cells),
                    cutoff=float(cutoff), threshold=0.5 * physics.skin, n_rows=physics.n_particles)


def _cells(grid: CellGrid, pts):
    """Each point's cell coordinates, the points sorted by cell, and each cell's start in that
    order and count."""
    cells = jnp.asarray(grid.cells, jnp.int32)
    coord = jnp.clip(jnp.floor(pts / jnp.asarray(grid.width, pts.dtype)).astype(jnp.int32), 0,
                     cells - 1)
    flat = _flat(grid, coord)
    order = jnp.argsort(flat).astype(jnp.int32)
    count = jnp.zeros(int(np.prod(grid.cells)), jnp.int32).at[flat].add(1)
    start = jnp.cumsum(count) - count
    return coord, order, start, count


def _flat(grid: CellGrid, coord):
    strides = np.cumprod((1,) + grid.cells[:-1])
    return jnp.sum(coord * jnp.asarray(strides, jnp.int32), axis=-1)


def _row_candidates(grid: CellGrid, pts, cell_data, capacity: int, i):
    """Point i's neighbours within the cutoff, as a (3ᵈ · capacity,) mask over candidate indices."""
    coord, order, start, count = cell_data
    offsets = np.array(list(itertools.product((-1, 0, 1), repeat=len(grid.cells))), np.int32)
    c = coord[i] + offsets
    inside = jnp.all((c >= 0) & (c < jnp.asarray(grid.cells, jnp.int32)), axis=1)
    cell = _flat(grid, jnp.clip(c, 0, jnp.asarray(grid.cells, jnp.int32) - 1))
    slot = jnp.arange(capacity, dtype=jnp.int32)
    present = slot < jnp.where(inside, count[cell], 0)[:, None]
    j = order[jnp.clip(start[cell][:, None] + slot, 0, pts.shape[0] - 1)].reshape(-1)
    d = pts[j] - pts[i]
    near = present.reshape(-1) & (jnp.sum(d * d, axis=1) < grid.cutoff**2) & (j != i)
    return j, near


def _blocked(fn, n_rows: int, capacity: int, dim: int):
    """``fn`` over rows 0..n_rows−1, a block of rows at a time (:func:`pairs.in_blocks`)."""
    return in_blocks(fn, jnp.arange(n_rows, dtype=jnp.int32), 3**dim * capacity * CANDIDATE_BYTES)


def _occupancy(grid: CellGrid, pts, capacity: int):
    """The most neighbours of any row, and the most points in any cell."""
    data = _cells(grid, pts)
    counts = _blocked(lambda i: jnp.sum(_row_candidates(grid, pts, data, capacity, i)[1]),
                      grid.n_rows, capacity, len(grid.cells))
    return jnp.max(counts, initial=0), jnp.max(data[3])


def _build(grid: CellGrid, pts, capacity: int, width: int):
    """(M, width) neighbour indices (padding = M) and whether a row or a cell overflowed."""
    m = pts.shape[0]
    data = _cells(grid, pts)

    def row(i):
        j, near = _row_candidates(grid, pts, data, capacity, i)
        slot = jnp.where(near, jnp.cumsum(near, dtype=jnp.int32) - 1, width)
        packed = jnp.full((width,), m, jnp.int32).at[slot].set(j, mode="drop")
        return packed, jnp.sum(near)

    packed, counts = _blocked(row, grid.n_rows, capacity, len(grid.cells))
    idx = jnp.concatenate([packed, jnp.full((m - grid.n_rows, width), m, jnp.int32)])
    overflow = (jnp.max(counts, initial=0) > width) | (jnp.max(data[3]) > capacity)
    return idx, overflow


_build_jit = jax.jit(_build, static_argnums=(0, 2, 3))
_occupancy_jit = jax.jit(_occupancy, static_argnums=(0, 2))


def _rebuilt(nbrs: NeighbourList, position) -> NeighbourList:
    idx, overflow = _build(nbrs.grid, position, nbrs.cell_list_capacity, nbrs.max_occupancy)
    return NeighbourList(idx=idx, reference_position=position, overflow=nbrs.overflow | overflow,
                         max_occupancy=nbrs.max_occupancy,
                         cell_list_capacity=nbrs.cell_list_capacity, grid=nbrs.grid)


def allocate(physics: FluidPhysics, pts, *, extra_capacity: int = 0) -> NeighbourList:
    """A list sized for ``pts`` (host side, not jittable): the cell capacity and the width are the
    measured most points in a cell and most neighbours of a particle times
    ``physics.capacity_multiplier``, plus ``extra_capacity`` each."""
    grid = grid_for(physics)
    m = pts.shape[0]
    flat = np.asarray(_flat(grid, _cells(grid, pts)[0]))
    capacity = int(np.bincount(flat).max() * physics.capacity_multiplier) + extra_capacity
    occupancy, _ = _occupancy_jit(grid, pts, capacity)
    width = min(int(int(occupancy) * physics.capacity_multiplier) + extra_capacity, m - 1)
    idx, overflow = _build_jit(grid, pts, capacity, max(width, 1))
    return NeighbourList(idx=idx, reference_position=pts, overflow=overflow,
                         max_occupancy=max(width, 1), cell_list_capacity=capacity, grid=grid)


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

    def row(idx):
        a = idx - n_fluid
        is_anchor = (a >= 0) & (a < n_anchors)
        feats = jnp.where(is_anchor[:, None], anchor_features[jnp.clip(a, 0, n_anchors - 1)],
                          n_features).reshape(-1).astype(jnp.int32)
        # The distinct ids in increasing order, one minimum per slot: C passes over the row are
        # much cheaper than sorting it (a row holds every anchor slot times the ids each names).
        out = []
        last = jnp.asarray(-1, jnp.int32)
        for _ in range(capacity):
            last = jnp.min(jnp.where(feats > last, feats, n_features))
            out.append(last)
        return jnp.stack(out), jnp.any((feats > last) & (feats < n_features))

    # A row's ids (K · M of them, 4 bytes) live through the C passes, with a mask each pass.
    row_bytes = 8 * idx_fluid_rows.shape[1] * anchor_features.shape[1]
    cand, overflow = in_blocks(row, idx_fluid_rows, row_bytes)
    return cand, flag(jnp.any(overflow), ErrorBit.CANDIDATE_OVERFLOW)
