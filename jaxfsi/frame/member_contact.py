"""Member–member contact by contact particles (paper §3(2), eqs. (15)–(20)).

For each candidate element pair (i, j) (:mod:`.broadphase`) the closest points of the two element
axes fix the contact region: ``contact_region`` stations along each element, spaced by the particle
diameter and centred on its closest point (stations beyond the element's ends are dropped), each with
the section's ring of particles, plus the end-face particles of the element's free member ends.
Particle a of i and b of j are spheres of diameter d_c inset from
the surface (each sphere's outermost point on the real surface); they are in contact when the step
would make them overlap, |c_a − c_b| − d_c + Δt min(u, 0) < 0, and their surfaces face each other
(n_a · n_b < 0). The normal is (16), n = (n_b − n_a)/|n_b − n_a| (from b towards a), u = (ṽ_a − ṽ_b)·n
with the Newmark-predicted velocities, m_ab = m_i m_j/(m_i + m_j) the reduced mass of the elements.
(The walls' effective mass at the contact point, :mod:`.effective_mass`, is not used here: sized
by it, the 10 m/s debris beam thrown end-on into a column penetrated 13 mm, 65 % of d_c, against
1.2 mm with the element masses, because the under-impulsed end keeps being pushed by the rest of
the beam within the step.)
Normal force, stabilising force and friction are those of the wall contact (:mod:`.contact`).
Elements that share a node are never candidates. The pieces of a joint that fracture separated
are, except their particles inside that joint on both sides (:func:`_in_joint`, from the angle
the pieces make): line elements overlap inside a joint, which would otherwise push the pieces
apart at once, while two halves of a broken member that fall onto each other must not pass
through each other.

Both particles of a pair receive their force at the midpoint of their two surface points, f on a and
−f on b, so the pair's force and moment cancel exactly: linear and angular momentum are conserved
by the contact (the paper's (19) keeps only the torque about the element axis).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .contact import (_cross, _safe_norm, element_caps, element_particles, free_ends, friction_force, normal_force,
                       push_out_limit, slip)

CHUNK = 8  # candidate slots evaluated together (vmap) inside one step of the loop over slots


def closest_parameters(p, q):
    """Parameters (s, t) ∈ [0, 1]² of the closest points of segments p (2, dim) and q (2, dim)
    (Ericson, *Real-Time Collision Detection*, §5.1.9); parallel segments take s = 0's partner."""
    d1, d2, r = p[1] - p[0], q[1] - q[0], p[0] - q[0]
    a, e, f = jnp.dot(d1, d1), jnp.dot(d2, d2), jnp.dot(d2, r)
    b, c = jnp.dot(d1, d2), jnp.dot(d1, r)
    denom = a * e - b * b
    s = jnp.where(denom > 1e-12 * a * e, jnp.clip((b * f - c * e) / jnp.where(denom > 0, denom, 1.0), 0.0, 1.0),
                  0.0)
    t = (b * s + f) / e
    s = jnp.where(t < 0.0, jnp.clip(-c / a, 0.0, 1.0), jnp.where(t > 1.0, jnp.clip((b - c) / a, 0.0, 1.0), s))
    return s, jnp.clip(t, 0.0, 1.0)


def _region_weights(center, length, n_r: int, spacing):
    """Shape-function weights (n_r, 2) of stations spaced by ``spacing`` (m) around the element's
    parameter ``center``, and which lie on the element."""
    s = center + (jnp.arange(n_r) - 0.5 * (n_r - 1)) * spacing / length
    return jnp.stack([1.0 - s, s], 1), (s >= 0.0) & (s <= 1.0)


def _side(dim, n_r, centre, x_e, rot_e, v_e, frame0, ring, ring_n, ring_ok, cap, cap_ok, d_c):
    """One element's particles of a contact region, flattened: the ring stations around the
    closest point and the end faces (where ``cap_ok``): x, v, n (k, dim), ok (k,), shape-function
    weights (k, 2) and their points on the axis (k, dim)."""
    chord = x_e[1] - x_e[0]
    w, on = _region_weights(centre, jnp.sqrt(jnp.dot(chord, chord)), n_r, d_c)
    x, v, n, x_axis = element_particles(dim, x_e, rot_e, v_e, frame0, ring, ring_n, w)
    xc, vc, nc = element_caps(dim, x_e, rot_e, v_e, frame0, cap)
    p, q = ring.shape[0], cap.shape[0]
    flat = lambda a, b: jnp.concatenate([a.reshape((-1,) + a.shape[2:]), b.reshape((-1,) + b.shape[2:])])  # noqa: E731
    ends = jnp.eye(2, dtype=x.dtype)
    return (flat(x, xc), flat(v, vc), flat(n, nc), flat(on[:, None] & ring_ok[None, :], cap_ok),
            flat(jnp.repeat(w[:, None], p, 1), jnp.repeat(ends[:, None], q, 1)),
            flat(jnp.repeat(x_axis[:, None], p, 1), jnp.repeat(x_e[:, None], q, 1)))


