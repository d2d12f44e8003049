"""The work the paper's piston does on the fluid (the energy ledger's ``wall_work``, J/m in 2D).

The bore of ``tests/hard`` at a coarse spacing, through the piston's ramp (0 … 0.1 s, to 3 m/s).
Runs that end at different times cannot be compared: the piston then delivers about 5 kW/m, so
0.1 ms more run adds 0.5 J/m (``jaxfsi.run`` used to round its end up to whole saved frames: at
``save_dt = 0.1`` it ran 0.1001 s at the scene's dt but 0.1998 s at dt/2; it now stops less than
one step past ``t_end``). Here both time steps divide the same end time exactly.
"""

import equinox as eqx
import jax
import numpy as np
import pytest

import jaxfsi as jf
from jaxfsi.build import allocate_neighbours
from jaxfsi.step import step

T_END = 0.1  # s: the end of the piston's ramp
STEPS = 140  # coarse steps to T_END: dt = 0.71 ms, 0.99 of the scene's default
BORE = dict(depth=0.1, water_length=0.6, length=1.5, dx=0.02, hold_until=0.3, stop_at=0.4)
PEAK, RAMP = 3.0, 0.1  # the piston's defaults (m/s, s)


def _piston_velocity(t):
    """The prescribed piston speed (m/s) during its ramp, written out independently of
    ``jf.piston`` and the motion tables."""
    return PEAK * np.minimum(np.asarray(t) / RAMP, 1.0)


def _run(n_steps):
    """The bore to T_END in ``n_steps`` steps (a multiple of STEPS, so that every run uses the
    same compiled chunk): the final state, the piston's x-force per step (N/m, the load the wall
    receives) and the step's start times (s)."""
    scene = jf.scenes.piston_bore(**BORE, t_end=T_END)
    scene = scene.replace(dt=T_END / n_steps)
    physics, model, state = jf.build(scene)
    nbrs = allocate_neighbours(physics, state.fluid, state.walls,
                               extra_capacity=state.nbrs.idx.shape[1] // 2)
    state = eqx.tree_at(lambda s: s.nbrs, state, nbrs)
    piston = physics.walls.n_segments - 1  # the pusher is the last polygon, one segment

    @eqx.filter_jit
    def chunk(model, state):
        def body(s, _):
            new = step(physics, model, s)
            return new, (s.t, new.walls.force[piston, 0])

        return jax.lax.scan(body, state, None, length=STEPS)

    times, forces = [], []
    for _ in range(n_steps // STEPS):
        state, (t, f) = chunk(model, state)
        times.append(np.asarray(t))
        forces.append(np.asarray(f))
    assert int(state.errors) == 0, jf.errors.describe(int(state.errors))
    return state, np.concatenate(forces), np.concatenate(times)


@pytest.fixture(scope="module")
def runs():
    return {n: _run(n) for n in (STEPS, 2 * STEPS)}


@pytest.mark.parametrize("n_steps", [STEPS, 2 * STEPS])
def test_ledger_work_is_the_force_times_the_piston_displacement(runs, n_steps):
    """Σ (−F_x) v_p(tⁿ + Δt/2) Δt from the recorded load and the prescribed speed equals the
    ledger's work to round-off, and the piston has moved exactly ∫ v_p dt: the power is booked
    with the velocity over which the wall really moves in the step (a power taken at tⁿ would be
    short by Σ F a Δt²/2, 0.55 % here)."""
    state, force, t = runs[n_steps]
    dt = T_END / n_steps
    expected = float(np.sum(-force * _piston_velocity(t + 0.5 * dt)) * dt)
    assert float(state.energy.wall_work) == pytest.approx(expected, rel=1e-9)
    x_piston = float(np.asarray(state.walls.vertices)[-1, 0])
    assert x_piston == pytest.approx(PEAK * T_END**2 / (2.0 * RAMP), rel=1e-12)


@pytest.mark.xfail(strict=True, reason="known gap: 134.52 J/m at dt against 142.24 J/m at dt/2")
def test_work_converges_with_the_time_step(runs):
    """The work by the end of the ramp at dt and dt/2 should agree within 2 %: at dx = 0.01 it
    does (136.6 and 138.8 J/m, ends matched), here it is 5.4 % apart. The second row trails the
    accelerating piston, and the approach part of its ghosts' head (∝ 1/dt, ``pairs.wall_pairs``)
    pushes the first row ahead of it, by an amount that depends on dt. Taking the smaller approach
    of the pair instead brings dt and dt/2 to 142.38 and 142.33 J/m, but lets a particle escape
    through the 40° wedge of ``tests/hard``."""
    w_coarse = float(runs[STEPS][0].energy.wall_work)
    w_fine = float(runs[2 * STEPS][0].energy.wall_work)
    print(f"piston work by {T_END} s: {w_coarse:.2f} J/m (dt), {w_fine:.2f} J/m (dt/2)")
    assert w_coarse > 0.0
    assert w_coarse == pytest.approx(w_fine, rel=0.02)
