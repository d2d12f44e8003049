"""Derivatives of a step's equilibrium solution by the implicit function theorem.

The Newton iterations of a frame step (a ``while_loop``, which reverse mode cannot cross) run on
parameters without tangents; their solution z* = (Δ*, λ*) of F(z, θ) = 0 is then given the
derivative dz* = −F_z⁻¹ F_θ dθ, one bordered linear solve by the step's own solver (dense LU or
matrix-free Krylov) with the Jacobian F_z at z*. Reverse mode needs the transposed solve, which is
built here from the same solver. Where a hinge switches within the step, F is the one of the
branch taken (the section matrices of the step's start), and so is the gradient.

F is the system of the iterations: on free DOFs the step residual g(Δ, λ) (N, N·m), on held DOFs
Δ itself (always zero), and the constraint c(Δ, λ) that closes λ (load or displacement control).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from jax.extend import core as jex_core

from .linear import Tangent


def hoist(fn, *example):
    """``fn`` with every value it closes over (parameters, connectivity, masks) made explicit:
    (converted, consts) with converted(*args, *consts) = fn(*args). ``jax.closure_convert`` hoists
    only the values that can carry tangents and leaves integer ones inside, where the backward
    pass, traced outside the step's scan, would meet them as leaked tracers."""
    closed, out_shape = jax.make_jaxpr(fn, return_shape=True)(*example)
    out_tree = jax.tree.structure(out_shape)
    n_args = len(example)

    def converted(*args_and_consts):
        args, consts = args_and_consts[:n_args], args_and_consts[n_args:]
        out = jex_core.jaxpr_as_fun(jex_core.ClosedJaxpr(closed.jaxpr, list(consts)))(*jax.tree.leaves(args))
        return jax.tree.unflatten(out_tree, out)

    return converted, tuple(closed.consts)


def transpose(tangent: Tangent) -> Tangent:
    """Jᵀ in the same blocks: each element's and node's block transposed."""
    return Tangent(element=jnp.swapaxes(tangent.element, -1, -2), node=jnp.swapaxes(tangent.node, -1, -2),
                   conn=tangent.conn)


def _residual(equations, free, delta, lam, consts):
    """(F on the DOFs, F of the constraint, the full residual g for the reactions)."""
    g, _, _, _, c, _, _ = equations(delta, lam, *consts)
    return jnp.where(free, g, delta), c, g


@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 1, 2, 3))
def root(equations, solve, matrix_free: bool, control_dof: int, free, solution, consts, solve_consts):
    """``solution`` = (Δ*, λ*, g*) of converged iterations, made differentiable in ``consts``.

    Args:
        equations: (Δ, λ, *consts) ↦ (g, tangent, ∂g/∂λ, scale, c, ∂c/∂Δ, ∂c/∂λ), closure-converted.
        solve: the step's bordered solver, (tangent, g, p, c, ∂c/∂Δ, ∂c/∂λ, *solve_consts) ↦
            (dΔ, dλ, ok, iterations) with [J p; ∂c/∂Δᵀ ∂c/∂λ][dΔ; dλ] = −[g; c].
        matrix_free, control_dof: which solver that is and the controlled DOF (−1: load control);
            the transposed solve depends on both.
        free: DOFs that are not held.
    Returns ``solution`` unchanged: the value is the iterations'; only its derivative is new."""
    return solution


def _flat(solver):
    """A solver of (y_Δ, y_λ) as one of the stacked vector [y_Δ; y_λ]: ``custom_linear_solve``
    transposes only right-hand sides that are linear in the tangents throughout, and y_λ alone
    is often a constant zero (a load factor that no parameter moves)."""

    def flat(y):
        xd, xl = solver((y[:-1], y[-1]))
        return jnp.concatenate([xd, xl[None]])

    return flat


def _bordered(tangent, pf, dcd, dcl, free):
    """[v_Δ; v_λ] ↦ F_z v for the system as the solvers see it: held rows and columns the identity."""

    def matvec(v):
        vd, vl = v[:-1], v[-1]
        jv = tangent.matvec(jnp.where(free, vd, 0.0)) + pf * vl
        return jnp.concatenate([jnp.where(free, jv, vd), (jnp.vdot(dcd, vd) + dcl * vl)[None]])

    return matvec


