"""The linear solve of each equilibrium iteration: dense LU for small frames, matrix-free Krylov
for large ones (``FrameSpec.linear_solver``, ``matrix_free_above``).

The step's Jacobian ∂g/∂Δ is held as a :class:`Tangent`: one (2·ndof)² block per element (the
consistent tangent of its incremental potential, eq. (12)) and one ndof² block per node (mass,
damping and the load terms of the node residual). The dense path assembles it, as small frames
have always done; the matrix-free path applies it by gathering each element's two nodes, one
batched block product and a scatter-add, so that its memory grows with the number of elements and
not with its square (a 3D frame of 10k elements has 60k unknowns: 29 GB dense, 12 MB in blocks).

Krylov method: the system is scaled symmetrically by its diagonal (axial EA/L, bending EI/L³ and
rotational rows differ by many orders), preconditioned by the inverses of its node blocks (block
Jacobi: each node's translation–rotation coupling solved exactly) and solved in float64 by CG where
the Jacobian is symmetric (2D: a Hessian plus a diagonal mass) or by BiCGStab in 3D, whose
rotational rows carry the non-symmetric T(w)ᵀ of the spin increments (see ``loads.node_residual``).
``lineax`` differentiates the solve implicitly (a second solve), so gradients never cross its loop.
Convergence is judged on the true residual of the returned solution, ‖J x − b‖∞ ≤ 10·tol·‖b‖∞,
whatever the method reports (a breakdown to NaN reports success in lineax's CG).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
from jaxtyping import Array, Bool, Float, Int


class Tangent(eqx.Module):
    """∂g/∂Δ as blocks: ``element`` (el, 2·ndof, 2·ndof) on the DOFs of the element's two end nodes
    ``conn`` (el, 2), plus ``node`` (nodes, ndof, ndof) on each node's own DOFs (N/m, N, N·m/rad)."""

    element: Float[Array, "el nd nd"]
    node: Float[Array, "nodes ndof ndof"]
    conn: Int[Array, "el 2"]

    def matvec(self, v: Float[Array, " n"]) -> Float[Array, " n"]:
        """J v without assembling J: gather, one block product per element, scatter-add."""
        nn, ndof = self.node.shape[:2]
        vn = v.reshape(nn, ndof)
        f_e = jnp.einsum("eij,ej->ei", self.element, vn[self.conn].reshape(self.conn.shape[0], -1))
        out = jnp.einsum("nij,nj->ni", self.node, vn).at[self.conn].add(f_e.reshape(-1, 2, ndof))
        return out.reshape(-1)

    def node_blocks(self) -> Float[Array, "nodes ndof ndof"]:
        """The diagonal ndof² blocks of the assembled J (the block-Jacobi preconditioner's)."""
        ndof = self.node.shape[1]
        k = self.element.reshape(-1, 2, ndof, 2, ndof)
        return self.node.at[self.conn[:, 0]].add(k[:, 0, :, 0]).at[self.conn[:, 1]].add(k[:, 1, :, 1])

    def dense(self) -> Float[Array, "n n"]:
        """The assembled J (n = nodes·ndof)."""
        nn, ndof = self.node.shape[:2]
        idx = (self.conn[:, :, None] * ndof + jnp.arange(ndof)).reshape(self.conn.shape[0], -1)
        node_idx = jnp.arange(nn)[:, None] * ndof + jnp.arange(ndof)
        j = jnp.zeros((nn * ndof, nn * ndof), self.element.dtype)
        j = j.at[node_idx[:, :, None], node_idx[:, None, :]].add(self.node)
        return j.at[idx[:, :, None], idx[:, None, :]].add(self.element)


def equilibrated_solve(a, b):
    """Solve a x = b after symmetric Jacobi scaling: axial (EA/L) and bending (EI/L³) stiffnesses
    and rotational DOFs differ by many orders, and the unscaled LU loses that many digits."""
    d = jnp.abs(jnp.diagonal(a))
    scale = jnp.where(d > 0, 1.0 / jnp.sqrt(jnp.where(d > 0, d, 1.0)), 1.0)
    return scale * jnp.linalg.solve(a * scale[:, None] * scale[None, :], b * scale)


def dense_bordered(tangent: Tangent, gf, pf, free, c, dc_ddelta, dc_dlam):
    """The Newton correction (Δ, λ) of the bordered system [J p; cᵀ q] = −[g; c] by LU, held rows
    replaced by the identity. Returns (dΔ, dλ, ok = True, 0 iterations)."""
    n = gf.shape[0]
    jac = jnp.where(free[:, None] & free[None, :], tangent.dense(), jnp.eye(n, dtype=gf.dtype))
    top = jnp.concatenate([jac, pf[:, None]], 1)
    bottom = jnp.concatenate([dc_ddelta, dc_dlam[None]])[None]
    step = equilibrated_solve(jnp.concatenate([top, bottom], 0), -jnp.concatenate([gf, c[None]]))
    return step[:n], step[n], jnp.bool_(True), jnp.int32(0)


