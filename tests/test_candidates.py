"""Wall-feature candidates of each particle (``sph.neighbours.candidates``): the bit-set and the
minimum-pass forms give every row's distinct features in increasing order, as a direct count of
the anchors among its neighbours does, and flag the rows with more than the slots."""

import numpy as np
import pytest

from jaxfsi.sph import neighbours

N_FLUID, N_ANCHORS, PER_ANCHOR, WIDTH, ROWS = 40, 30, 7, 24, 50


def _case(n_features: int, seed: int):
    """Random neighbour rows over [fluid; anchors] (padding = list length) and anchor feature ids
    (padding = n_features), with ids past the first word of bits when n_features > 64."""
    rng = np.random.default_rng(seed)
    length = N_FLUID + N_ANCHORS
    idx = rng.integers(0, length + 1, size=(ROWS, WIDTH))
    feats = rng.integers(0, n_features, size=(N_ANCHORS, PER_ANCHOR))
    feats[rng.random(feats.shape) < 0.4] = n_features
    return idx, feats


def _direct(idx, feats, n_features, capacity):
    """Each row's sorted distinct ids, padded, and whether any row had more than ``capacity``."""
    out = np.full((len(idx), capacity), n_features)
    overflow = False
    for r, row in enumerate(idx):
        a = row[(row >= N_FLUID) & (row < N_FLUID + N_ANCHORS)] - N_FLUID
        ids = np.unique(feats[a])
        ids = ids[ids < n_features]
        out[r, :min(len(ids), capacity)] = ids[:capacity]
        overflow |= len(ids) > capacity
    return out, overflow


@pytest.mark.parametrize("n_features", [5, 63, 64, 65, 130])
@pytest.mark.parametrize("capacity", [3, 80])
def test_both_forms_match_a_direct_count(n_features, capacity):
    idx, feats = _case(n_features, seed=n_features + capacity)
    expected, overflow = _direct(idx, feats, n_features, capacity)
    assert overflow == (capacity == 3)  # the small capacity is exceeded, the large one is not
    for form in (neighbours._candidates_by_bits, neighbours._candidates_by_passes):
        cand, bit = form(idx, N_FLUID, feats, n_features, capacity)
        np.testing.assert_array_equal(np.asarray(cand), expected)
        assert bool(int(bit)) == overflow
    # The public entry takes the bit sets while the ids fit in fewer words than an anchor names.
    cand, _ = neighbours.candidates(idx, N_FLUID, feats, n_features, capacity)
    np.testing.assert_array_equal(np.asarray(cand), expected)


def test_3d_list_builds_and_traces_without_the_index_cast_warning():
    """jax-md scatters int64 candidate indices into its int32 list in 3D; the list's entries stay
    exact particle indices, and the warning JAX gives for the cast is not passed on to users."""
    import warnings

    import equinox as eqx

    import jaxfsi as jf
    from jaxfsi.sph import stage

    with warnings.catch_warnings():
        warnings.simplefilter("error", FutureWarning)
        physics, _, state = jf.build(jf.scenes.dam_break(dim=3, width=0.2, dx=0.05))
        nbrs, bit = eqx.filter_jit(stage.update_neighbours)(physics, state)
    n = physics.fluid.n_particles
    x = np.asarray(state.fluid.x)
    idx = np.asarray(nbrs.idx)
    assert int(bit) == 0
    # Every fluid pair within the cutoff is listed (the list's own contract, checked directly).
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    for i in range(n):
        near = set(np.nonzero((d[i] < physics.fluid.cutoff) & (np.arange(n) != i))[0].tolist())
        assert near <= set(idx[i].tolist())