def _transposed_solver(solve, tangent, pf, dcd, dcl, free, matrix_free, control_dof):
    """y ↦ F_z⁻ᵀ y from the step's solver. Dense: the bordered matrix transposed is again bordered
    (column ∂c/∂Δ, row p). Matrix-free the solver knows only its own border (λ given under load
    control; the controlled DOF k held under displacement control, which keeps the operator
    non-singular on a collapse plateau), so the transposed border is closed by hand:
    load control  Jᵀ w = y_Δ, w_λ = (y_λ − p·w) / ∂c/∂λ;
    displacement control  w = a + w_k (e_k − b) with (Jᵀ)_QQ a = y_Q, (Jᵀ)_QQ b = (Jᵀ)_Qk
    (Q: free DOFs other than k), w_k from p·w = y_λ, and w_λ from row k."""
    t_t = transpose(tangent)
    zero = jnp.zeros_like(pf)

    if not matrix_free:
        def dense(y):
            yd, yl = y
            wd, wl, _, _ = solve(t_t, -yd, dcd, -yl, pf, dcl)
            return jnp.where(free, wd, yd), wl
        return dense

    if control_dof < 0:
        def load_control(y):
            yd, yl = y
            wd = solve(t_t, -jnp.where(free, yd, 0.0), zero, jnp.zeros_like(yl), zero, jnp.ones_like(dcl))[0]
            wd = jnp.where(free, wd, 0.0)
            return jnp.where(free, wd, yd), (yl - jnp.vdot(pf, wd)) / dcl
        return load_control

    e_k = zero.at[control_dof].set(1.0)

    def held_k(rhs):  # (Jᵀ)_QQ⁻¹ rhs_Q, zero at k and on held DOFs
        return solve(t_t, -rhs, e_k, jnp.zeros((), pf.dtype), e_k, jnp.zeros((), pf.dtype))[0]

    def displacement_control(y):
        yd, yl = y
        a = held_k(jnp.where(free, yd, 0.0))
        b = held_k(jnp.where(free, t_t.matvec(e_k), 0.0))
        w_k = (yl - jnp.vdot(pf, a)) / (pf[control_dof] - jnp.vdot(pf, b))
        wd = a + w_k * (e_k - b)
        wl = yd[control_dof] - t_t.matvec(wd)[control_dof]
        return jnp.where(free, wd, yd), wl

    return displacement_control


@root.defjvp
def _root_jvp(equations, solve, matrix_free, control_dof, primals, tangents):
    free, solution, consts, solve_consts = primals
    d_consts = tangents[2]
    delta, lam, _ = solution
    residual = functools.partial(_residual, equations, free)
    # F_θ dθ at the solution (zero on held rows: there F is Δ itself)
    _, (rhs_d, rhs_l, _) = jax.jvp(lambda c: residual(delta, lam, c), (consts,), (d_consts,))
    _, tangent, dg_dlam, _, _, dcd, dcl = equations(delta, lam, *consts)
    pf = jnp.where(free, dg_dlam, 0.0)
    bound = functools.partial(_call, solve, solve_consts)

    def forward(y):
        yd, yl = y
        xd, xl, _, _ = bound(tangent, -yd, pf, -yl, dcd, dcl)
        return jnp.where(free, xd, yd), xl

    backward = _transposed_solver(bound, tangent, pf, dcd, dcl, free, matrix_free, control_dof)
    x = jax.lax.custom_linear_solve(_bordered(tangent, pf, dcd, dcl, free), jnp.concatenate([rhs_d, rhs_l[None]]),
                                    lambda _, y: _flat(forward)(y), lambda _, y: _flat(backward)(y))
    d_delta, d_lam = -x[:-1], -x[-1]
    _, (_, _, d_g) = jax.jvp(residual, (delta, lam, consts), (d_delta, d_lam, d_consts))
    return solution, (d_delta, d_lam, d_g)


def _call(solve, solve_consts, *args):
    return solve(*args, *solve_consts)