def krylov_solve(tangent: Tangent, rhs, held: Bool[Array, " n"], *, tol, max_iter: int, symmetric: bool):
    """Solve J x = rhs on the free DOFs (x = rhs on ``held`` ones) matrix-free, in float64.

    ``rhs`` may carry a leading batch axis (several right-hand sides, one operator).
    Returns (x, ok, iterations): ok when every solution is finite with ‖J x − b‖∞ ≤ 10·tol·‖b‖∞
    on the scaled system."""
    f64 = jnp.float64
    t = jax.tree.map(lambda a: a.astype(f64) if jnp.issubdtype(a.dtype, jnp.floating) else a, tangent)
    nn, ndof = t.node.shape[:2]
    free = ~held
    blocks = t.node_blocks()
    d = jnp.abs(jnp.diagonal(blocks, axis1=1, axis2=2).reshape(-1))
    scale = jnp.where(free & (d > 0), 1.0 / jnp.sqrt(jnp.where(d > 0, d, 1.0)), 1.0)

    def op(y):
        return jnp.where(free, scale * t.matvec(jnp.where(free, scale * y, 0.0)), y)

    # block-Jacobi on the scaled system; held DOFs decouple to identity rows and columns
    s_n, f_n = scale.reshape(nn, ndof), free.reshape(nn, ndof)
    pair = f_n[:, :, None] & f_n[:, None, :]
    eye = jnp.eye(ndof, dtype=f64)
    # the preconditioner changes the path to the solution, not the solution: no gradient flows
    # through it (and lineax differentiates only the operator and the right-hand side)
    inv = jax.lax.stop_gradient(jnp.linalg.inv(jnp.where(pair, s_n[:, :, None] * blocks * s_n[:, None, :], eye)))

    def prec(y):
        return jnp.einsum("nij,nj->ni", inv, y.reshape(nn, ndof)).reshape(-1)

    structure = jax.ShapeDtypeStruct((nn * ndof,), f64)
    tags = lx.positive_semidefinite_tag if symmetric else ()
    operator = lx.FunctionLinearOperator(op, structure, tags)
    preconditioner = lx.FunctionLinearOperator(prec, structure, tags)

    def one(b):
        atol = jax.lax.stop_gradient(tol * jnp.max(jnp.abs(b)))  # a stopping rule, not a function of b
        solver = (lx.CG if symmetric else lx.BiCGStab)(rtol=jax.lax.stop_gradient(tol), atol=atol, max_steps=max_iter)
        sol = lx.linear_solve(operator, b, solver, options={"preconditioner": preconditioner}, throw=False)
        y = sol.value
        residual = jnp.max(jnp.abs(op(y) - b))
        ok = jnp.all(jnp.isfinite(y)) & (residual <= 10.0 * atol + jnp.finfo(f64).tiny)
        return jnp.where(free, scale * y, y), ok, sol.stats["num_steps"]

    b = jnp.where(free, scale * rhs.astype(f64), rhs.astype(f64))
    x, ok, steps = jax.vmap(one)(b) if b.ndim == 2 else one(b)
    return x.astype(rhs.dtype), jnp.all(ok), jnp.sum(steps).astype(jnp.int32)


def krylov_bordered(tangent: Tangent, gf, pf, free, c, control_dof: int, *, tol, max_iter: int, symmetric: bool):
    """The Newton correction (dΔ, dλ) of the bordered system, matrix-free.

    Load control (``control_dof`` < 0; dynamics too): the constraint λ = target fixes dλ = −c and
    one solve J dΔ = −(g + p dλ) remains. Displacement control of DOF k: dΔ_k = −c is known, and
    with k held, J a = −(g + J e_k dΔ_k) and J b = p (two right-hand sides, one operator) give
    dΔ = a + e_k dΔ_k − b dλ, dλ from row k, (J(a + e_k dΔ_k))_k + g_k = dλ (J b − p)_k. Holding k
    keeps the operator non-singular on a collapse plateau, where J itself is singular (a mechanism)
    and only the bordered system is not.
    Returns (dΔ, dλ, ok, Krylov iterations)."""
    held = ~free
    if control_dof < 0:
        dlam = -c
        x, ok, steps = krylov_solve(tangent, jnp.where(free, -(gf + pf * dlam), 0.0), held, tol=tol,
                                    max_iter=max_iter, symmetric=symmetric)
        return x, dlam, ok, steps
    e_k = jnp.zeros_like(gf).at[control_dof].set(1.0)
    held_k = held | (e_k > 0)
    u_k = -c * e_k
    rhs = jnp.stack([-(gf + tangent.matvec(u_k)), pf])
    x, ok, steps = krylov_solve(tangent, jnp.where(held_k, 0.0, rhs), held_k, tol=tol, max_iter=max_iter,
                                symmetric=symmetric)
    u, b = x[0] + u_k, x[1]
    dlam = (gf[control_dof] + tangent.matvec(u)[control_dof]) / (tangent.matvec(b)[control_dof] - pf[control_dof])
    return u - b * dlam, dlam, ok & jnp.isfinite(dlam), steps
