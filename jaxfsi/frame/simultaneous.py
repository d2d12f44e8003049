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
* A set acts on a few nodes (an element's two on a wall, two elements' four in a pair), so its
  force is held as blocks on those nodes, never as a vector of the whole frame. Only the sets with
  an impulse enter the solve: up to ``ACTIVE`` of them are gathered (the rest have α = 0 and
  change nothing), so that the solve, its right-hand sides A⁻¹ F_k and the sweeps scale with the
  contacts of the step rather than with the candidate slots; a step with more takes all slots.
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
from jaxtyping import Array, Bool, Float, Int

from .assembly import lumped_mass
from .contact import _safe_norm
from .linear import Tangent, eliminate_spares, equilibrated_solve, krylov_solve

SWEEPS = 30  # Gauss–Seidel sweeps over the contact sets per step
ACTIVE = 64  # sets with an impulse solved in a compact system (more: the full set of slots)


def step_solver(fphys, fmodel, conn, k_e, dt):
    """The solve X = A⁻¹ C of the step's operator A = M + β Δt² K (n = nodes · ndof) for
    right-hand sides ``C`` (n, k), from the element tangents ``k_e`` (el, nd, nd) at the step's
    start, by the frame's own linear solver: one LU of the assembled A (dense frames), or the
    block-Jacobi preconditioned Krylov method of :mod:`.linear` on A's element and node blocks,
    never assembled (``FrameSpec.linear_solver``); fracture's spare node slots are eliminated
    before the LU (:class:`.linear.SpareBlock`). Returns solve: C ↦ (X, converged), X zero on
    held DOFs and massless slots (their rows of C are not used)."""
    nn, ndof = fphys.n_nodes, fphys.ndof
    n = nn * ndof
    mass = lumped_mass(fphys, fmodel, conn)
    k_e = fmodel.newmark_beta * dt**2 * jnp.where(fmodel.mask[:, None, None], k_e, 0.0)
    free = ~fmodel.fixed.reshape(-1) & (mass.reshape(-1) > 0.0)
    operator = Tangent(element=k_e, node=jax.vmap(jnp.diag)(mass), conn=conn)
    if fphys.matrix_free:
        def solve(c):
            x, ok, _ = krylov_solve(operator, jnp.where(free, c.T, 0.0), ~free, tol=fmodel.krylov_tol,
                                    max_iter=fphys.krylov_max_iter, symmetric=fphys.dim == 2)
            return jnp.where(free[:, None], x.T, 0.0), ok
        return solve
    if fphys.spare_nodes:  # the LU on the frame's own nodes, fracture's spare slots eliminated
        one = eliminate_spares(operator, free, nn - fphys.spare_nodes).solve
    else:
        a = jnp.where(free[:, None] & free[None, :], operator.dense(), jnp.eye(n, dtype=k_e.dtype))
        one = lambda col: equilibrated_solve(a, col)  # noqa: E731

    def solve(c):
        x = jax.vmap(one, 1, 1)(jnp.where(free[:, None], c, 0.0))  # one LU
        return jnp.where(free[:, None], x, 0.0), jnp.bool_(True)
    return solve


def delassus(forces, nodes, v_pred, solve, dt) -> tuple[Float[Array, " k"], Float[Array, "k k"], Bool[Array, ""]]:
    """The sets' mode velocities b = F·ṽ (k,) and Delassus operator W = Δt F A⁻¹ Fᵀ (k, k) from
    their nodal forces ``forces`` (k, m, ndof) on ``nodes`` (k, m), the predicted velocities
    ``v_pred`` (nodes, ndof) and the step's solve (:func:`step_solver`), and whether it converged."""
    nn, ndof = v_pred.shape
    k = forces.shape[0]
    b = jnp.einsum("kmd,kmd->k", forces, v_pred[nodes])
    columns = jnp.zeros((nn, ndof, k), forces.dtype).at[nodes, :, jnp.arange(k)[:, None]].add(forces)
    columns = columns.reshape(nn * ndof, k)
    solved, ok = solve(columns)
    return b, dt * columns.T @ solved, ok


