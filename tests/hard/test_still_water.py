"""Hard case: still water for 20,000 steps stays still, contained and bounded."""

import numpy as np

import jaxfsi as jf

RHO, G = 1000.0, 9.81


def test_still_water_20000_steps():
    depth = 0.1
    scene = jf.scenes.hydrostatic(depth=depth, width=0.1, dx=0.01)
    n_steps = 20_000
    result = jf.run(scene, t_end=n_steps * scene.dt, save_dt=1000 * scene.dt, progress=False)
    state = result.state
    fl = state.fluid
    x, v, p = np.asarray(fl.x), np.asarray(fl.v), np.asarray(fl.p)
    assert int(state.step) >= n_steps
    assert int(state.errors) == 0  # no NaN, no escape, CG converged every step
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(p))
    # peak speed below 1 % of sqrt(gH) at every saved frame
    assert np.max(result.series["peak_speed"]) < 0.01 * np.sqrt(G * depth)
    # no particle through a wall, none lost
    assert x.shape[0] == 100 and np.all(x[:, 0] > 0) and np.all(x[:, 0] < 0.1) and np.all(x[:, 1] > 0)
    # no drift of the free surface: the top particles stay within dx/2 of where they started
    top = np.sort(x[:, 1])[-10:]
    assert abs(np.mean(top) - (depth - 0.005)) < 0.005
    # energy: kinetic + potential never above the initial value (no wall work here), at any step,
    # beyond the settling of the start lattice into the discrete equilibrium: m g · 1e-4 dx, i.e. the
    # centre of mass may rise by 1e-4 dx (measured: 1.9e-5 dx).
    mass = RHO * depth * 0.1
    assert float(state.energy.peak_excess) <= mass * G * 1e-4 * 0.01
    # pressure bounded by a few ρgH (hydrostatic is 1 ρgH at the floor)
    assert p.max() < 2.0 * RHO * G * depth
