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


class WallPairs(eqx.Module):
    """Mirrored pairs: for every near-wall particle i (a row), every neighbour slot plus i itself
    (its own ghost), and every candidate feature.

    Only the R particles that have a candidate feature get a row (``near_wall_rows``): far from
    the walls every triple's weight is zero, and in a dam break nine particles in ten are far.

    Attributes:
        rows: (R,) the particle of each row (padding = N).
        j: (R, K+1) partner index (last slot is i itself).
        feature: (R, C) candidate feature ids (padding = n_features).
        weight: (R, K+1, C) IERP weight of the triple (0 where it does not act).
        gw: (R, K+1, C, dim) weight · V ∇_i W(x_i − M x_j).
        lap: (R, K+1, C) weight · V · 2|dW/dr|/r at the mirrored distance.
        v_wall: (R, K+1, C, dim) wall velocity where the pair interacts.
        normal: (R, K+1, C, dim) reflection normal (slip ghosts), zero for point mirrors.
        head: (R, K+1, C) [(g − a_wall) + max(0, (v_j − v_wall)·e)/Δt]·(M x_j − x_j) (m²/s²),
            e the unit vector from x_j to its mirror: the ghost's pressure exceeds p_j by ρ₀ times
            this, in the PPE's Laplacian and in the projection's gradient alike. It is the
            projection's Neumann condition — the wall-normal pressure gradient that cancels, within
            one step, gravity's pull and the particle's own approach towards the wall — carried
            across the mirror distance, and the only way the wall enters the PPE (the divergence's
            ghosts carry v_j unchanged). The gravity part holds still water up; the
            approach part is one-sided: walls push against an approach and never pull a particle
            that leaves (a wall has no tension).
        contact: (R, C, dim) nearest point of each feature to particle i (eq. 25's point).
    """

    rows: Int[Array, " r"]
    j: Int[Array, "r k1"]
    feature: Int[Array, "r c"]
    weight: Float[Array, "r k1 c"]
    gw: Float[Array, "r k1 c d"]
    lap: Float[Array, "r k1 c"]
    v_wall: Float[Array, "r k1 c d"]
    normal: Float[Array, "r k1 c d"]
    head: Float[Array, "r k1 c"]
    contact: Float[Array, "r c d"]

    def row_particles(self, n: int):
        """Each row's particle index clipped into range, and whether the row is real."""
        return jnp.clip(self.rows, 0, n - 1), self.rows < n

    def to_particles(self, per_row, n: int):
        """Scatter a per-row quantity (R, ...) onto the N particles (zero off the rows)."""
        out = jnp.zeros((n,) + per_row.shape[1:], per_row.dtype)
        return out.at[self.rows].add(per_row, mode="drop")


def near_wall_rows(cand, mask, n_features: int, capacity: int):
    """The particles with at least one candidate feature, packed into ``capacity`` rows (padding
    = N), and whether there were more of them than rows (the WALL_ROWS_OVERFLOW condition)."""
    near = jnp.any(cand < n_features, axis=1) & mask
    (rows,) = jnp.nonzero(near, size=capacity, fill_value=cand.shape[0])
    return rows.astype(jnp.int32), jnp.sum(near) > capacity


def _kernel_terms(d, support, dim, volume):
    """V W, V ∇W and V·2|W'|/r for separation vectors d = x_i − x_j."""
    r, r_safe = kernel.safe_norm(d)
    dw = kernel.dw_dr(r, support, dim)
    grad = (volume * dw / r_safe)[..., None] * d
    lap = volume * (-2.0 * dw / r_safe)
    return volume * kernel.w(r, support, dim), grad, lap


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


def wall_pairs(x, v, mask, fluid: FluidPairs, feats, cand, rows, support: float, volume, gravity,
               dt):
    """Mirrored pair weights for every (near-wall particle, neighbour or self, candidate feature)
    triple, and the wall part of each particle's kernel sum; ``rows`` come from
    :func:`near_wall_rows`, ``v`` (m/s) and ``dt`` (s) enter the ghosts' pressure head (see
    :class:`WallPairs`)."""
    n, dim = x.shape
    n_feat = feats.kind.shape[0]
    real = rows < n
    i = jnp.clip(rows, 0, n - 1)
    j = jnp.concatenate([fluid.j[i], i[:, None]], axis=1)
    ok = jnp.concatenate([fluid.ok[i], mask[i][:, None]], axis=1) & real[:, None]
    feature = jnp.where(real[:, None], cand[i], n_feat)
    cand_ok = feature < n_feat
    feat_rows = jax.tree.map(lambda a: a[jnp.clip(feature, 0, n_feat - 1)], feats)

    def per_particle(x_i, x_js, v_js, feat_i, ok_i, cand_ok_i):
        def per_feature(feat):
            return jax.vmap(lambda x_j: ierp.mirror(feat, x_i, x_j))(x_js)

        weight, x_m, v_wall, a_wall, normal = jax.vmap(per_feature, out_axes=1)(feat_i)
        contact = jax.vmap(lambda f: ierp.nearest_point(f, x_i))(feat_i)
        weight = weight * (ok_i[:, None] & cand_ok_i[None, :])
        off = x_m - x_js[:, None, :]
        approach = jnp.maximum(jnp.sum((v_js[:, None, :] - v_wall) * off, axis=-1), 0.0)
        head = jnp.sum((gravity - a_wall) * off, axis=-1) + approach / dt
        return weight, x_m, v_wall, normal, head, contact

    weight, x_m, v_wall, normal, head, contact = jax.vmap(per_particle)(
        x[i], x[j], v[j], feat_rows, ok, cand_ok
    )
    w, gw, lap = _kernel_terms(x[i][:, None, None, :] - x_m, support, dim, volume)
    pairs = WallPairs(
        rows=rows,
        j=j,
        feature=feature,
        weight=weight,
        gw=gw * weight[..., None],
        lap=lap * weight,
        v_wall=v_wall,
        normal=normal,
        head=head * (weight != 0.0),
        contact=contact,
    )
    return pairs, pairs.to_particles(jnp.sum(w * weight, axis=(1, 2)), n)
