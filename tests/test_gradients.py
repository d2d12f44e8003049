"""Gradients of whole runs: reverse mode equals forward mode, leaf by leaf of ``Model``, on short
runs of every library scene, and central differences where a case asks for them.

A wrong reverse rule gives gradients that look plausible (the PPE's cotangent solve started from
the previous pressure once gave 37× the true d(centre of mass)/dg after one step), so each scene
is differentiated both ways. A new scene joins by one line in ``CASES``. Solver tolerances are
1e-12 (CG) and 1e-11 (Newton, its round-off floor) so that both modes differentiate the same,
converged, solution."""

from __future__ import annotations

import dataclasses
from typing import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

import jaxfsi as jf
from jaxfsi.step import step


def centre_x(physics, model, state):
    """Centre of mass x of the fluid (m)."""
    w = state.fluid.mask
    return jnp.sum(jnp.where(w, state.fluid.x[:, 0], 0.0)) / jnp.sum(w)


def tip_y(physics, model, state):
    """Vertical displacement of the frame's last node (m)."""
    return state.frame.x[-1, 1] - model.frame.X0[-1, 1]


FLUID = {"gravity": lambda m: m.gravity, "density": lambda m: m.fluid.density,
         "viscosity": lambda m: m.fluid.viscosity, "relaxation": lambda m: m.fluid.relaxation}
FRAME = {"E": lambda m: m.frame.E, "sigma_y": lambda m: m.frame.sigma_y, "rho": lambda m: m.frame.rho}


@dataclasses.dataclass(frozen=True)
class Case:
    """A short run: ``probe`` (a scene probe's name or a function of (physics, model, state))
    read after each of ``at`` steps, differentiated w.r.t. ``leaves`` of Model. ``central``:
    (leaf, flat index in it, relative step, rtol) of each central-difference check.
    ``checkpoint``: reverse mode through checkpointed chunks (one read-out only; it costs compile
    time, so a few cases suffice). ``warmup``: steps run first, undifferentiated: a run that
    starts at rest with its walls at rest starts at a tie of the wall guard (approach speed 0),
    where the gradient is whichever branch the rounding of a compilation picks (docs/gradients.md)."""

    scene: Callable[[], jf.Scene]
    at: tuple[int, ...]
    probe: str | Callable
    leaves: dict
    central: tuple = ()
    checkpoint: bool = False
    warmup: int = 0


def _sub(leaves, *names):
    return {k: leaves[k] for k in names}


def _tilted(scene, g_side, axis=0):
    """``scene`` with gravity tilted by ``g_side`` (m/s²) along ``axis``. Untilted, the still
    tank is symmetric and d(floor load)/dg_x sits at a tie of its switches; in the 3D channel
    the particles' transverse velocities are zero up to rounding, so the side walls' guards sit
    on ties that each compilation's rounding breaks its own way (reverse and forward then differed
    by 2e-5 of the gradient; tilted, by 2e-15). See docs/gradients.md."""
    gravity = list(scene.gravity)
    gravity[axis] = g_side
    return dataclasses.replace(scene, gravity=tuple(gravity))


def _candidates(scene, capacity):
    """``scene`` with ``capacity`` candidate wall features per particle: in a channel three
    particles wide each particle sees both side walls, floor, piston and their edges."""
    return dataclasses.replace(scene, numerics=dataclasses.replace(scene.numerics, candidate_capacity=capacity))


