"""The PPE operator is symmetric, CG converges and its gradient is implicit."""

import jax
import jax.numpy as jnp
import numpy as np

import jaxfsi as jf
from jaxfsi.sph import isph, stage
from jaxfsi.sph.pairs import fluid_pairs, near_wall_rows, wall_pairs
from jaxfsi.sph import neighbours
from jaxfsi.walls import ierp


def _operator():
    scene = jf.scenes.hydrostatic(depth=0.15, width=0.2, dx=0.01)
    physics, model, state = jf.build(scene)
    # Jiggle the lattice so that no symmetry of the grid hides an asymmetric operator.
    x = state.fluid.x + 0.002 * jax.random.uniform(jax.random.PRNGKey(0), state.fluid.x.shape, minval=-1, maxval=1)
    state = jax.tree.map(lambda a: a, state)
    import equinox as eqx
    state = eqx.tree_at(lambda s: s.fluid.x, state, x)
    nbrs, _ = stage.update_neighbours(physics, state)
    n = physics.fluid.n_particles
    idx = nbrs.idx[:n]
    fp, _ = fluid_pairs(x, state.fluid.mask, idx, physics.fluid.support, model.fluid.volume)
    feats = ierp.features(physics.walls, state.walls)
    cand, _ = neighbours.candidates(idx, n, state.walls.anchor_features, physics.walls.n_features, 8)
    rows, too_many = near_wall_rows(cand, state.fluid.mask, physics.walls.n_features, n)
    assert not too_many
    wp, _ = wall_pairs(x, state.fluid.v, state.fluid.mask, fp, feats, cand, rows,
                       physics.fluid.support, model.fluid.volume, model.gravity, model.dt)
    coef = isph.ppe_coefficients(fp, wp)
    return coef, fp.j, n


def test_operator_symmetric():
    coef, j, n = _operator()
    a = np.zeros((n, n))
    np.add.at(a, (np.repeat(np.arange(n), j.shape[1]), np.asarray(j).reshape(-1)), -np.asarray(coef).reshape(-1))
    a[np.arange(n), np.arange(n)] += np.asarray(coef).sum(axis=1)
    rng = np.random.default_rng(0)
    u, w = rng.normal(size=n), rng.normal(size=n)
    scale = np.abs(a).max() * np.linalg.norm(u) * np.linalg.norm(w)
    assert abs(u @ a @ w - w @ a @ u) / scale < 1e-12


def test_cg_converges_and_differentiates():
    coef, j, n = _operator()
    deficit = jnp.full((n,), 1.0e3)
    padding = jnp.zeros((n,), bool)
    rhs = jnp.asarray(np.random.default_rng(1).normal(size=n)) * 1e4

    def solve(scale):
        p, k, res = isph.solve_pressure(scale * rhs, coef, j, deficit, padding, jnp.zeros(n), tol=1e-10, maxiter=1000)
        return p, k, res

    p, k, res = solve(1.0)
    assert 0 < int(k) < 1000 and float(res) <= 1e-10
    # d p / d scale = p (linear): reverse mode through custom_linear_solve.
    g = jax.grad(lambda s: jnp.sum(solve(s)[0] ** 2) / 2)(1.0)
    assert abs(float(g) / float(jnp.sum(p**2)) - 1.0) < 1e-6
