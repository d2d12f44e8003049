"""Calibration with gradients of whole runs (``jf.calibrate``): a portal frame's E and σy recovered
from a synthetic pushover curve, and the parameter coordinates that keep values in bounds."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfsi as jf
from jaxfsi.simulate import simulate

E_TRUE, SIGMA_Y_TRUE, STEPS = 2.05e11, 2.35e8, 20


def _pushover(physics, model, state, load):
    """The lateral load at every step of the pushover (the synthetic measurement). One compiled
    step: called op by op, ``simulate``'s scan compiled its body anew at every step (100 s)."""
    one_step = jax.jit(lambda s: simulate(physics, model, s, 1))
    out = []
    for _ in range(STEPS):
        state = one_step(state)
        out.append(load(physics, model, state))
    return jnp.stack(out)


def test_portal_frame_E_and_yield_stress_from_a_pushover_curve():
    """The issue's example: start 30 % off (E low, σy high), fit the whole load history of a
    20-step pushover (elastic branch, hinges forming, the sway plateau 4 Mp/h), reach 1 % in at
    most 50 iterations. The misfit is normalised by Σ λ*², so it is a relative squared error;
    both parameters are identifiable: E from the elastic branch, σy from the plateau. Measured:
    E 0.2 % and σy 0.1 % off after 50 iterations."""
    scene = jf.scenes.portal_frame(steps=STEPS, E=E_TRUE, sigma_y=SIGMA_Y_TRUE)
    physics, model, state = built = jf.build(scene)
    load = {p.name: p for p in scene.probes}["load_factor"]
    target = _pushover(physics, model, state, load)
    scale = jnp.sum(target ** 2)

    def misfit(m, s):
        return (load(physics, m, s) - target[s.step - 1]) ** 2 / scale

    cal = jf.calibrate(built, {"E": jf.Parameter(lambda m: m.frame.E, start=0.7 * E_TRUE),
                               "sigma_y": jf.Parameter(lambda m: m.frame.sigma_y,
                                                       start=1.3 * SIGMA_Y_TRUE)},
                       n_steps=STEPS, running=misfit, iterations=50, progress=False)
    assert len(cal.history) <= 50
    assert cal.history[0]["loss"] > 100 * cal.history[-1]["loss"]
    np.testing.assert_allclose(np.ravel(cal.params["E"]), E_TRUE, rtol=0.01)
    np.testing.assert_allclose(np.ravel(cal.params["sigma_y"]), SIGMA_Y_TRUE, rtol=0.01)
    assert float(np.ravel(cal.model.frame.E)[0]) == pytest.approx(float(np.ravel(cal.params["E"])[0]))


def test_coordinates_keep_parameters_in_bounds_and_positive():
    """Bounded parameters map through a sigmoid (never outside), log ones through exp (never
    ≤ 0); a start outside its bounds, one bound alone, or no loss are refused by name."""
    from jaxfsi.calibrate import _coordinate

    coord, u0 = _coordinate("e", jf.Parameter(lambda m: m, lower=0.0, upper=1.0), 0.15)
    assert float(coord.value(u0)) == pytest.approx(0.15)
    for u in (-1e3, -30.0, 30.0, 1e3):
        assert 0.0 <= float(coord.value(jnp.asarray(u))) <= 1.0
    coord, u0 = _coordinate("E", jf.Parameter(lambda m: m), 2.0e11)
    assert coord.kind == "log" and float(coord.value(jnp.asarray(-50.0))) > 0
    with pytest.raises(ValueError, match=r"params\['e'\] starts at .* not strictly inside"):
        _coordinate("e", jf.Parameter(lambda m: m, lower=0.0, upper=1.0), 1.5)
    with pytest.raises(ValueError, match=r"params\['e'\] has one bound"):
        _coordinate("e", jf.Parameter(lambda m: m, lower=0.0), 0.5)
    with pytest.raises(ValueError, match="log=True but starts at"):
        _coordinate("g", jf.Parameter(lambda m: m, log=True), -9.81)
    with pytest.raises(ValueError, match="give a loss"):
        jf.calibrate(jf.scenes.cantilever(), {"E": jf.Parameter(lambda m: m.frame.E)}, n_steps=2)
