"""Hydrostatic column in 3D (analytic: p = ρ g (H − z)) in an open box mesh: 12 particles over the
depth, walls as faces, edges and vertices (3D IERP)."""

import jax.numpy as jnp
import numpy as np

import jaxfsi as jf
from jaxfsi.probes import Probe
from jaxfsi.sph.probes import WallPressure

RHO, G = 1000.0, 9.81
DEPTH, WIDTH, DX = 0.12, 0.06, 0.01
T_END, WINDOW = 0.6, 0.2


class PressureGradient(Probe):
    """Least-squares slope −∂p/∂z over the interior (not free-surface) particles, over ρ g."""

    def __call__(self, physics, model, state):
        fl = state.fluid
        w = (fl.mask & ~fl.surface).astype(fl.p.dtype)
        z, p = fl.x[:, -1], fl.p
        zm, pm = jnp.sum(w * z) / jnp.sum(w), jnp.sum(w * p) / jnp.sum(w)
        slope = jnp.sum(w * (z - zm) * (p - pm)) / jnp.sum(w * (z - zm) ** 2)
        return -slope / (model.fluid.density * -model.gravity[-1])


def test_hydrostatic_column_3d():
    """One run checked against every criterion, averaged over the last WINDOW seconds."""
    scene = jf.scenes.hydrostatic(dim=3, depth=DEPTH, width=WIDTH, dx=DX, t_end=T_END)
    physics, _, _ = jf.build(scene)
    every_feature = tuple(range(physics.walls.n_features))
    scene = scene.replace(probes=scene.probes + (
        WallPressure(name="p_walls", features=every_feature, direction=(0.0, 0.0, -1.0),
                     length=WIDTH**2),
        PressureGradient(name="gradient"),
    ))
    result = jf.run(scene, save_dt=0.02, progress=False)
    t = result.series["t"]
    late = t >= t[-1] - WINDOW - 1e-9
    weight = RHO * G * DEPTH  # per unit floor area
    # Equilibrium: the walls together carry the weight, and the floor (with its bottom edges and
    # corners) carries it all, the side walls only pushing sideways.
    assert abs(np.mean(result.series["p_walls"][late]) / weight - 1.0) < 0.02
    assert abs(np.mean(result.series["p_bottom"][late]) / weight - 1.0) < 0.02
    assert abs(np.mean(result.series["gradient"][late]) - 1.0) < 0.05

    x = np.asarray(result.state.fluid.x)
    assert int(result.state.errors) == 0
    assert np.all((x[:, :2] > 0) & (x[:, :2] < WIDTH)) and np.all(x[:, 2] > 0)
    # Still: the 2D column's bound. It holds at the 3D default h = 2.6 dx; at the paper's 2.4 dx the
    # symmetric pressure gradient lets the compressed cubic lattice buckle from t ≈ 0.3 s (peak
    # 5–10 cm/s; docs/walls3d.md).
    assert np.max(result.series["peak_speed"]) < 0.02 * np.sqrt(G * DEPTH)