def _in_joint(wa, wb, x2, joined2, half_depth, d_c):
    """(ka, kb): particle pairs inside a joint that fracture separated, whose two elements still
    overlap there. Two strips of half-width h whose axes meet at the joint at an angle φ overlap
    up to h cot(φ/2) from it along each axis (h at a right angle, none when straight in line);
    particles within that (plus one particle diameter, at most half the shorter element) of a
    joined end, on both elements, are inside. ``wa``, ``wb``: the particles' shape-function weights;
    ``x2`` (2 elements, 2 ends, dim); ``joined2`` (2, 2) which ends were built on one node."""
    chord = x2[:, 1] - x2[:, 0]
    length = _safe_norm(chord)
    along = chord / length[:, None]
    away = jnp.stack([along, -along], 1)  # (element, end): the axis pointing away from that end
    cos = jnp.clip(jnp.einsum("kd,ld->kl", away[0], away[1]), -1.0, 1.0)
    cot_half = jnp.sqrt((1.0 + cos) / jnp.maximum(1.0 - cos, 1e-12))
    zone = jnp.minimum(half_depth * cot_half + d_c, 0.5 * jnp.min(length))  # (end of a, end of b)
    dist_a = jnp.stack([wa[:, 1], wa[:, 0]], 1) * length[0]  # (ka, end): distance from each end
    dist_b = jnp.stack([wb[:, 1], wb[:, 0]], 1) * length[1]
    inside = (dist_a[:, None, :, None] < zone) & (dist_b[None, :, None, :] < zone) & (joined2 > 0)
    return jnp.any(inside, axis=(-1, -2))


def _pair(dim, n_r, x2, rot2, v2, frame2, ring2, ring_n2, ring_ok2, cap2, cap_ok2, mass2, joined2, half_depth, e, mu,
          k_s, d_c, dt):
    """Nodal contact forces on the two elements of one pair, each particle pair at its full
    impulse (before the division of (20)): (2 elements, 2 ends, ndof) for the normal impulse, friction
    and the stabilising part, the number of active particle pairs and the smallest gap between facing
    particles (m, inf when none face each other). m_ab is the reduced mass of the two elements'
    masses ``mass2`` (not their effective masses at the contact points as for walls: see the module
    docstring).
    ``joined2`` (2, 2): whether end k of the first element and end l of the second were built on
    one node (a joint that fracture separated); their particles inside that joint never touch
    each other (line elements overlap there, :func:`_in_joint`; ``half_depth``: the larger
    section's reach from its axis, m)."""
    centres = jax.lax.stop_gradient(closest_parameters(x2[0], x2[1]))
    (xa, va, na, oka, wa, axa), (xb, vb, nb, okb, wb, axb) = (
        _side(dim, n_r, centres[k], x2[k], rot2[k], v2[k], frame2[k], ring2[k], ring_n2[k], ring_ok2[k], cap2[k],
              cap_ok2[k], d_c) for k in range(2))
    ca, cb = xa - 0.5 * d_c * na, xb - 0.5 * d_c * nb  # sphere centres, inset from the surface
    dist = _safe_norm(ca[:, None] - cb[None])
    normal = nb[None] - na[:, None]  # (16), from b towards a
    normal = normal / jnp.maximum(_safe_norm(normal), 1e-12)[..., None]
    v_rel = va[:, None] - vb[None]
    u = jnp.sum(v_rel * normal, -1)
    gap = dist - d_c
    in_joint = _in_joint(wa, wb, x2, joined2, half_depth, d_c)
    facing = oka[:, None] & okb[None] & (jnp.sum(na[:, None] * nb[None], -1) < 0.0) & ~in_joint
    active = facing & (gap + dt * jnp.minimum(u, 0.0) < 0)
    mid = 0.5 * (xa[:, None] + xb[None])

    def nodal(f):  # f (ka, kb, dim) on a's particles, −f on b's, both at the pair's midpoint
        m_a = _cross(dim, mid - axa[:, None], f)
        m_b = _cross(dim, mid - axb[None], f)
        lift = (lambda m: m[..., None]) if dim == 2 else (lambda m: m)
        on_a = jnp.concatenate([jnp.sum(f, 1), lift(jnp.sum(m_a, 1))], -1)
        on_b = -jnp.concatenate([jnp.sum(f, 0), lift(jnp.sum(m_b, 0))], -1)
        return jnp.stack([wa.T @ on_a, wb.T @ on_b])

    mass = mass2[0] * mass2[1] / (mass2[0] + mass2[1])
    speed, t_dir = slip(v_rel - u[..., None] * normal)
    # the pieces of a separated joint overlap by the geometry of line elements meeting at the node
    # (a column's top face lies half a depth inside the beam), which they carry out of the joint
    # as they shift: no push-out between them, only the impulse against their approach
    push = jnp.where(jnp.any(joined2 > 0), 0.0, push_out_limit(d_c))
    f_n, stab = normal_force(u, gap, active, mass, e, k_s, dt, push)
    f_t = friction_force(speed, t_dir, f_n, active, mass, e, mu, dt)
    return (nodal((f_n - stab)[..., None] * normal), nodal(f_t), nodal(stab[..., None] * normal),
            jnp.sum(active).astype(jnp.int32), jnp.min(jnp.where(facing, gap, jnp.inf)))


