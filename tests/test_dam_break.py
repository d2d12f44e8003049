"""2D dam break (Martin & Moyce 1952; Koshizuka & Oka 1996): a column L wide and 2L high released
at the back wall of a dry tank; the surge front Z/L against T = t·sqrt(2g/L).

The criterion is the instant-release numerical solution (Koshizuka & Oka's MPS): within 5 % for
T ≤ 3 at 40 particles across L. The experiments lag instant-release simulations by 5–20 % (their
gate takes time to lift), so the deviation from them is reported, never tuned to.
"""

import numpy as np
import pytest

import jaxfsi as jf

G = 9.81
WIDTH, ACROSS = 0.4, 40


def _reference(source):
    return jf.reference.dam_break_front()[source]


@pytest.fixture(scope="module")
def result():
    return jf.run(jf.scenes.dam_break(width=WIDTH, dx=WIDTH / ACROSS), save_dt=0.005,
                  progress=False)


def _front(result):
    T = result.series["t"] * np.sqrt(2.0 * G / WIDTH)
    return T, result.series["front"] / WIDTH


def test_front_follows_the_instant_release_solution(result):
    T, z = _front(result)
    t_mps, z_mps = _reference("koshizuka_oka_mps")
    inside = (T >= t_mps[0]) & (T <= min(3.0, t_mps[-1]))
    rel = z[inside] / np.interp(T[inside], t_mps, z_mps) - 1.0
    print(f"front vs MPS: mean {np.mean(rel):+.2%}, max |err| {np.max(np.abs(rel)):.2%}")
    # 5 %: the accuracy target at 40 across (the spread of published SPH/MPS solutions
    # at this resolution).
    assert np.max(np.abs(rel)) < 0.05
    for source in ("martin_moyce", "koshizuka_oka"):
        t_exp, z_exp = _reference(source)
        near = (t_exp > 0.5) & (t_exp <= T[-1])
        ahead = np.interp(t_exp[near], T, z) / z_exp[near] - 1.0
        print(f"front vs {source}: mean {np.mean(ahead):+.1%}")
        # An instant release cannot lag a gate that opens over time: the sign is physics.
        assert np.mean(ahead) > 0.0


def test_stable_contained_and_dissipative(result):
    state = result.state
    assert int(state.errors) == 0
    x = np.asarray(state.fluid.x)
    assert int(np.sum(np.asarray(state.fluid.mask))) == 2 * ACROSS**2
    assert np.all(x[:, 0] > 0.0) and np.all(x[:, 1] > 0.0) and np.all(x[:, 0] < 5 * WIDTH)
    # Energy ledger: the walls are still, so kinetic + potential energy only decreases
    # (viscosity, the impermeability guard and the scheme's damping) — at every step, up to
    # 0.5 % of the potential energy the column can release (its centre falls from L to ~0).
    releasable = 1000.0 * (2 * WIDTH * WIDTH) * G * WIDTH  # J/m
    assert float(state.energy.peak_excess) <= 0.005 * releasable
    assert result.summary["cg_iterations_max"] < 500