CASES = {
    # the case: d(centre of mass x)/dg_y by reverse mode was 37x off after one step
    # (the centre of mass does not depend on the density: pressure scales with it)
    "dam_break_2d": Case(lambda: jf.scenes.dam_break(dim=2, width=0.1, dx=0.1 / 16), (1, 20), centre_x,
                         _sub(FLUID, "gravity", "viscosity", "relaxation"), central=(("gravity", 1, 1e-4, 1e-5),)),
    "hydrostatic_2d": Case(lambda: _tilted(jf.scenes.hydrostatic(dim=2, depth=0.1, width=0.2, dx=0.02), 0.2), (10,),
                           "p_bottom",
                           _sub(FLUID, "gravity", "density", "relaxation"),
                           central=(("gravity", 1, 1e-4, 1e-5), ("density", 0, 1e-6, 1e-5))),
    "piston_bore_2d": Case(lambda: jf.scenes.piston_bore(dim=2, depth=0.1, water_length=0.3, length=1.5, dx=0.025,
                                                         peak_velocity=1.0, ramp_up=0.05, hold_until=0.2,
                                                         stop_at=0.3), (8,), "kinetic_energy",
                           {**_sub(FLUID, "density", "viscosity"), "wall_velocity": lambda m: m.walls.motion_velocity},
                           checkpoint=True, warmup=2),
    "piston_bore_3d": Case(lambda: _tilted(_candidates(jf.scenes.piston_bore(
        dim=3, depth=0.075, water_length=0.15, length=0.8, breadth=0.075, dx=0.025, peak_velocity=1.0,
        ramp_up=0.05, hold_until=0.1, stop_at=0.15), 16), 0.2, axis=1), (3,), "kinetic_energy",
                           {"density": FLUID["density"], "wall_velocity": lambda m: m.walls.motion_velocity},
                           warmup=2),
    # 200 steps of Newmark-β, dt = T₁/100
    "cantilever_dynamic": Case(lambda: jf.scenes.cantilever(case="free_vibration", periods=2.0), (200,), tip_y,
                               _sub(FRAME, "E", "rho"), central=(("E", 0, 1e-6, 1e-5),), checkpoint=True),
    # pushovers: elastic at the first read-out, a sway mechanism (λ = 4 Mp / h, hinges) at the last
    "simple_beam_plastic": Case(lambda: jf.scenes.simple_beam(steps=10), (2, 10), "load_factor",
                                _sub(FRAME, "E", "sigma_y")),
    "portal_frame_plastic": Case(lambda: jf.scenes.portal_frame(steps=10), (2, 10), "load_factor",
                                 _sub(FRAME, "E", "sigma_y"), central=(("sigma_y", 0, 1e-6, 1e-5),)),
    # a tilted beam dropped on the floor: its low end strikes in the third step, and by step 20
    # its centre falls at 1.30 m/s (from 2), the rest turned into rotation; d(vy)/de was NaN by
    # reverse mode (√ of a zero discriminant in the impulses' scaling), forward mode was right
    "beam_drop_contact": Case(lambda: jf.scenes.beam_drop(tilt=0.05, duration=0.01), (20,), "vy",
                              {"restitution": lambda m: m.frame.contact.restitution, "rho": FRAME["rho"]},
                              central=(("restitution", 0, 1e-4, 1e-5),)),
    # the first hinges form at step 44
    "two_story_frame_dynamic": Case(lambda: jf.scenes.two_story_frame(duration=0.12), (60,), "roof_dx", FRAME),
}


def _tight(model):
    """CG to 1e-12 and Newton to 1e-11, so that both modes differentiate one converged solution.
    1e-11 is the equilibrium iterations' round-off floor here: a cantilever swinging by 6e-5 m
    at 2 m from its support has its increments rounded at about 1e-11 of themselves, and 1e-12
    sets NEWTON_NOT_CONVERGED."""
    if model.fluid is not None:
        model = eqx.tree_at(lambda m: m.fluid.cg_tol, model, jnp.asarray(1e-12))
    if model.frame is not None:
        model = eqx.tree_at(lambda m: m.frame.newton_tol, model, jnp.asarray(1e-11))
    return model


def _setup(case: Case):
    """(physics, model, state) with tight tolerances, the probe, and the leaves' ``where``."""
    scene = case.scene()
    physics, model, state = jf.build(scene)
    probe = case.probe
    if isinstance(probe, str):
        probe = {p.name: p for p in scene.probes}[probe]
    wheres = list(case.leaves.values())
    model = _tight(model)
    if case.warmup:
        state = jax.jit(lambda m, s: jf.simulate(physics, m, s, case.warmup))(model, state)
    return (physics, model, state), probe, lambda m: [w(m) for w in wheres]


def _forward(built, probe, wrt, at):
    """θ (flat) ↦ (probe after each of ``at`` steps, the forward Jacobian, one tangent per scalar
    of θ), compiled; θ₀ flat; and the run θ ↦ (read-outs, final state) itself."""
    physics, model, state = built
    flat0, unravel = ravel_pytree(wrt(model))
    steps = jnp.asarray(at)

    def run(theta):
        m = eqx.tree_at(wrt, model, theta)

        def body(s, _):  # one scan for all read-outs: each scan would compile the step again
            s = step(physics, m, s)
            return s, probe(physics, m, s)

        final, series = jax.lax.scan(body, state, None, length=max(at))
        return series[steps - 1], final

    @jax.jit
    def forward(flat):
        f = lambda x: run(unravel(x))[0]  # noqa: E731
        values, tangents = jax.vmap(lambda t: jax.jvp(f, (flat,), (t,)))(jnp.eye(flat.size, dtype=flat.dtype))
        return values[0], tangents.T

    return forward, flat0, unravel, run


