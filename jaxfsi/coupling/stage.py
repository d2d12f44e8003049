"""The coupling's stages of a CSS step (paper §4), as pure functions of the state."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from .transfer import nodal_loads, place_walls


def frame_load(physics, model, state, loads):
    """Stage 5: the fluid's reaction on the member surfaces in this step as nodal loads
    (nodes, ndof) on the frame (eqs. (25)–(27))."""
    return nodal_loads(state.coupling, model.coupling, state.frame, state.walls, loads,
                       physics.frame.ndof).astype(state.frame.x.dtype)


def move_walls(state, dt):
    """Stage 7: the member surfaces on the frame's new configuration (eq. (24)).

    The acceleration the next fluid step's ghost head sees is the change of the member
    vertices' velocity over this step, (vⁿ⁺¹ − vⁿ)/Δt, as for prescribed walls
    (``walls.stage.prescribe_velocity``): the acceleration of fluid that moves with the wall from
    step to step, lagged by the CSS scheme's half step. (The Newmark acceleration itself jumps
    with the structure's stiff modes; the ghosts would carry that noise into the pressure.)
    """
    new = place_walls(state.coupling, state.frame, state.walls)
    attached = (state.coupling.vertex_node >= 0)[:, None]
    acc = jnp.where(attached, (new.velocity - state.walls.velocity) / dt, new.acceleration)
    return eqx.tree_at(lambda w: w.acceleration, new, acc)
