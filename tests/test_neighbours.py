"""The particles' neighbour list (``jaxfsi.sph.neighbours``) against a brute-force search: every
point of [particles; wall anchors] within cutoff + skin of a particle, itself excluded, and
nothing else; a rebuild only once a point has moved half the skin; a row too short is flagged."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfsi as jf
from jaxfsi.errors import ErrorBit
from jaxfsi.sph import neighbours, stage
from jaxfsi.walls.ierp import anchor_positions


def _points(physics, state, x):
    return neighbours.list_positions(physics.fluid, x, anchor_positions(state.walls))


def _brute_force_rows(physics, pts):
    """Each particle's set of point indices within cutoff + skin (exact, all pairs)."""
    p = np.asarray(pts)
    n, radius = physics.fluid.n_particles, physics.fluid.cutoff + physics.fluid.skin
    d_sq = np.sum((p[:n, None, :] - p[None, :, :]) ** 2, axis=-1)
    d_sq[np.arange(n), np.arange(n)] = np.inf
    return [set(np.flatnonzero(row < radius**2)) for row in d_sq]


def _rows(nbrs):
    idx = np.asarray(nbrs.idx)
    return [set(row[row < nbrs.n_points]) for row in idx]


SCENES = {
    "2D tank": lambda: jf.scenes.hydrostatic(depth=0.1, width=0.1, dx=0.01),
    # 0.06 m across is narrower than three cells of cutoff + skin (0.063 m): the cell grid is
    # widened to three there.
    "3D channel, narrow": lambda: jf.scenes.piston_bore(dim=3, breadth=0.06, depth=0.1, water_length=0.2,
                                                        length=0.4, dx=0.02, ramp_up=0.01, hold_until=0.01,
                                                        stop_at=0.02, t_end=0.01),
}


@pytest.mark.parametrize("name", SCENES)
def test_rows_hold_exactly_the_points_within_reach(name):
    scene = SCENES[name]()
    physics, _, state = jf.build(scene)
    dx = scene.fluid.dx
    # Moved by up to 0.4 dx per axis: more than half the skin in 2D and 3D, so the list rebuilds.
    x = state.fluid.x + 0.4 * dx * jax.random.uniform(jax.random.PRNGKey(0), state.fluid.x.shape,
                                                       minval=-1.0, maxval=1.0)
    pts = _points(physics, state, x)
    nbrs = neighbours.update(physics.fluid, state.nbrs, pts)
    assert not bool(nbrs.overflow)
    assert nbrs.idx.shape[0] == physics.fluid.n_particles and nbrs.n_points == pts.shape[0]
    assert _rows(nbrs) == _brute_force_rows(physics, pts)
    # A fresh allocation at the moved points holds the same rows.
    assert _rows(neighbours.allocate(physics.fluid, pts)) == _brute_force_rows(physics, pts)


def test_list_is_kept_until_a_point_moves_half_the_skin():
    physics, _, state = jf.build(SCENES["2D tank"]())
    half_skin = 0.5 * physics.fluid.skin
    pts = _points(physics, state, state.fluid.x)
    stale = pts.at[0, 0].add(0.9 * half_skin)
    kept = neighbours.update(physics.fluid, state.nbrs, stale)
    assert np.array_equal(np.asarray(kept.idx), np.asarray(state.nbrs.idx))
    assert np.array_equal(np.asarray(kept.reference), np.asarray(state.nbrs.reference))
    moved = pts.at[0, 0].add(1.1 * half_skin)
    rebuilt = neighbours.update(physics.fluid, state.nbrs, moved)
    assert np.array_equal(np.asarray(rebuilt.reference), np.asarray(moved))
    assert _rows(rebuilt) == _brute_force_rows(physics, moved)


def test_a_row_too_short_is_flagged():
    """Rows allocated on a dilated lattice are too short for the real one: the update flags it
    (``jf.run`` then re-allocates, ``tests/test_overflow.py``)."""
    physics, _, state = jf.build(SCENES["2D tank"]())
    x = state.fluid.x
    centre = jnp.mean(x, axis=0)
    sparse = neighbours.allocate(physics.fluid, _points(physics, state, centre + 1.6 * (x - centre)))
    # Push the reference far away so that the update rebuilds.
    sparse = eqx.tree_at(lambda nb: nb.reference, sparse, sparse.reference + 1.0)
    nbrs, bit = stage.update_neighbours(physics, eqx.tree_at(lambda s: s.nbrs, state, sparse))
    assert bool(nbrs.overflow) and int(bit) == ErrorBit.NEIGHBOUR_OVERFLOW