def _reverse(built, probe, wrt, at, run, unravel, flat0, checkpoint):
    """The reverse Jacobian (read-outs × flat θ) and the final state. One read-out: through
    ``jf.value_and_grad_run`` (with ``checkpoint``, chunks of ⌈√n⌉ steps, the last chunk's
    surplus skipped); several: ``jax.jacrev`` of the read-out scan."""
    if len(at) == 1:
        physics = built[0]
        _, grads, final = jf.value_and_grad_run(built, at[0], lambda m, s: probe(physics, m, s), wrt=wrt,
                                                checkpoint=checkpoint)
        return ravel_pytree(grads)[0][None], final
    jac, final = jax.jit(jax.jacrev(lambda x: run(unravel(x)), has_aux=True))(flat0)
    return jac, final


@pytest.mark.parametrize("name", list(CASES))
def test_reverse_equals_forward(name):
    case = CASES[name]
    built, probe, wrt = _setup(case)
    forward, flat0, unravel, run = _forward(built, probe, wrt, case.at)
    rev, final = _reverse(built, probe, wrt, case.at, run, unravel, flat0, case.checkpoint)
    assert int(final.errors) == 0, f"the run set error bits {int(final.errors)}"
    assert int(final.step) == case.warmup + max(case.at)
    _, fwd = forward(flat0)
    sizes = np.cumsum([0] + [np.size(w) for w in wrt(built[1])])
    for k, leaf in enumerate(case.leaves):
        r, f = np.asarray(rev[:, sizes[k]:sizes[k + 1]]), np.asarray(fwd[:, sizes[k]:sizes[k + 1]])
        scale = np.max(np.abs(f))
        assert scale > 0, f"{name}: the probe does not depend on {leaf}; pick a leaf that matters"
        assert np.max(np.abs(r - f)) <= 1e-8 * scale, (name, leaf, r, f)
    for leaf, index, rel, rtol in case.central:
        offset = sizes[list(case.leaves).index(leaf)] + index
        h = rel * abs(float(flat0[offset]))
        e = jnp.zeros_like(flat0).at[offset].set(h)
        central = (forward(flat0 + e)[0] - forward(flat0 - e)[0]) / (2 * h)
        np.testing.assert_allclose(central, fwd[:, offset], rtol=rtol, atol=0)



def test_checkpointed_backward_pass_does_not_redo_the_solves(monkeypatch):
    """``scan_steps(checkpoint=True)`` keeps each step's CG solution (``cg.save_solutions``), so
    the backward pass recomputes a chunk's steps, and then each step again, without their CG
    loops. A step with one CG solve: the lowered gradient of its checkpointed run has seven
    loops (forward: the chunks, a chunk's steps, the solve; backward: the chunks, the recomputed
    steps, their reversal, the transposed solve), nine when nothing is saved (the solve
    recomputed with the chunk's steps and again with each step's). The gradient is the same
    either way."""
    import re
    import sys

    from jaxfsi.simulate import scan_steps
    from jaxfsi.sph import cg

    def advance(x, a):
        def matvec(q):
            return a * q + 0.1 * (jnp.roll(q, 1) + jnp.roll(q, -1))

        p, _, _ = cg.solve(matvec, x, x0=x, precondition=lambda r: r, tol=1e-13, maxiter=50)
        return jnp.sin(p) + x

    def grad(a):
        return jax.grad(lambda a: jnp.sum(scan_steps(lambda x: advance(x, a), jnp.linspace(1.0, 2.0, 8), 5,
                                                     checkpoint=True)))(a)

    def loops():  # a new function each time: jit would reuse the first trace
        return len(re.findall(r"stablehlo\.while", jax.jit(lambda a: grad(a)).lower(3.0).as_text()))

    saving = (loops(), grad(3.0))
    monkeypatch.setattr(sys.modules["jaxfsi.simulate"], "save_solutions", lambda *_, **__: False)
    assert (saving[0], loops()) == (7, 9)
    np.testing.assert_allclose(saving[1], grad(3.0), rtol=1e-12)  # same operations, same order
