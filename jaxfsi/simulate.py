"""The pure, jittable stepping of a built scene: a ``lax.scan`` of CSS steps (DESIGN.md §5)."""

from __future__ import annotations

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp

from .sph.cg import save_solutions
from .step import step


def simulate(physics, model, state, n_steps: int, *, checkpoint: bool = False):
    """Advance ``state`` by ``n_steps`` steps (static) and return the new state.

    Pure and of fixed shapes: ``jit``, ``grad`` and ``vmap`` over ``model`` and ``state`` work.
    Failures do not raise: they are OR-ed into ``state.errors`` (see :class:`jaxfsi.ErrorBit`);
    a neighbour-list overflow leaves the list's capacity as it was — ``jaxfsi.run`` re-allocates
    and re-runs, a caller of ``simulate`` must check ``state.errors`` itself.

    ``checkpoint``: for reverse mode, run the steps as ⌈√n⌉ chunks of ⌈√n⌉ steps, each under
    ``jax.checkpoint``; the backward pass keeps the states at chunk boundaries and recomputes
    one chunk at a time, so its memory grows as √n instead of n, for one more forward pass of
    computation (``benchmarks/grad_cost.py``). It changes nothing in a forward run but the
    loop's shape.
    """
    return scan_steps(lambda s: step(physics, model, s), state, n_steps, checkpoint=checkpoint)


def scan_steps(advance, carry, n_steps: int, *, checkpoint: bool = False):
    """``advance`` applied ``n_steps`` (static) times to ``carry`` (a state, or a state with what
    a caller accumulates over the steps), as one ``lax.scan``; with ``checkpoint``, as ⌈√n⌉
    checkpointed chunks of ⌈√n⌉ steps (see :func:`simulate`). The last chunk's surplus steps are
    skipped by ``cond``, as in :func:`simulate_first`, rather than run by a second scan of the
    remainder, which would compile the step a second time.

    Each step inside a chunk is checkpointed too, so the backward pass of a chunk keeps only its
    steps' states (and CG solutions) and recomputes one step's intermediates at a time, instead
    of stacking every intermediate of ⌈√n⌉ steps (about 40 MB a step at 2,500 particles in 2D).
    It costs one more evaluation of the step without its solves, and saves more than that in
    memory traffic: over 200 steps of 2,500 particles the gradient took 22 % less time and its
    memory above the forward run's fell from 1.3 GB to 0.4 GB (``benchmarks/grad_cost.py``)."""
    if not (checkpoint and n_steps > 1):
        return jax.lax.scan(lambda c, _: (advance(c), None), carry, None, length=n_steps)[0]
    chunk = math.isqrt(n_steps - 1) + 1
    n_chunks = -(-n_steps // chunk)
    # prevent_cse=False: inside a scan the loop already keeps XLA from merging the recomputation
    # into the forward pass (jax.checkpoint's documentation)
    one_step = jax.checkpoint(advance, policy=save_solutions, prevent_cse=False)

    @functools.partial(jax.checkpoint, policy=save_solutions)
    def run_chunk(c, first):
        def body(c, k):
            return jax.lax.cond(first + k < n_steps, one_step, lambda c: c, c), None

        return jax.lax.scan(body, c, jnp.arange(chunk))[0]

    def outer(c, first):
        return run_chunk(c, first), None

    return jax.lax.scan(outer, carry, chunk * jnp.arange(n_chunks))[0]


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
