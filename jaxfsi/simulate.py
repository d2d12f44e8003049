"""The pure, jittable stepping of a built scene: a ``lax.scan`` of CSS steps (DESIGN.md §5)."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from .step import step


def simulate(physics, model, state, n_steps: int):
    """Advance ``state`` by ``n_steps`` steps (static) and return the new state.

    Pure and of fixed shapes: ``jit``, ``grad`` and ``vmap`` over ``model`` and ``state`` work.
    Failures do not raise: they are OR-ed into ``state.errors`` (see :class:`jaxfsi.ErrorBit`);
    a neighbour-list overflow leaves the list's capacity as it was — ``jaxfsi.run`` re-allocates
    and re-runs, a caller of ``simulate`` must check ``state.errors`` itself.
    """

    def body(s, _):
        return step(physics, model, s), None

    final, _ = jax.lax.scan(body, state, None, length=n_steps)
    return final


def simulate_first(physics, model, state, n_steps: int, n_active):
    """``simulate`` over the first ``n_active`` (traced) of ``n_steps`` (static) steps; the rest
    leave the state as it is. A run's last, shorter chunk thus reuses the compiled chunk instead
    of compiling another, and the run ends on the first step at or past its end time."""

    def body(s, k):
        return jax.lax.cond(k < n_active, lambda s: step(physics, model, s), lambda s: s, s), None

    final, _ = jax.lax.scan(body, state, jnp.arange(n_steps))
    return final


#: ``simulate`` compiled with ``physics`` and ``n_steps`` static.
simulate_jit = eqx.filter_jit(simulate)
