"""3D dam break in an open box mesh (coarse): it runs clean and its front follows the
Koshizuka & Oka MPS solution within 10 % for T = t·sqrt(2g/L) ≤ 3."""

import math

import numpy as np

import jaxfsi as jf

G = 9.81
L = 0.2
ACROSS = 10  # particles across the column width L
BREADTH = 0.5 * L


def test_dam_break_3d_front_and_containment():
    dx = L / ACROSS
    scene = jf.scenes.dam_break(dim=3, width=L, dx=dx, breadth=BREADTH)
    result = jf.run(scene, save_dt=0.1 / math.sqrt(2.0 * G / L), progress=False)
    assert int(result.state.errors) == 0, result.summary["errors"]

    fl = result.state.fluid
    x, mask = np.asarray(fl.x), np.asarray(fl.mask)
    assert mask.sum() == ACROSS * (2 * ACROSS) * round(BREADTH / dx)  # none lost
    length = 5.0 * L
    inside = (x[:, 0] > 0) & (x[:, 0] < length) & (x[:, 1] > 0) & (x[:, 1] < BREADTH) & (x[:, 2] > 0)
    assert np.all(inside[mask]), x[mask & ~inside]  # none through a wall

    t_ref, z_ref = jf.reference.dam_break_front()["koshizuka_oka_mps"]
    T = result.series["t"] * math.sqrt(2.0 * G / L)
    Z = result.series["front"] / L
    # From T = 0.5: before, the front has moved less than a particle spacing.
    keep = (T >= 0.5) & (T <= 3.0 + 1e-9)
    deviation = Z[keep] / np.interp(T[keep], t_ref, z_ref) - 1.0
    assert np.max(np.abs(deviation)) < 0.10, list(zip(T[keep].round(2), deviation.round(3)))
