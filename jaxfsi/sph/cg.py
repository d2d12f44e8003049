"""Matrix-free preconditioned conjugate gradients for the PPE, in float64.

A small capped CG (DESIGN.md §3.3): it reports its iteration count and final relative residual,
which neither ``jax.scipy.sparse.linalg.cg`` nor a float32 solve give reliably (§9), and it sits
under ``lax.custom_linear_solve`` so that reverse-mode gradients come from a second (transposed)
solve instead of differentiating through the ``while_loop``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax


def solve(matvec, b, *, x0, precondition, tol, maxiter: int):
    """Solve A x = b for symmetric positive-definite A given as ``matvec``.

    Args:
        matvec: x ↦ A x (float64 in, float64 out).
        b: right-hand side.
        x0: initial guess (warm start from the previous pressure).
        precondition: r ↦ M⁻¹ r, symmetric positive definite (Jacobi, or
            :class:`jaxfsi.sph.coarse.TwoLevel`).
        tol: stop when ‖r‖ ≤ tol ‖b‖ (plus a tiny absolute floor, since Dirichlet rows make b
            partly zero and ‖b‖ may vanish).
        maxiter: iteration cap (static).
    Returns:
        x, iterations, relative residual ‖b − A x‖ / ‖b‖.
    """
    def cg_loop(mv, rhs):
        b_norm = jnp.linalg.norm(rhs)
        threshold = tol * b_norm + 1e-30
        r0 = rhs - mv(x0)
        z0 = precondition(r0)
        init = (x0, r0, z0, jnp.vdot(r0, z0), jnp.vdot(r0, r0), jnp.int32(0))

        def cond(c):
            *_, rr, k = c
            return (k < maxiter) & (rr > threshold**2)

        def body(c):
            x, r, p, rz, _, k = c
            ap = mv(p)
            alpha = rz / jnp.vdot(p, ap)
            x = x + alpha * p
            r = r - alpha * ap
            z = precondition(r)
            # ‖r‖² is reduced here beside ⟨r, z⟩ rather than in the loop's condition: one pass
            # over r fewer per iteration.
            rz_new, rr = jnp.vdot(r, z), jnp.vdot(r, r)
            p = z + (rz_new / rz) * p
            return x, r, p, rz_new, rr, k + 1

        x, r, _, _, _, k = lax.while_loop(cond, body, init)
        rel = jnp.linalg.norm(r) / jnp.where(b_norm > 0, b_norm, 1.0)
        return x, (k, rel)

    x, (iterations, residual) = lax.custom_linear_solve(
        matvec, b, cg_loop, symmetric=True, has_aux=True
    )
    return x, jax.lax.stop_gradient(iterations), jax.lax.stop_gradient(residual)
