"""The coupling's stages of a CSS step (paper §4), as pure functions of the state."""

from __future__ import annotations

import dataclasses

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
    tiny = jnp.finfo(load.dtype).tiny  # guards 0/0 before any load; 1e-300 is 0 in float32

    def body(k, carry):
        _, relaxed, previous, omega, frame, bits, _ = carry
        moved = eqx.tree_at(lambda s: s.walls, state, _walls_moving_to(state, frame, dt))
        out = fluid_step(physics, model, moved, nbrs)
        residual = (frame_load(physics, model, moved, out.loads) - relaxed).reshape(-1)
        change = residual - previous
        aitken = -omega * jnp.vdot(previous, change) / jnp.maximum(jnp.vdot(change, change), tiny)
        omega = jnp.where(k == 1, model.coupling.relaxation.astype(load.dtype), aitken)
        relaxed = relaxed + omega * residual.reshape(relaxed.shape)
        frame, bit = frame_steps(physics, model, state, relaxed)
        size = jnp.maximum(jnp.linalg.norm(relaxed), tiny)
        return out, relaxed, residual, omega, frame, bits | bit, jnp.linalg.norm(residual) / size

    zero = jnp.zeros(load.size, load.dtype)
    carry = (out, load, zero, jnp.ones((), load.dtype), frame, bits, jnp.zeros((), load.dtype))
    out, load, _, _, frame, bits, residual = jax.lax.fori_loop(1, n_iter, body, carry)
    return out, frame, load, bits, residual


def _resolve(conn_flat, ref):
    """The node an end reference names now (``types.SurfaceSwitches``)."""
    return jnp.where(ref >= 0, conn_flat[jnp.clip(ref, 0, conn_flat.shape[0] - 1)], -1 - ref)


def switch_surfaces(coupling, walls, conn):
    """The member surfaces' connectivity for the frame's element-end → node links ``conn``
    (:mod:`jaxfsi.coupling.pieces2d`): which pieces are active (no joint hiding them holds), which
    vertex slots act as one (co-located, resolving to the same node: the lowest stands for all),
    the segments and corners that makes, and the node each member vertex follows (a broken end's
    spare node). Returns (coupling, walls)."""
    sw = coupling.switches
    conn_flat = conn.reshape(-1)
    hidden = jnp.any(_resolve(conn_flat, sw.hide_a) == _resolve(conn_flat, sw.hide_b), axis=1)
    value = jnp.where(sw.vertex_end >= 0, conn_flat[jnp.clip(sw.vertex_end, 0, conn_flat.shape[0] - 1)],
                      sw.vertex_value)
    n_v = value.shape[0]
    mates = sw.vertex_group
    joined = (mates < n_v) & (value[jnp.clip(mates, 0, n_v - 1)] == value[:, None])
    alias = jnp.min(jnp.where(joined, mates, n_v), axis=1)
    segments = alias[sw.raw_segments].astype(walls.segments.dtype)
    on = ~hidden
    index = jnp.arange(segments.shape[0], dtype=walls.seg_in.dtype)
    seg_out = jnp.full(n_v, -1, walls.seg_out.dtype).at[jnp.where(on, segments[:, 0], n_v)].set(index, mode="drop")
    seg_in = jnp.full(n_v, -1, walls.seg_in.dtype).at[jnp.where(on, segments[:, 1], n_v)].set(index, mode="drop")
    vertex_node = jnp.where(sw.vertex_end >= 0, value, -1).astype(coupling.vertex_node.dtype)
    # Anchors name only what acts, so that masked pieces and the corners of slots standing in
    # for another take no candidate slots (a joint's co-located slots find the acting features).
    n_seg, f = segments.shape[0], sw.anchor_features
    corner = (seg_in >= 0) & (seg_out >= 0)
    acts = jnp.where(f < n_seg, on[jnp.clip(f, 0, n_seg - 1)],
                     (f < n_seg + n_v) & corner[jnp.clip(f - n_seg, 0, n_v - 1)])
    walls = dataclasses.replace(walls, segments=segments, seg_in=seg_in, seg_out=seg_out, segment_on=on,
                                anchor_features=jnp.where(acts, f, n_seg + n_v).astype(f.dtype))
    return eqx.tree_at(lambda c: c.vertex_node, coupling, vertex_node), walls


def follow_joints(state):
    """Stage 7a, for a frame that can break (``CouplingState.switches``; never traced for one
    that cannot): the member surfaces' connectivity for the joints the frame step left."""
    coupling, walls = switch_surfaces(state.coupling, state.walls, state.frame.conn)
    return eqx.tree_at(lambda s: (s.coupling, s.walls), state, (coupling, walls))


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