def member_forces(fphys, fmodel, fstate, v_pred, reach, pairs, valid, *, dt):
    """Member–member contact forces for the step: each candidate pair's normal impulse and friction
    and the stabilising force on its two elements' ends, (c, 2 elements, 2 ends, ndof) (the first two
    scaled by :mod:`.simultaneous`), the number of active particle pairs and the
    smallest surface gap between members (m), over the
    candidate ``pairs`` (c, 2) with ``valid`` (c,); ``reach`` (el,): how far each element's
    particles reach from its axis (m), which sizes a separated joint's zone (:func:`_pair`)."""
    m, cm = fmodel, fmodel.contact
    conn = fstate.conn[pairs]  # (c, 2 elements, 2 ends)
    mass = m.rho * m.A * m.L0 * m.mask
    cap_ok = free_ends(m, fstate.conn)[:, :, None] & cm.cap_mask[:, None, :]  # (el, 2 ends, Q)
    home = (fstate.fracture_origin if fphys.fracture else fstate.conn)[pairs]  # the nodes the ends were built on
    joined = (home[:, 0, :, None] == home[:, 1, None, :]).astype(fstate.x.dtype)
    half_depth = jnp.max(reach[pairs], axis=1)
    args = (fstate.x[conn], fstate.rot[conn], v_pred[conn], m.frame0[pairs], cm.ring[pairs], cm.ring_normal[pairs],
            cm.ring_mask[pairs], cm.cap[pairs], cap_ok[pairs], mass[pairs], joined,
            half_depth)
    consts = (cm.restitution, cm.friction, cm.stabilisation_steps, cm.diameter, dt)
    pair = jax.vmap(lambda *a: _pair(fphys.dim, fphys.contact_region, *a, *consts))
    chunk = CHUNK if pairs.shape[0] % CHUNK == 0 else pairs.shape[0]
    n_chunks = pairs.shape[0] // chunk
    shape = (chunk, 2, 2, fphys.ndof)

    def one(slot):
        ok, a = slot
        # the broad phase packs the candidates first: a chunk of empty slots skips its particle
        # pairs (the capacity is sized for the worst step); under vmap the cond becomes a select
        return jax.lax.cond(jnp.any(ok), lambda a: pair(*a),
                            lambda a: (jnp.zeros(shape, a[0].dtype), jnp.zeros(shape, a[0].dtype),
                                       jnp.zeros(shape, a[0].dtype), jnp.zeros(chunk, jnp.int32),
                                       jnp.full(chunk, jnp.inf, a[0].dtype)), a)

    split = lambda a: a.reshape((n_chunks, chunk) + a.shape[1:])  # noqa: E731
    normal, slip_f, stab, count, gap = jax.lax.map(one, (split(valid), jax.tree.map(split, args)))
    normal, slip_f, stab, count, gap = (a.reshape((-1,) + a.shape[2:]) for a in (normal, slip_f, stab, count, gap))
    count = jnp.where(valid, count, 0)
    # (20) divides by the number of contact points. An element touching several others (a beam
    # across two elements of another member) would take a full impulse from each pair, so each pair
    # is divided by the larger of its two elements' total contact points instead: one scale for
    # both sides keeps f_ab = −f_ba, and no element receives more than one full impulse per step
    per_element = jnp.zeros(fphys.n_elements, count.dtype).at[pairs[:, 0]].add(count).at[pairs[:, 1]].add(count)
    scale = 1.0 / jnp.maximum(jnp.maximum(per_element[pairs[:, 0]], per_element[pairs[:, 1]]), 1)
    keep = lambda f: jnp.where(valid[:, None, None, None], f * scale.astype(f.dtype)[:, None, None, None], 0.0)  # noqa: E731
    return keep(normal), keep(slip_f), keep(stab), jnp.sum(count).astype(jnp.int32), jnp.min(jnp.where(valid, gap, jnp.inf))