def set_scales(forces, nodes, v_pred, solve, e, dt) -> tuple[Float[Array, " k"], Bool[Array, ""]]:
    """The scales α (k,) of the sets' normal forces ``forces`` (k, m, ndof) on ``nodes`` (k, m) held
    over the step (see the module docstring), and whether the step's solve converged: the sets
    with a force, up to ``ACTIVE``, gathered into a compact system; a step with more solves all k."""
    used = jnp.any(forces != 0.0, axis=(1, 2))
    k = forces.shape[0]

    def solved(f, nd, on):
        b, w, ok = delassus(f, nd, v_pred, solve, dt)
        return scales(b, w, on, e), ok

    if k <= ACTIVE:
        return solved(forces, nodes, used)

    def compact():
        idx = jnp.nonzero(used, size=ACTIVE, fill_value=0)[0]
        on = jnp.arange(ACTIVE) < jnp.sum(used)
        alpha, ok = solved(jnp.where(on[:, None, None], forces[idx], 0.0), nodes[idx], on)
        return jnp.zeros(k, forces.dtype).at[idx].add(jnp.where(on, alpha, 0.0)), ok

    return jax.lax.cond(jnp.sum(used) <= ACTIVE, compact, lambda: solved(forces, nodes, used))


def scales(b, w, used, e) -> Float[Array, " k"]:
    """The scales α (k,) of the sets of mode velocities ``b`` (k,), Delassus operator ``w`` (k, k)
    and the restitution e (see the module docstring); ``used`` (k,): the sets with a force (an
    empty slot keeps α = 0)."""
    diag = jnp.diagonal(w)
    usable = used & (diag > 0.0)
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
    return toward_explicit((1.0 + e) * best * alpha, b, w, used)


def toward_explicit(alpha, b, w, used) -> Float[Array, " k"]:
    """The point α + t max(1 − α, 0), t ∈ [0, 1] as large as the energy allows, from the solved
    scales α up towards the sets' own impulses where those are larger (α = 1): the largest t at
    which the energy change ΔK = α·b + ½ αᵀWα stays ≤ 0 (a quadratic in t; ΔK ≤ 0 at t = 0).
    Impulses sized alone that are firmer than the solve's and together add no energy are kept
    (t = 1: an elastic rod pushing on in a long impact is stopped step by step more firmly than
    the one-step solve would); where they would, the solve's share takes over as far as needed;
    a set sized too weakly alone takes the solve's. Empty slots (not ``used``) stay 0."""
    d = jnp.where(used, jnp.maximum(1.0 - alpha, 0.0), 0.0)  # only up towards an impulse larger than solved
    grad = b + w @ alpha
    q0 = jnp.minimum(alpha @ b + 0.5 * alpha @ w @ alpha, 0.0)
    q1, q2 = grad @ d, 0.5 * d @ w @ d
    curved = q2 > 0.0
    # the discriminant is 0 where no scale moves (d = 0): √ is kept off it, whose infinite slope
    # times the zero cotangent of the branch not taken would make reverse-mode gradients NaN
    disc = q1 * q1 - 4.0 * q2 * q0
    real = disc > 0.0
    root = (-q1 + jnp.where(real, jnp.sqrt(jnp.where(real, disc, 1.0)), 0.0)) / jnp.where(curved, 2.0 * q2, 1.0)
    flat = jnp.where(q1 <= 0.0, 1.0, -q0 / jnp.where(q1 > 0.0, q1, 1.0))
    t = jnp.clip(jnp.where(curved, root, flat), 0.0, 1.0)
    return alpha + t * d


def grip(alpha, normal, push, e) -> Float[Array, " k"]:
    """The scales of the sets' friction forces (k,): the ratio of a set's solved normal force to the
    one its friction was sized on, (α_k |N_k| + |S_k|)/(|N_k| + |S_k|) (N_k the normal impulse's
    nodal force ``normal``, S_k the push-out's ``push``, (k, m, ndof)), so that sliding friction stays μ times
    the solved normal force (Coulomb), at most 2/(1 + e): the stick cap (1 + e) m |v_t| turns the
    slip of the set's mode into −e times itself, and scaled by 2/(1 + e) it reverses the slip at its
    own speed, no faster (no energy gained along the slip)."""
    size_n, size_s = (_safe_norm(f.reshape(f.shape[0], -1)) for f in (normal, push))
    total = size_n + size_s
    ratio = jnp.where(total > 0.0, (alpha * size_n + size_s) / jnp.where(total > 0.0, total, 1.0), 0.0)
    return jnp.minimum(ratio, 2.0 / (1.0 + e))
