"""The coupling's stages of a CSS step (paper §4), as pure functions of the state."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from .transfer import nodal_loads, place_walls


def frame_load(physics, model, state, loads):
    """The fluid's reaction on the member surfaces in one fluid step as nodal loads
    (nodes, ndof) on the frame (eqs. (25)–(27))."""
    return nodal_loads(state.coupling, model.coupling, state.frame, state.walls, loads,
                       physics.frame.ndof).astype(state.frame.x.dtype)


def _walls_moving_to(state, frame, dt):
    """The walls at tⁿ with the member vertices moving towards where ``frame`` (a prediction
    of tⁿ⁺¹) puts them: velocity (x^{n+1} − xⁿ)/Δt over the step, acceleration its change from
    the velocity they had."""
    walls = state.walls
    target = place_walls(state.coupling, frame, walls).vertices
    attached = (state.coupling.vertex_node >= 0)[:, None]
    vel = jnp.where(attached, (target - walls.vertices) / dt, walls.velocity)
    acc = jnp.where(attached, (vel - walls.velocity) / dt, walls.acceleration)
    return eqx.tree_at(lambda w: (w.velocity, w.acceleration), walls, (vel, acc))


def fluid_and_frame(physics, model, state, nbrs, fluid_step, frame_steps):
    """Stages 2–6 of a coupled step: the fluid step, its load on the frame, the frame step.

    With ``CouplingSpec.iterations`` = 1 this is the paper's CSS scheme: the fluid steps with the
    members where and as fast as the last frame step left them. With k > 1 the fluid step is
    repeated k − 1 times with the members moving towards the frame's latest prediction of tⁿ⁺¹,
    and the load handed to the frame is relaxed between passes by Aitken's Δ² method on the
    interface residual r = F(frame) − F̃ (Küttler & Wall 2008; the first pass relaxed by
    ``CouplingSpec.relaxation``) — a fixed-point iteration of the staggered scheme, for members
    whose added mass outweighs their own.

    Returns the last fluid pass, the frame at tⁿ⁺¹, the relaxed load it stepped under, the
    frame's error bits and the last relative interface residual |r| / |F̃|.
    """
    dt = model.dt
    out = fluid_step(physics, model, state, nbrs)
    load = frame_load(physics, model, state, out.loads)
    frame, bits = frame_steps(physics, model, state, load)
    n_iter = physics.coupling.iterations
    if n_iter == 1:
        return out, frame, load, bits, jnp.zeros((), load.dtype)

    def body(k, carry):
        _, relaxed, previous, omega, frame, bits, _ = carry
        moved = eqx.tree_at(lambda s: s.walls, state, _walls_moving_to(state, frame, dt))
        out = fluid_step(physics, model, moved, nbrs)
        residual = (frame_load(physics, model, moved, out.loads) - relaxed).reshape(-1)
        change = residual - previous
        aitken = -omega * jnp.vdot(previous, change) / jnp.maximum(jnp.vdot(change, change), 1e-300)
        omega = jnp.where(k == 1, model.coupling.relaxation.astype(load.dtype), aitken)
        relaxed = relaxed + omega * residual.reshape(relaxed.shape)
        frame, bit = frame_steps(physics, model, state, relaxed)
        size = jnp.maximum(jnp.linalg.norm(relaxed), 1e-300)
        return out, relaxed, residual, omega, frame, bits | bit, jnp.linalg.norm(residual) / size

    zero = jnp.zeros(load.size, load.dtype)
    carry = (out, load, zero, jnp.ones((), load.dtype), frame, bits, jnp.zeros((), load.dtype))
    out, load, _, _, frame, bits, residual = jax.lax.fori_loop(1, n_iter, body, carry)
    return out, frame, load, bits, residual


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
