"""The two maps of the coupling in 2D: frame → walls (eq. (24)) and fluid → frame (eqs. (25)–(27)).

Both are pure functions of traced arrays, so they run inside the jitted step and ``jax.grad``
passes through them.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from .types import CouplingModel, CouplingState


def _perp(r):
    """ẑ × r for in-plane vectors r (..., 2)."""
    return jnp.stack([-r[..., 1], r[..., 0]], axis=-1)


def _cross(a, b):
    """The z-component of a × b for in-plane vectors."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def place_walls(coupling: CouplingState, frame, walls):
    """Member vertices at the frame's current configuration, with its velocity and acceleration.

    Eq. (24) in total form: x_M = x_B + P_B (X⁰_M − X⁰_B), P_B the rotation of node B by its angle
    θ_B. The vertex moves rigidly with its node: v_M = v_B + ω × r and
    a_M = a_B + ω̇ × r − ω² r, r = x_M − x_B, from the frame's Newmark state (γ, β of the frame),
    (the CSS step replaces that acceleration by the velocity change over the step, see
    ``coupling.stage.move_walls``). Fixed vertices are left as they are.
    """
    node = jnp.clip(coupling.vertex_node, 0, frame.x.shape[0] - 1)
    attached = (coupling.vertex_node >= 0)[:, None]
    theta = frame.rot[node]
    c, s = jnp.cos(theta)[:, None], jnp.sin(theta)[:, None]
    off = coupling.vertex_offset.astype(walls.vertices.dtype)
    r = jnp.concatenate([c * off[:, :1] - s * off[:, 1:], s * off[:, :1] + c * off[:, 1:]], axis=1)
    omega, alpha = frame.v[node, 2:3], frame.a[node, 2:3]
    x = frame.x[node] + r
    v = frame.v[node, :2] + omega * _perp(r)
    a = frame.a[node, :2] + alpha * _perp(r) - omega**2 * r
    dtype = walls.vertices.dtype
    return eqx.tree_at(
        lambda w: (w.vertices, w.velocity, w.acceleration), walls,
        (jnp.where(attached, x.astype(dtype), walls.vertices),
         jnp.where(attached, v.astype(dtype), walls.velocity),
         jnp.where(attached, a.astype(dtype), walls.acceleration)),
    )


def _segment_normals(walls):
    """Unit normal into the fluid (left of a → b) of every segment."""
    x = walls.vertices
    t = x[walls.segments[:, 1]] - x[walls.segments[:, 0]]
    return _perp(t / jnp.linalg.norm(t, axis=1, keepdims=True))


def _shares(coupling: CouplingState, walls, force, feature):
    """Each link's load split between the (at most two) elements it acts on: (L, 2, 2) forces and
    (L, 2) elements (−1: a fixed wall's share, which no element receives).

    A segment's load goes to its element. A corner's goes to the element of its incoming segment
    when both segments are a member's; where a member meets a fixed wall (a column's foot) the
    corner's load is decomposed on the two segments' normals, f = α n_in + β n_out, and each
    body receives the part along its own normal (a flat joint, where the normals coincide, splits
    it in halves).
    """
    n_seg = walls.segments.shape[0]
    elem = coupling.segment_element
    is_seg = feature < n_seg
    v = jnp.clip(feature - n_seg, 0, walls.vertices.shape[0] - 1)
    s_in, s_out = walls.seg_in[v], walls.seg_out[v]
    e_in = jnp.where(s_in >= 0, elem[jnp.clip(s_in, 0, n_seg - 1)], -1)
    e_out = jnp.where(s_out >= 0, elem[jnp.clip(s_out, 0, n_seg - 1)], -1)
    normals = _segment_normals(walls)
    n_in, n_out = normals[jnp.clip(s_in, 0, n_seg - 1)], normals[jnp.clip(s_out, 0, n_seg - 1)]
    det = _cross(n_in, n_out)
    flat = jnp.abs(det) < 1.0e-3
    safe = jnp.where(flat, 1.0, det)
    part_in = jnp.where(flat[:, None], 0.5 * force, (_cross(force, n_out) / safe)[:, None] * n_in)
    one_member = (e_in >= 0) != (e_out >= 0)
    part_in = jnp.where(one_member[:, None], part_in, force)
    corner_elems = jnp.stack([e_in, jnp.where(one_member, e_out, -1)], axis=1)
    corner_forces = jnp.stack([part_in, force - part_in], axis=1)
    seg_elems = jnp.stack([elem[jnp.clip(feature, 0, n_seg - 1)], jnp.full_like(feature, -1)], axis=1)
    seg_forces = jnp.stack([force, jnp.zeros_like(force)], axis=1)
    live = (feature < n_seg + walls.vertices.shape[0])[:, None]
    elems = jnp.where(live, jnp.where(is_seg[:, None], seg_elems, corner_elems), -1)
    forces = jnp.where(is_seg[:, None, None], seg_forces, corner_forces)
    return forces, elems


def nodal_loads(coupling: CouplingState, model: CouplingModel, frame, walls, loads, ndof: int):
    """The fluid's load on the frame's nodes (nodes, ndof) from one step's per-link wall forces.

    Eq. (25) gives the force f of particle i on feature k (``loads.link_force``, the exact
    reaction, guard impulses included), acting at the nearest point x_wall of the feature to i
    (``loads.link_point``). It goes to the element's two nodes by the linear shape functions at
    the projection ξ of x_wall on the element's current axis (eq. (27); unclamped, so points past
    an axis end extrapolate), together with the *full* moment (x_wall − x_beam) × f — eq. (26)
    keeps only its part about the element axis, zero in 2D — so that the nodal forces and moments
    sum to exactly the force and moment the fluid exerts. In 2D every member is a full-depth
    wall: the per-unit-depth load is multiplied by the element's out-of-plane width b.
    """
    forces, elems = _shares(coupling, walls, loads.link_force, loads.link_feature)
    point = loads.link_point
    n_el = frame.conn.shape[0]
    e = jnp.clip(elems, 0, n_el - 1)
    on = elems >= 0
    xa, xb = frame.x[frame.conn[e, 0]], frame.x[frame.conn[e, 1]]
    axis = xb - xa
    xi = jnp.sum((point[:, None, :] - xa) * axis, -1) / jnp.sum(axis * axis, -1)
    arm = point[:, None, :] - (xa + xi[..., None] * axis)
    width = jnp.where(on, model.width.astype(forces.dtype)[e], 0.0)
    f = forces * width[..., None]
    m = _cross(arm, f)
    per_end = jnp.stack([1.0 - xi, xi], axis=-1)  # (L, 2 shares, 2 ends)
    node_load = jnp.concatenate([f, m[..., None]], axis=-1)  # (L, 2, 3)
    contrib = per_end[..., None] * node_load[:, :, None, :]  # (L, 2, 2, 3)
    nodes = frame.conn[e]  # (L, 2, 2)
    n_nodes = frame.x.shape[0]
    target = jnp.where(on[..., None], nodes, n_nodes)
    out = jax.ops.segment_sum(contrib.reshape(-1, ndof), target.reshape(-1), num_segments=n_nodes + 1)
    return out[:n_nodes]
