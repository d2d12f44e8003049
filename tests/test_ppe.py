"""The PPE operator is symmetric, CG converges with either preconditioner, the two-level one is
exact algebra (E = Zᵀ A Z, M⁻¹ symmetric) and cuts the iterations, and the gradient is implicit."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfsi as jf
from jaxfsi.sph import coarse, isph, stage
from jaxfsi.sph.pairs import fluid_pairs, wall_pairs
from jaxfsi.walls import ierp


def _operator():
    scene = jf.scenes.hydrostatic(depth=0.15, width=0.2, dx=0.01)
    physics, model, state = jf.build(scene)
    # Jiggle the lattice so that no symmetry of the grid hides an asymmetric operator.
    x = state.fluid.x + 0.002 * jax.random.uniform(jax.random.PRNGKey(0), state.fluid.x.shape, minval=-1, maxval=1)
    state = eqx.tree_at(lambda s: s.fluid.x, state, x)
    nbrs, _ = stage.update_neighbours(physics, state)
    n = physics.fluid.n_particles
    idx = nbrs.idx
    fp, _ = fluid_pairs(x, state.fluid.mask, idx, physics.fluid.support, model.fluid.volume)
    feats = ierp.features(physics.walls, state.walls)
    _, _, links, bits = stage.near_wall_links(idx, nbrs.n_points, state.fluid.mask,
                                              state.walls.anchor_features,
                                              physics.walls.n_features, n_rows=n, n_slots=8,
                                              n_links=8 * n)
    assert int(bits) == 0
    wp, _, _ = wall_pairs(x, state.fluid.v, state.fluid.mask, fp, feats, links,
                       physics.fluid.support, model.fluid.volume, model.gravity, model.dt)
    coef = isph.ppe_coefficients(fp, wp)
    return coef, fp.j, n, x


def _dense(coef, j, deficit):
    n = coef.shape[0]
    a = np.zeros((n, n))
    np.add.at(a, (np.repeat(np.arange(n), j.shape[1]), np.asarray(j).reshape(-1)), -np.asarray(coef).reshape(-1))
    a[np.arange(n), np.arange(n)] += np.asarray(coef).sum(axis=1) + np.asarray(deficit)
    return a


def test_operator_symmetric():
    coef, j, n, _ = _operator()
    a = _dense(coef, j, np.zeros(n))
    rng = np.random.default_rng(0)
    u, w = rng.normal(size=n), rng.normal(size=n)
    scale = np.abs(a).max() * np.linalg.norm(u) * np.linalg.norm(w)
    assert abs(u @ a @ w - w @ a @ u) / scale < 1e-12


def test_two_level_preconditioner_is_exact_algebra():
    """E equals Zᵀ A Z built densely, and ⟨M⁻¹u, w⟩ = ⟨u, M⁻¹w⟩ with ⟨M⁻¹u, u⟩ > 0 (CG's
    requirement); aggregates are of equal size and spatially compact."""
    coef, j, n, x = _operator()
    deficit = jnp.asarray(np.random.default_rng(2).uniform(0, 1e3, n))
    live = jnp.ones(n, bool)
    n_coarse = 12
    agg = coarse.aggregates(x, live, n_coarse)
    sizes = np.bincount(np.asarray(agg), minlength=n_coarse)
    assert sizes.max() - sizes[sizes > 0].min() <= sizes.max() - (n - sizes.max() * (n_coarse - 1))
    # Compact: an aggregate's extent is a few times its particles' own side, not the tank's.
    xs = np.asarray(x)
    extent = max(np.ptp(xs[np.asarray(agg) == a], axis=0).max() for a in range(n_coarse))
    assert extent < 0.6 * np.ptp(xs, axis=0).max()

    a = _dense(coef, j, deficit)
    z = np.eye(n_coarse)[np.asarray(agg)]
    e = np.asarray(coarse.galerkin(coef, j, deficit, agg, n_coarse))
    assert np.abs(e - z.T @ a @ z).max() < 1e-12 * np.abs(e).max()

    diag = jnp.diag(jnp.asarray(a))
    m = coarse.two_level(coef, j, deficit, diag, x, live, n_coarse)
    rng = np.random.default_rng(3)
    u, w = (jnp.asarray(rng.normal(size=n)) for _ in range(2))
    assert abs(float(jnp.vdot(m(u), w) - jnp.vdot(u, m(w)))) < 1e-12 * float(jnp.linalg.norm(m(u)) * jnp.linalg.norm(w))
    assert float(jnp.vdot(m(u), u)) > 0


@pytest.mark.parametrize("n_coarse", [0, 12])
def test_cg_converges_and_differentiates(n_coarse):
    coef, j, n, x = _operator()
    deficit = jnp.full((n,), 1.0e3)
    padding = jnp.zeros((n,), bool)
    rhs = jnp.asarray(np.random.default_rng(1).normal(size=n)) * 1e4

    def solve(scale):
        return isph.solve_pressure(scale * rhs, coef, j, deficit, padding, jnp.zeros(n), x,
                                   tol=1e-10, maxiter=1000, n_coarse=n_coarse)

    p, k, res = solve(1.0)
    assert 0 < int(k) < 1000 and float(res) <= 1e-10
    p_direct = np.linalg.solve(_dense(coef, j, deficit), -np.asarray(rhs))
    assert np.abs(np.asarray(p) - p_direct).max() < 1e-8 * np.abs(p_direct).max()
    # d p / d scale = p (linear): reverse mode through custom_linear_solve.
    g = jax.grad(lambda s: jnp.sum(solve(s)[0] ** 2) / 2)(1.0)
    assert abs(float(g) / float(jnp.sum(p**2)) - 1.0) < 1e-6


def test_two_level_cuts_the_iterations():
    """On a 40 × 40 column's first step a coarse correction on 100 aggregates (16 particles
    each) cuts Jacobi-CG's 108 iterations to 59; the bound 0.7× fails a preconditioner that does
    nothing (1×) or little. The gain grows with N, as the coarse space takes the error Jacobi is
    slowest on (a dam break at 5000 particles: 157 → 52 on 313). The default, one aggregate per 32
    particles, takes 73 here: fewer aggregates cost more iterations but less per iteration, and
    at 5000 particles the whole solve less time (``benchmarks/fluid_throughput.py``)."""
    scene = jf.scenes.hydrostatic(depth=0.4, width=0.4, dx=0.01)
    counts = {}
    for n_coarse in (0, 100):
        physics, model, state = jf.build(scene.replace(numerics=jf.Numerics(cg_coarse=n_coarse)))
        step = stage.fluid_step(physics, model, state, state.nbrs)
        assert float(step.residual) <= float(model.fluid.cg_tol)
        counts[n_coarse] = int(step.iterations)
    assert counts[100] < 0.7 * counts[0], counts
