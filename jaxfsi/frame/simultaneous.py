"""All contact impulses of a step sized together (paper §3(2), eq. (15) for many contacts at once).

Each contact set — an element's particles touching one wall, or the particle pairs of two members
— first gets its impulse alone (:mod:`.contact`, :mod:`.member_contact`), as the nodal force F_k
it would apply over the step. Sets that act on the same nodes at once (a pile, a collapsing
building) would each remove their approach alone and together overshoot, adding energy. Here each
set's force keeps its shape and is scaled by α_k ≥ 0, the scales solved together:

* The step's operator A = M + β Δt² K (lumped mass, element tangents at the step's start, held
  DOFs removed) maps a force held over the step to the velocity change Δt A⁻¹ F over this step and
  the (1 − γ) share of the next (:mod:`.effective_mass`). A set's mode velocity is b_k = F_k·ṽ (ṽ the
  Newmark predictor), and the Delassus operator W_kl = Δt F_k A⁻¹ F_l couples the sets through the
  whole frame, not only through the touched elements.
* The inelastic impulses α⁰ ≥ 0 minimise q(α) = α·b + ½ αᵀWα (the kinetic energy change in the
  metric of A): projected Gauss–Seidel, ``SWEEPS`` fixed sweeps (static shapes, traced and
  differentiable through ``lax.fori_loop``). Each coordinate step lowers q from q(0) = 0.
* Restitution after Poisson: the impulse α = (1 + e) c α⁰, with c = −α⁰·b / (α⁰ᵀWα⁰) the best scale
  along α⁰ (1 at convergence). Then the energy change is ½ (e² − 1) c² α⁰ᵀWα⁰ ≤ 0 at any number of
  sweeps: the impulses together never add kinetic energy, and a single set rebounds its mode at
  exactly e (the explicit impulse when that was already exact: α = 1).
* Then each scale moves up towards its set's own impulse (α_k = 1) where that is larger, as far as
  the energy change stays ≤ 0 (:func:`toward_explicit`).
* The stabilising push-out is not part of the solve (its work is booked apart). Friction of each
  set follows its normal force, impulse and push-out together (:func:`grip`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .assembly import lumped_mass
from .contact import _safe_norm

SWEEPS = 30  # Gauss–Seidel sweeps over the contact sets per step


def step_inverse(fphys, fmodel, conn, k_e, dt) -> Float[Array, "n n"]:
    """A⁻¹ = (M + β Δt² K)⁻¹ of the whole frame on its free DOFs (n = nodes · ndof; zero on held
    DOFs and massless slots), from the element tangents ``k_e`` (el, nd, nd) at the step's start."""
    nn, ndof = fphys.n_nodes, fphys.ndof
    n = nn * ndof
    mass = lumped_mass(fphys, fmodel, conn).reshape(-1)
    dofs = (conn[:, :, None] * ndof + jnp.arange(ndof)[None, None, :]).reshape(conn.shape[0], -1)  # (el, nd)
    k_e = jnp.where(fmodel.mask[:, None, None], k_e, 0.0)
    stiff = jnp.zeros((n, n), k_e.dtype).at[dofs[:, :, None], dofs[:, None, :]].add(k_e)
    free = ~fmodel.fixed.reshape(-1) & (mass > 0.0)
    both = free[:, None] & free[None, :]
    operator = jnp.where(both, jnp.diag(mass) + fmodel.newmark_beta * dt**2 * stiff, jnp.eye(n, dtype=k_e.dtype))
    return jnp.where(both, jnp.linalg.inv(operator), 0.0)


def scales(forces, v_pred, a_inv, e, dt) -> Float[Array, " k"]:
    """The scales α (k,) of the sets' nodal forces ``forces`` (k, n) held over the step, from the
    predicted velocities ``v_pred`` (n,), A⁻¹ (n, n) and the restitution e (see the module
    docstring). A set without force (an empty slot) keeps α = 0."""
    b = forces @ v_pred
    w = dt * (forces @ a_inv) @ forces.T
    diag = jnp.diagonal(w)
    usable = diag > 0.0
    inv_diag = jnp.where(usable, 1.0 / jnp.where(usable, diag, 1.0), 0.0)

    def sweep(_, carry):
        def one(k, carry):
            alpha, r = carry  # r = b + W α
            new = jnp.maximum(alpha[k] - r[k] * inv_diag[k], 0.0)
            return alpha.at[k].set(new), r + w[:, k] * (new - alpha[k])
        return jax.lax.fori_loop(0, b.shape[0], one, carry)

    alpha, _ = jax.lax.fori_loop(0, SWEEPS, sweep, (jnp.zeros_like(b), b))
    curvature = alpha @ w @ alpha
    ok = curvature > 0.0
    best = jnp.where(ok, -(alpha @ b) / jnp.where(ok, curvature, 1.0), 0.0)
    return toward_explicit((1.0 + e) * best * alpha, b, w, forces)


def toward_explicit(alpha, b, w, forces) -> Float[Array, " k"]:
    """The point α + t max(1 − α, 0), t ∈ [0, 1] as large as the energy allows, from the solved
    scales α up towards the sets' own impulses where those are larger (α = 1): the largest t at
    which the energy change ΔK = α·b + ½ αᵀWα stays ≤ 0 (a quadratic in t; ΔK ≤ 0 at t = 0).
    Impulses sized alone that are firmer than the solve's and together add no energy are kept
    (t = 1: an elastic rod pushing on in a long impact is stopped step by step more firmly than
    the one-step solve would); where they would, the solve's share takes over as far as needed;
    a set sized too weakly alone takes the solve's. Empty slots stay 0."""
    used = jnp.any(forces != 0.0, axis=1)
    d = jnp.where(used, jnp.maximum(1.0 - alpha, 0.0), 0.0)  # only up towards an impulse larger than solved
    grad = b + w @ alpha
    q0 = jnp.minimum(alpha @ b + 0.5 * alpha @ w @ alpha, 0.0)
    q1, q2 = grad @ d, 0.5 * d @ w @ d
    curved = q2 > 0.0
    root = (-q1 + jnp.sqrt(jnp.maximum(q1 * q1 - 4.0 * q2 * q0, 0.0))) / jnp.where(curved, 2.0 * q2, 1.0)
    flat = jnp.where(q1 <= 0.0, 1.0, -q0 / jnp.where(q1 > 0.0, q1, 1.0))
    t = jnp.clip(jnp.where(curved, root, flat), 0.0, 1.0)
    return alpha + t * d


def grip(alpha, normal, push, e) -> Float[Array, " k"]:
    """The scales of the sets' friction forces (k,): the ratio of a set's solved normal force to the
    one its friction was sized on, (α_k |N_k| + |S_k|)/(|N_k| + |S_k|) (N_k the normal impulse's
    nodal force ``normal``, S_k the push-out's ``push``, (k, n)), so that sliding friction stays μ times
    the solved normal force (Coulomb), at most 2/(1 + e): the stick cap (1 + e) m |v_t| turns the
    slip of the set's mode into −e times itself, and scaled by 2/(1 + e) it reverses the slip at its
    own speed, no faster (no energy gained along the slip)."""
    size_n, size_s = _safe_norm(normal), _safe_norm(push)
    total = size_n + size_s
    ratio = jnp.where(total > 0.0, (alpha * size_n + size_s) / jnp.where(total > 0.0, total, 1.0), 0.0)
    return jnp.minimum(ratio, 2.0 / (1.0 + e))
