"""Gradients of whole runs with respect to leaves of ``Model`` (DESIGN.md §2, §9).

Reverse mode through a run: the PPE's CG is differentiated implicitly (``custom_linear_solve``,
:mod:`jaxfsi.sph.cg`), the frame's Newton iterations by the implicit function theorem at each
step's converged state (:mod:`jaxfsi.frame.implicit`), and neighbour lists are rebuilt on the
forward pass and taken as constants. The steps run as checkpointed chunks of ⌈√n⌉ steps
(``simulate(..., checkpoint=True)``), so the memory of the backward pass grows as √n.

Where a quantity is not differentiable in the parameters (free-surface flags, hinge formation,
fracture, contact on/off, the wall guard) the gradient is the one of the branch the run took.
"""

from __future__ import annotations

import equinox as eqx
import jax

from .build import build
from .scene import Scene
from .simulate import simulate


def value_and_grad_run(scene_or_built, n_steps: int, loss, *, wrt, checkpoint: bool = True):
    """The value of ``loss`` after ``n_steps`` steps and its gradient w.r.t. ``wrt(model)``.

    Args:
        scene_or_built: a :class:`Scene`, or ``(physics, model, state)`` from :func:`jaxfsi.build`
            (to start from another state, or from a model already changed).
        n_steps: steps to run (static: a new value compiles anew).
        loss: ``(model, state) -> scalar`` on the final state, e.g. a probe's value
            ``lambda m, s: probe(physics, m, s)`` or a node's position.
        wrt: ``model -> leaf or tuple of leaves`` (as ``equinox.tree_at``'s ``where``), e.g.
            ``lambda m: (m.frame.E, m.gravity)``; each gradient has its leaf's shape and units of
            loss per unit of the leaf.
        checkpoint: run the steps as checkpointed chunks (memory ∝ √n_steps, time about one
            forward pass more); ``False`` stores every step (memory ∝ n_steps).
    Returns:
        ``(value, grads, state)``: the loss, gradients shaped as ``wrt(model)``, and the final
        state, whose ``errors`` a caller should check (a failed solve does not raise).
    """
    if isinstance(scene_or_built, Scene):
        physics, model, state = build(scene_or_built)
    else:
        physics, model, state = scene_or_built
    return _value_and_grad(physics, model, state, wrt(model), n_steps, loss, wrt, checkpoint)


@eqx.filter_jit
def _value_and_grad(physics, model, state, leaves, n_steps, loss, wrt, checkpoint):
    def run(leaves):
        m = eqx.tree_at(wrt, model, leaves)
        final = simulate(physics, m, state, n_steps, checkpoint=checkpoint)
        return loss(m, final), final

    (value, final), grads = jax.value_and_grad(run, has_aux=True)(leaves)
    return value, grads, final
