"""The matrix-free linear solve (block-Jacobi CG in 2D, BiCGStab in 3D) against the dense LU path.

Both paths run the same Newton iterations to the same tolerance (newton_tol = 1e-9 on the
residual relative to the largest force, quadratic convergence landing far below it), and the
Krylov solve meets 1e-10 on the scaled residual, so the converged configurations agree to about
newton_tol of the displacements: 1e-8 of the largest displacement leaves a factor of 10.
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfsi.errors import ErrorBit
from jaxfsi.frame import build_frame, run_frame
from jaxfsi.scenes.frames import cantilever, portal_frame, two_story_frame

RTOL = 1e-8


def _run(scene, solver, n_steps=None, **changes):
    spec = dataclasses.replace(scene.frame, linear_solver=solver, **changes)
    ph, mo, st = build_frame(spec, dim=scene.dim, dtype=scene.dtype, dt=scene.dt, gravity=scene.gravity)
    n = n_steps or int(round(scene.t_end / scene.dt))
    _, hist, err = run_frame(ph, mo, st, n, dt=scene.dt, gravity=scene.gravity)
    return ph, mo, hist, int(err)


def _agree(scene, n_steps=None):
    ph_d, mo, dense, err_d = _run(scene, "dense", n_steps)
    ph_m, _, free, err_m = _run(scene, "matrix_free", n_steps)
    assert not ph_d.matrix_free and ph_m.matrix_free
    assert err_d == 0 and err_m == 0
    u_d = np.asarray(dense.x) - np.asarray(mo.X0)
    u_m = np.asarray(free.x) - np.asarray(mo.X0)
    scale = np.max(np.abs(u_d))
    assert scale > 0
    np.testing.assert_allclose(u_m, u_d, rtol=0, atol=RTOL * scale)
    lam = np.asarray(dense.load_factor)
    np.testing.assert_allclose(np.asarray(free.load_factor), lam, rtol=0, atol=RTOL * np.max(np.abs(lam)))
    assert np.all(np.asarray(free.linear_iterations) > 0) and np.all(np.asarray(dense.linear_iterations) == 0)
    return dense, free


def test_cantilever_large_deflection_matches_dense():
    """Static tip load with geometric nonlinearity (tip deflection ~L/10, 4 Newton iterations per
    load step): CG reproduces the dense solution."""
    _agree(cantilever(dim=2, members=4, steps=2, load=5e3))


def test_portal_pushover_through_collapse_matches_dense():
    """Displacement-controlled pushover of the fixed-base portal past its four hinges, onto the
    plateau where the tangent is singular (a sway mechanism): the bordered correction with the
    controlled DOF held (two right-hand sides) tracks the dense path, hinges included."""
    dense, free = _agree(portal_frame(steps=20))
    np.testing.assert_array_equal(np.asarray(free.hinge), np.asarray(dense.hinge))
    assert int(np.sum(np.asarray(dense.hinge[-1]) != 0)) == 4


@pytest.mark.parametrize("dim", [2, 3])
def test_two_story_dynamic_steps_match_dense(dim):
    """The paper's two-story frame, gravity and a sudden lateral load: 5 Newmark steps (3D: by
    BiCGStab, as the spin increments make the rotational rows non-symmetric)."""
    _agree(two_story_frame(dim=dim, duration=0.02, dt=4e-3))


def test_ill_posed_solve_flags_cg_not_converged():
    """A root element made weightless through its traced E and G (as a calibration step might):
    the static stiffness is singular and the Krylov solve cannot meet its tolerance; the step
    reports CG_NOT_CONVERGED instead of returning a silent answer."""
    scene = cantilever(dim=2, members=2, steps=1, geometric_nonlinearity=False)
    spec = dataclasses.replace(scene.frame, linear_solver="matrix_free", krylov_max_iter=200)
    ph, mo, st = build_frame(spec, dim=2, dtype="float64", dt=scene.dt, gravity=scene.gravity)
    mo = eqx.tree_at(lambda m: (m.E, m.G), mo, (mo.E.at[0].set(0.0), mo.G.at[0].set(0.0)))
    _, _, err = run_frame(ph, mo, st, 1, dt=scene.dt, gravity=scene.gravity, keep_history=False)
    assert int(err) & ErrorBit.CG_NOT_CONVERGED


def test_reverse_mode_gradient_through_matrix_free_solve():
    """d(tip deflection)/d(stiffness scale) by jax.grad through fixed-count Newton iterations and
    the implicitly differentiated Krylov solve: the linear tip deflection is ∝ 1/E (G scales with
    E), so the derivative at scale 1 is −δ; the dense path gives the same number."""
    scene = cantilever(dim=2, members=2, steps=1, geometric_nonlinearity=False)

    def grad_of(solver):
        spec = dataclasses.replace(scene.frame, linear_solver=solver, newton_fixed_iterations=True,
                                   newton_max_iter=2)
        ph, mo, st = build_frame(spec, dim=2, dtype="float64", dt=scene.dt, gravity=scene.gravity)

        def tip(scale):
            m = eqx.tree_at(lambda m: (m.E, m.G), mo, (mo.E * scale, mo.G * scale))
            final, _, _ = run_frame(ph, m, st, 1, dt=scene.dt, gravity=scene.gravity, keep_history=False)
            return final.x[2, 1] - mo.X0[2, 1]

        return jax.value_and_grad(tip)(jnp.asarray(1.0))

    delta, g_free = grad_of("matrix_free")
    _, g_dense = grad_of("dense")
    assert float(delta) < 0
    np.testing.assert_allclose(float(g_free), -float(delta), rtol=1e-7)
    np.testing.assert_allclose(float(g_free), float(g_dense), rtol=1e-7)


def test_auto_choice_follows_the_threshold():
    """linear_solver="auto" goes matrix-free only above matrix_free_above elements."""
    spec = cantilever(dim=2, members=2).frame  # 4 elements
    build = lambda **c: build_frame(dataclasses.replace(spec, **c), dim=2, dtype="float64", dt=0.1,  # noqa: E731
                                    gravity=(0.0, 0.0))[0]
    assert build(matrix_free_above=3).matrix_free
    assert not build(matrix_free_above=4).matrix_free
