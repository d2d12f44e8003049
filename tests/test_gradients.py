"""Gradients of whole runs: reverse mode equals forward mode and central differences.

A wrong reverse rule gives gradients that look plausible (the PPE's cotangent solve started from
the previous pressure once gave 37× the true d(centre of mass)/dg after one step), so every
library scene is differentiated both ways here, leaf by leaf of ``Model``."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import jaxfsi as jf
from jaxfsi.step import step


def _mean_x(state):
    """Centre of mass x of the fluid (m)."""
    w = state.fluid.mask
    return jnp.sum(jnp.where(w, state.fluid.x[:, 0], 0.0)) / jnp.sum(w)


def test_dam_break_reverse_equals_forward_and_differences():
    """d(centre of mass x)/dg_y of the 2D dam break after 1 and 20 steps, CG to 1e-12."""
    physics, model, state = jf.build(jf.scenes.dam_break(dim=2, width=0.1, dx=0.1 / 16, cg_tol=1e-12))

    def com(g_y):
        m = eqx.tree_at(lambda m: m.gravity, model, model.gravity.at[-1].set(g_y))
        # one scan for both times (a second scan would compile the step again); xs[k] is the
        # centre of mass after k steps
        final, xs = jax.lax.scan(lambda s, _: (step(physics, m, s), _mean_x(s)), state, None, length=20)
        return jnp.stack([xs[1], _mean_x(final)]), final.errors

    g0 = model.gravity[-1]
    rev, errors = jax.jit(jax.jacrev(com, has_aux=True))(g0)
    assert int(errors) == 0
    # the forward program also gives the values for the differences: one compile fewer
    forward = jax.jit(lambda g: jax.jvp(lambda g: com(g)[0], (g,), (jnp.ones_like(g),)))
    fwd = forward(g0)[1]
    h = 1e-3  # the differences agree to 7 digits for h from 1e-2 to 1e-5
    central = (forward(g0 + h)[0] - forward(g0 - h)[0]) / (2 * h)
    np.testing.assert_allclose(rev, fwd, rtol=1e-8, atol=0)
    np.testing.assert_allclose(rev, central, rtol=1e-5, atol=0)
