"""Per-step pair geometry: kernel values, gradients and Laplacian weights of fluid pairs and of
IERP mirrored pairs, computed once per step at xⁿ and shared by every operator (eqs. (3)–(5), (7)).

All weights include the particle volume V, so that e.g. ``Σ_k gw[i,k] (φ_j − φ_i)`` is eq. (4).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int

from ..walls import ierp
from . import kernel


class FluidPairs(eqx.Module):
    """Fluid–fluid neighbour slots of each particle.

    Attributes:
        j: (N, K) neighbour index, clipped into range (use with ``ok``).
        ok: (N, K) real fluid neighbour.
        gw: (N, K, dim) V ∇_i W(x_i − x_j) (m⁻¹).
        lap: (N, K) V · 2|dW/dr|/r, eq. (5)'s weight (m⁻²).
    """

    j: Int[Array, "n k"]
    ok: Bool[Array, "n k"]
    gw: Float[Array, "n k d"]
    lap: Float[Array, "n k"]


class WallLinks(eqx.Module):
    """The (near-wall particle, candidate feature) pairs that get mirrored pairs: one link per
    feature a particle may see, so that the triples' count follows the links actually present
    instead of every row times the candidate capacity (in a 2D dam break a near-wall particle has
    one feature, a quarter of its four slots; in 3D one or two of eight).

    Attributes:
        row: (L,) the near-wall row (:func:`near_wall_rows`) the link belongs to (padding = R).
        slot: (L,) which of the row's candidate slots it is (the guard's impulses are per slot).
        particle: (L,) the particle i (padding = N).
        feature: (L,) the feature id (padding = n_features).
    """

    row: Int[Array, " l"]
    slot: Int[Array, " l"]
    particle: Int[Array, " l"]
    feature: Int[Array, " l"]


class WallPairs(eqx.Module):
    """Mirrored pairs: for every link (a near-wall particle i and one of its candidate features),
    every neighbour slot of i plus i itself (its own ghost).

    Far from the walls every triple's weight is zero, and in a dam break nine particles in ten
    are far, so only the links get rows (:func:`wall_links`).

    Attributes:
        links: the (particle, feature) pair of each row.
        j: (L, K+1) partner index (last slot is i itself).
        weight: (L, K+1) IERP weight of the triple (0 where it does not act).
        gw: (L, K+1, dim) weight · V ∇_i W(x_i − M x_j).
        lap: (L, K+1) weight · V · 2|dW/dr|/r at the mirrored distance.
        v_wall: (L, K+1, dim) wall velocity where the pair interacts.
        normal: (L, K+1, dim) reflection normal (slip ghosts), zero for point mirrors.
        head: (L, K+1) [(g − a_wall) + max(0, (v_i − v_wall + a_wall Δt)·e)/Δt]·(M x_j − x_j)
            (m²/s²), e the unit vector from x_j to its mirror: the ghost's pressure exceeds p_j by
            ρ₀ times this, in the PPE's Laplacian and in the projection's gradient alike. It is
            the projection's Neumann condition at the wall beside i — the wall-normal pressure
            gradient that, within one step, cancels gravity's pull, carries fluid along with the
            wall's acceleration, and stops i's own approach towards the wall — carried across the
            mirror distance, and the only way the wall enters the PPE (the divergence's ghosts
            carry v_j unchanged). The gravity part holds still water up. The approach is i's,
            measured against v_wall − a_wall Δt, the velocity with which fluid that moved with the
            wall left the last step: the wall's acceleration is then counted once, and a
            neighbour trailing an accelerating wall does not push i ahead of it. The approach part
            is one-sided: walls push against an approach and never pull a particle that leaves
            (a wall has no tension beyond carrying the fluid that moves with it).
        contact: (L, dim) nearest point of the feature to particle i (eq. 25's point).
        column: (L, S) which of i's neighbour slots (:class:`FluidPairs`) each of the first S
            slots holds where the ghosts are packed (:func:`mirror_slots`, padding = K); None
            where slot k is neighbour slot k.
    """

    links: WallLinks
    j: Int[Array, "l k1"]
    weight: Float[Array, "l k1"]
    gw: Float[Array, "l k1 d"]
    lap: Float[Array, "l k1"]
    v_wall: Float[Array, "l k1 d"]
    normal: Float[Array, "l k1 d"]
    head: Float[Array, "l k1"]
    contact: Float[Array, "l d"]
    column: Int[Array, "l s"] | None = None

    def particles(self, n: int):
        """Each link's particle index clipped into range, and whether the link is real."""
        return jnp.clip(self.links.particle, 0, n - 1), self.links.particle < n

    def to_particles(self, per_link, n: int):
        """Scatter-add a per-link quantity (L, ...) onto the N particles (zero off the links)."""
        out = jnp.zeros((n,) + per_link.shape[1:], per_link.dtype)
        return out.at[self.links.particle].add(per_link, mode="drop")


def near_wall_rows(idx, n_fluid: int, n_anchors: int, mask, capacity: int):
    """The particles with a wall anchor among their neighbours (hence at least one candidate
    feature), packed into ``capacity`` rows (padding = N), and whether there were more of them
    than rows (the WALL_ROWS_OVERFLOW condition).

    Args:
        idx: (N, K) neighbour indices into [fluid; anchors] (padding = list length).
    """
    near = jnp.any((idx >= n_fluid) & (idx < n_fluid + n_anchors), axis=1) & mask
    (rows,) = jnp.nonzero(near, size=capacity, fill_value=n_fluid)
    return rows.astype(jnp.int32), jnp.sum(near) > capacity


def wall_links(rows, cand, n_fluid: int, n_features: int, capacity: int):
    """The (row, candidate slot) pairs holding a feature, packed into ``capacity`` links, and
    whether there were more (the WALL_LINKS_OVERFLOW condition).

    Args:
        rows: (R,) near-wall particles (padding = N).
        cand: (R, C) their candidate features (padding = ``n_features``).
    """
    n_rows, n_slots = cand.shape
    valid = (cand < n_features) & (rows < n_fluid)[:, None]
    (flat,) = jnp.nonzero(valid.reshape(-1), size=capacity, fill_value=n_rows * n_slots)
    real = flat < n_rows * n_slots
    row, slot = jnp.where(real, flat // n_slots, n_rows), flat % n_slots
    safe = jnp.clip(row, 0, n_rows - 1)
    links = WallLinks(
        row=row.astype(jnp.int32),
        slot=slot.astype(jnp.int32),
        particle=jnp.where(real, rows[safe], n_fluid).astype(jnp.int32),
        feature=jnp.where(real, cand[safe, slot], n_features).astype(jnp.int32),
    )
    return links, jnp.sum(valid) > capacity


def _kernel_terms(d, support, dim, volume):
    """V W, V ∇W and V·2|W'|/r for separation vectors d = x_i − x_j."""
    r, r_safe = kernel.safe_norm(d)
    dw = kernel.dw_dr(r, support, dim)
    grad = (volume * dw / r_safe)[..., None] * d
    lap = volume * (-2.0 * dw / r_safe)
    return volume * kernel.w(r, support, dim), grad, lap


def support_neighbours(x, mask, idx, support: float, n_slots: int):
    """Each particle's live fluid neighbours strictly inside the kernel's support, packed into
    ``n_slots`` (list order kept; padding = N), and whether some row had more (the
    PPE_SLOTS_OVERFLOW condition).

    The list ``idx`` (N, K) reaches past the support by the wall anchors' half spacing and the
    skin, and holds the anchors too: at most the lattice's 20 of its 49 slots in 2D (80 of 171 in
    3D) carry a kernel weight. Every pair operator of the step, the mirrored pairs and the PPE's
    some 50 operator applications included, then runs on the packed rows. A mirrored neighbour of
    i is never closer to i than the neighbour itself (a reflection across a face, or a point or
    edge mirror seen from the same wedge, moves it away), so no ghost inside the support is
    lost."""
    n = x.shape[0]
    j = jnp.clip(idx, 0, n - 1)
    d = x[:, None, :] - x[j]
    inside = ((idx < n) & mask[j] & mask[:, None]
              & (kernel.inner(d, d) < jnp.asarray(support, x.dtype) ** 2))
    return _pack(idx, inside, n_slots, n)


def _pack(idx, keep, n_slots: int, pad: int):
    """Each row's entries of ``idx`` where ``keep``, in order, packed into ``n_slots`` (padding
    ``pad``), and whether some row had more."""
    slot = jnp.where(keep, jnp.cumsum(keep, axis=1, dtype=jnp.int32) - 1, n_slots)
    row = jnp.broadcast_to(jnp.arange(idx.shape[0])[:, None], idx.shape)
    packed = jnp.full((idx.shape[0], n_slots), pad, idx.dtype).at[row, slot].set(idx, mode="drop")
    return packed, jnp.any(jnp.sum(keep, axis=1) > n_slots)


def mirror_slots(dim: int, ppe_slots: int) -> int | None:
    """Neighbour slots per link for the mirrored pairs: in 3D two thirds of the PPE's, in 2D all
    of them (None: no packing).

    Only a neighbour whose image M_k x_j lies inside i's support has a kernel weight. A face's,
    a concave edge's or a concave vertex's images lie behind the wall, in at most half of i's
    support; a convex edge's half-turn maps its 270° of fluid onto a wedge that overlaps the
    fluid, at most three quarters. The PPE's slots hold 1.5× the lattice's count, so two thirds
    of them hold the lattice's count, a third over the convex edge's three quarters (measured
    at most 30 of 120 beside a channel's faces, 52 round a box's convex edges). Packing cuts the
    3D wall stage's triples by a third (``benchmarks/ghost_packing.py``); the 2D support's 30
    slots are left as they were."""
    return (2 * ppe_slots) // 3 if dim == 3 else None


def _ghosts_in_support(x, i, j, ok, feat_rows, support: float, n_slots: int):
    """The (link, neighbour) slots whose image M_k x_j lies inside the support of x_i, packed
    into ``n_slots`` per link in list order: (j, ok, neighbour slot, padding = K) of the packed
    slots and whether some link had more (PPE_SLOTS_OVERFLOW). Every triple left out has a
    kernel weight of exactly zero, so the operators are unchanged. The test keeps a slack of
    0.1 % of the support plus a few ulps of the coordinates, so that a triple the kernel still
    weights is kept however the distance is rounded here (from
    :func:`~jaxfsi.walls.ierp3d.image_distance_sq`, without the image) and in the kernel."""
    from ..walls import ierp3d  # packing is 3D only (mirror_slots)

    x_i = x[i]
    distance_sq = jax.vmap(ierp3d.image_distance_sq, in_axes=(None, None, 0))
    r_sq = jax.vmap(distance_sq)(feat_rows, x_i, x[j])
    ulps = 64.0 * jnp.finfo(x.dtype).eps * jnp.max(jnp.abs(x_i), axis=-1)
    reach = 1.001 * jnp.asarray(support, x.dtype) + ulps
    near = ok & (r_sq < (reach**2)[:, None])
    k = j.shape[1]
    col, too_many = _pack(jnp.broadcast_to(jnp.arange(k, dtype=j.dtype), j.shape), near, n_slots, k)
    return jnp.take_along_axis(j, jnp.clip(col, 0, k - 1), axis=1), col < k, col, too_many


def cut_across_walls(x, idx, rows, cand, feats):
    """``idx`` (N, S) with every pair whose line x_i → x_j crosses one of i's candidate segments
    dropped (set to the padding N): the fluid on the two sides of a wall thinner than the kernel's
    support must not interact through it (``WallSpec.thin``; 2D).

    Only near-wall rows can have such a pair, and the test is symmetric: a segment between i and
    j lies within the support of both, so each has it among its candidates.
    """
    n = x.shape[0]
    safe_rows = jnp.clip(rows, 0, n - 1)
    j = idx[safe_rows]  # (R, S)
    xi, xj = x[safe_rows][:, None, None, :], x[jnp.clip(j, 0, n - 1)][:, :, None, :]
    f = jnp.clip(cand, 0, feats.kind.shape[0] - 1)[:, None, :]  # (R, 1, C)
    a, b = feats.origin[f], feats.end[f]
    segment = (feats.kind[f] == ierp.KIND_POLYGON) & (cand < feats.kind.shape[0])[:, None, :]

    def side(p, q, r):  # sign of (q − p) × (r − p)
        return (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])

    crosses = ((side(a, b, xi) * side(a, b, xj) < 0.0) & (side(xi, xj, a) * side(xi, xj, b) < 0.0)
               & segment)
    cut = jnp.any(crosses, axis=-1)
    return idx.at[rows].set(jnp.where(cut, n, j), mode="drop")  # padding rows (= N) drop


def fluid_pairs(x, mask, idx, support: float, volume):
    """Fluid pair weights and each particle's kernel sum Σ V W (self included)."""
    n, dim = x.shape
    ok = (idx < n) & mask[jnp.clip(idx, 0, n - 1)] & mask[:, None]
    j = jnp.clip(idx, 0, n - 1)
    d = x[:, None, :] - x[j]
    w, gw, lap = _kernel_terms(d, support, dim, volume)
    okf = ok.astype(x.dtype)
    pairs = FluidPairs(j=j, ok=ok, gw=gw * okf[..., None], lap=lap * okf)
    wsum = volume * kernel.w(jnp.zeros((), x.dtype), support, dim) + jnp.sum(w * okf, axis=1)
    return pairs, wsum


def wall_pairs(x, v, mask, fluid: FluidPairs, feats, links: WallLinks, support: float, volume,
               gravity, dt, n_slots: int | None = None):
    """Mirrored pair weights for every (link, neighbour or self) triple, the wall part of each
    particle's kernel sum, and whether a link had more ghosts in its support than ``n_slots``
    (:func:`mirror_slots`; None keeps every neighbour slot). ``links`` come from
    :func:`wall_links`, ``v`` (m/s) and ``dt`` (s) enter the ghosts' pressure head (see
    :class:`WallPairs`)."""
    n, dim = x.shape
    n_feat = feats.kind.shape[0]
    real = links.particle < n
    i = jnp.clip(links.particle, 0, n - 1)
    feat_rows = jax.tree.map(lambda a: a[jnp.clip(links.feature, 0, n_feat - 1)], feats)
    j_nb, ok_nb, column, too_many = fluid.j[i], fluid.ok[i] & real[:, None], None, jnp.zeros((), bool)
    if n_slots is not None and n_slots < j_nb.shape[1]:
        j_nb, ok_nb, column, too_many = _ghosts_in_support(x, i, j_nb, ok_nb, feat_rows, support,
                                                           n_slots)
    j = jnp.concatenate([j_nb, i[:, None]], axis=1)
    ok = jnp.concatenate([ok_nb, mask[i][:, None]], axis=1) & real[:, None]

    def per_link(x_i, v_i, x_js, feat, ok_l):
        weight, x_m, v_wall, a_wall, normal = jax.vmap(lambda x_j: ierp.mirror(feat, x_i, x_j))(x_js)
        weight = weight * ok_l
        off = x_m - x_js
        carried = v_wall - a_wall * dt  # what fluid moving with the wall brings into the step
        approach = jnp.maximum(jnp.sum((v_i - carried) * off, axis=-1), 0.0)
        head = jnp.sum((gravity - a_wall) * off, axis=-1) + approach / dt
        return weight, x_m, v_wall, normal, head, ierp.nearest_point(feat, x_i)

    weight, x_m, v_wall, normal, head, contact = jax.vmap(per_link)(x[i], v[i], x[j], feat_rows, ok)
    w, gw, lap = _kernel_terms(x[i][:, None, :] - x_m, support, dim, volume)
    pairs = WallPairs(
        links=links,
        j=j,
        weight=weight,
        gw=gw * weight[..., None],
        lap=lap * weight,
        v_wall=v_wall,
        normal=normal,
        head=head * (weight != 0.0),
        contact=contact,
        column=column,
    )
    return pairs, pairs.to_particles(jnp.sum(w * weight, axis=1), n), too_many
