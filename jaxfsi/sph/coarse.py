"""Two-level preconditioner for the PPE: Jacobi plus a coarse correction on particle aggregates.

Jacobi-CG needs about 3·sqrt(N) iterations (138 at 2.5k particles, 494 at 40k), because the
smooth part of the pressure error — spread over the whole body of water — is only reduced by one
neighbour hop per iteration. The additive two-level preconditioner

    M⁻¹ r = D⁻¹ r + Z E⁻¹ Zᵀ r,    E = Zᵀ A Z,

removes that part in one step: Z is the indicator of particle aggregates (groups of about
``size`` particles neighbouring in space), E the Galerkin coarse operator, inverted once per step
(Cholesky, then E⁻¹ explicitly: each CG iteration then applies it as one matrix-vector product,
where two triangular solves ran at a fraction of that speed on the CPU). M⁻¹ is symmetric positive
definite whenever A is, so CG stays CG. The aggregates are consecutive runs of the particles
sorted along a Morton (Z-order) curve: compact in space, of equal size, and a static count,
whatever the flow does.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import scipy.linalg  # noqa: F401  (loads the OpenBLAS that jaxlib's CPU LAPACK calls)
from threadpoolctl import ThreadpoolController


def _single_threaded_lapack() -> None:
    """Run scipy's bundled OpenBLAS, which jaxlib's CPU LAPACK (the coarse Cholesky) calls, on
    one thread. Its workers busy-wait, and beside XLA's own threads they oversubscribe the cores:
    a 313 × 313 factorisation measured 150–380 ms instead of 1 ms on two busy cores. The coarse
    matrices are small enough for one thread. numpy's own OpenBLAS is left as it is."""
    for lib in ThreadpoolController().lib_controllers:
        if "scipy.libs" in lib.filepath or "scipy/.dylibs" in lib.filepath:
            lib.set_num_threads(1)


_single_threaded_lapack()

#: Bits per axis of the Morton code (2D: 2 × 31, 3D: 3 × 21 bits of an int64 code).
_BITS = {2: 31, 3: 21}


def _spread_bits(q, dim: int):
    """Put the bits of q (int64) ``dim`` apart, so that interleaving axes is a shift and an OR."""
    out = jnp.zeros_like(q)
    for bit in range(_BITS[dim]):
        out = out | (((q >> bit) & 1) << (dim * bit))
    return out


def morton_order(x, live):
    """Indices that sort the live particles along a Morton curve (padding last)."""
    dim = x.shape[1]
    xs = jnp.where(live[:, None], x, jnp.inf)
    lo = jnp.min(xs, axis=0)
    span = jnp.max(jnp.where(live[:, None], x, -jnp.inf), axis=0) - lo
    top = 2 ** _BITS[dim] - 1
    q = jnp.clip((x - lo) / jnp.maximum(jnp.max(span), 1e-30) * top, 0, top)
    q = jnp.where(live[:, None], q, 0).astype(jnp.int64)
    code = jnp.zeros(x.shape[0], jnp.int64)
    for axis in range(dim):
        code = code | (_spread_bits(q[:, axis], dim) << axis)
    return jnp.argsort(jnp.where(live, code, jnp.iinfo(jnp.int64).max))


def aggregates(x, live, n_coarse: int):
    """Aggregate id of each particle: runs of ceil(N/n_coarse) along the Morton order; padding
    gets the id ``n_coarse`` (outside every aggregate)."""
    n = x.shape[0]
    size = -(-n // n_coarse)
    order = morton_order(x, live)
    rank = jnp.zeros(n, jnp.int32).at[order].set(jnp.arange(n, dtype=jnp.int32))
    return jnp.where(live, rank // size, n_coarse)


class TwoLevel(eqx.Module):
    """M⁻¹ = D⁻¹ + Z E⁻¹ Zᵀ for A q = Σ_k c_ik (q_i − q_jk) + d_i q_i (see the module).

    Attributes:
        inv_diag: (N,) 1 / A_ii.
        agg: (N,) aggregate of each particle (``n_coarse`` for padding).
        coarse_inverse: (M, M) E⁻¹, symmetric.
    """

    inv_diag: jax.Array
    agg: jax.Array
    coarse_inverse: jax.Array

    def __call__(self, r):
        n_coarse = self.coarse_inverse.shape[0]
        r_coarse = jax.ops.segment_sum(r, self.agg, num_segments=n_coarse + 1)[:n_coarse]
        y = self.coarse_inverse @ r_coarse
        return self.inv_diag * r + jnp.append(y, 0.0)[self.agg]


def galerkin(coef, j, deficit, agg, n_coarse: int):
    """E = Zᵀ A Z for A q = Σ_k c_ik (q_i − q_jk) + d_i q_i, assembled from the pair weights
    (an aggregate holding no particle gets a unit diagonal, which leaves it inert)."""
    width = n_coarse + 1
    a_i = jnp.broadcast_to(agg[:, None], j.shape)
    a_j = agg[j]
    e = jnp.zeros(width * width, coef.dtype)
    e = e.at[agg * width + agg].add(jnp.sum(coef, axis=1) + deficit)
    e = e.at[(a_i * width + a_j).reshape(-1)].add(-coef.reshape(-1))
    e = e.reshape(width, width)[:n_coarse, :n_coarse]
    empty = jax.ops.segment_sum(jnp.ones_like(deficit), agg, num_segments=width)[:n_coarse] == 0
    return e + jnp.diag(empty.astype(coef.dtype))


def two_level(coef, j, deficit, diag, x, live, n_coarse: int) -> TwoLevel:
    """Build the preconditioner for one step's PPE. ``coef`` and ``deficit`` must vanish on
    padding rows and columns (``live`` false), as in :func:`jaxfsi.sph.isph.solve_pressure`."""
    agg = aggregates(x, live, n_coarse)
    e = galerkin(coef, j, deficit, agg, n_coarse)
    inverse = jax.scipy.linalg.cho_solve((jnp.linalg.cholesky(e), True), jnp.eye(n_coarse, dtype=e.dtype))
    # Symmetrised, so that M⁻¹ is symmetric to round-off as CG requires.
    return TwoLevel(inv_diag=1.0 / diag, agg=agg, coarse_inverse=0.5 * (inverse + inverse.T))
