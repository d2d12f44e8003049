"""Every pair operator runs on each particle's neighbours inside the kernel's support, packed out of
the longer neighbour list (``pairs.support_neighbours``). The packing must lose no pair: the
mirrored pairs are built from the same packed neighbours, which holds only if a ghost is never
closer to i than the neighbour it mirrors. Checked against the full list on jiggled lattices in a
2D tank with a concave and a convex corner, and at a 3D box's faces, edges and vertices. The 3D
check runs in a fresh interpreter (this file run as a script): inside the suite, the worker that
compiled it crashed in XLA three times out of three (a segmentation fault while compiling or
writing that program to the persistent cache, after some 70 other tests in the same process),
while run alone it always passed."""

import json
import subprocess
import sys

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import jaxfsi as jf
from jaxfsi.scene import FluidBlock, FluidSpec, Polyline, Scene, WallSpec
from jaxfsi.sph import isph, stage
from jaxfsi.sph.pairs import _ghosts_in_support, fluid_pairs, mirror_slots, support_neighbours, wall_pairs
from jaxfsi.walls import ierp

G = 9.81
#: Candidate slots per near-wall particle: room for every feature a particle at the step sees.
CANDIDATES = 12


def _step_tank():
    """A tank with a step in its floor: the step's outer edge is a convex (270°) corner, its foot
    a concave one; fluid fills the L-shaped space around the step to 0.25 m."""
    dx = 0.01
    wall = Polyline(vertices=((0.0, 0.35), (0.0, 0.1), (0.1, 0.1), (0.1, 0.0), (0.3, 0.0),
                              (0.3, 0.35)))
    fluid = FluidSpec(blocks=(FluidBlock((0.0, 0.1), (0.1, 0.25)), FluidBlock((0.1, 0.0), (0.3, 0.25))),
                      dx=dx)
    return Scene(name="step_tank", dim=2, dt=1e-4, t_end=1e-3, domain=((-0.03, -0.03), (0.33, 0.38)),
                 gravity=(0.0, -G), fluid=fluid, walls=WallSpec(polygons=(wall,)))


@eqx.filter_jit
def _operators(physics, model, state, x, nbrs, idx, ghost_slots=None):
    """Kernel sums, the PPE weights as a dense matrix, and the divergence, Laplacian and pressure
    gradient of fixed random fields, all built from the neighbour rows ``idx``, with the wall
    links from the full list ``nbrs`` (particles and anchors) and each link's ghosts packed
    into ``ghost_slots`` (None: every slot); and the wall candidates' overflow bits, with the
    ghosts' overflow as bit 30. One compiled program (op-by-op dispatch compiled each operation
    apart)."""
    n = physics.fluid.n_particles
    fl = state.fluid
    fp, wsum = fluid_pairs(x, fl.mask, idx, physics.fluid.support, model.fluid.volume)
    feats = ierp.features(physics.walls, state.walls)
    _, _, links, bits = stage.near_wall_links(
        nbrs.idx, nbrs.n_points, fl.mask, state.walls.anchor_features,
        physics.walls.n_features, n_rows=n, n_slots=CANDIDATES, n_links=CANDIDATES * n)
    u = jax.random.normal(jax.random.PRNGKey(2), x.shape, x.dtype)
    p = 1e3 * jax.random.normal(jax.random.PRNGKey(3), (n,), x.dtype)
    wp, wsum_wall, too_many = wall_pairs(x, u, fl.mask, fp, feats, links, physics.fluid.support,
                                         model.fluid.volume, model.gravity, model.dt, ghost_slots)
    coef = isph.ppe_coefficients(fp, wp)
    rows = jnp.broadcast_to(jnp.arange(n)[:, None], coef.shape)
    dense = jnp.zeros((n, n), coef.dtype).at[rows, fp.j].add(coef)
    return {
        "kernel sum": wsum + wsum_wall,
        "PPE weights": dense,
        "divergence": isph.divergence(u, fp, wp),
        "Laplacian": isph.laplacian_vector(u, fp, wp, False)[0],
        "pressure gradient": isph.pressure_acceleration(p, 1000.0, fp, wp)[0],
        "Neumann source": isph.neumann_source(wp, 1000.0, n),
    }, bits | jnp.where(too_many, jnp.int32(1 << 30), jnp.int32(0))


def _box():
    """An open 3D box, 5 × 5 × 5 particles: faces, concave edges and vertices."""
    return jf.scenes.hydrostatic(dim=3, depth=0.1, width=0.1, dx=0.02)


def _jiggled(scene):
    """The scene's lattice moved by up to ±0.2 dx, and its full neighbour list."""
    physics, model, state = jf.build(scene)
    x = state.fluid.x + 0.2 * scene.fluid.dx * jax.random.uniform(
        jax.random.PRNGKey(1), state.fluid.x.shape, minval=-1, maxval=1)
    nbrs, _ = stage.update_neighbours(physics, eqx.tree_at(lambda s: s.fluid.x, state, x))
    return physics, model, state, x, nbrs


def test_ppe_weights_are_symmetric_at_convex_and_concave_corners():
    """Every wall rule keeps the PPE symmetric: the crossing point is symmetric in the pair, and
    a convex corner's regions are tested on both particles (``jaxfsi.walls.ierp``)."""
    physics, model, state, x, nbrs = _jiggled(_step_tank())
    ops, bits = _operators(physics, model, state, x, nbrs, nbrs.idx)
    assert int(bits) == 0
    dense = np.asarray(ops["PPE weights"])
    assert np.abs(dense - dense.T).max() <= 1e-12 * np.abs(dense).max()


def _packing_deviations(physics, model, state, x, nbrs):
    """Largest deviation of each operator on the packed rows (and, in 3D, each link's ghosts
    packed into ``mirror_slots``) from the same on the full list, relative to the operator's
    largest entry."""
    full = nbrs.idx
    packed, overflow = support_neighbours(x, state.fluid.mask, full, physics.fluid.support,
                                          physics.fluid.ppe_slots)
    assert not bool(overflow)
    assert packed.shape[1] < full.shape[1]
    reference, bits = _operators(physics, model, state, x, nbrs, full)
    assert int(bits) == 0
    deviations = {}
    ghost_slots = mirror_slots(x.shape[1], physics.fluid.ppe_slots)
    ops, bits = _operators(physics, model, state, x, nbrs, packed, ghost_slots)
    assert int(bits) == 0
    for name, value in ops.items():
        value, expected = np.asarray(value), np.asarray(reference[name])
        deviations[name] = float(np.abs(value - expected).max() / np.abs(expected).max())
    return deviations


def test_packing_loses_no_pair():
    deviations = _packing_deviations(*_jiggled(_step_tank()))
    assert max(deviations.values()) <= 1e-12, deviations


def test_packing_loses_no_pair_in_3d():
    """The same at a 3D box, in a fresh interpreter (module docstring), where each link's ghosts
    are packed too: those outside i's support are left out, and nothing changes. Packed into 4
    slots, they overflow, and the bit says so."""
    run = subprocess.run([sys.executable, __file__], capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stdout + run.stderr
    deviations, overflows = json.loads(run.stdout.strip().splitlines()[-1])
    assert len(deviations) == 6 and max(deviations.values()) <= 1e-12, deviations
    assert overflows


def test_packing_reports_overflow():
    """A row with more neighbours inside the support than slots sets the overflow flag."""
    physics, _, state = jf.build(_step_tank())
    nbrs, _ = stage.update_neighbours(physics, state)
    _, overflow = support_neighbours(state.fluid.x, state.fluid.mask, nbrs.idx,
                                     physics.fluid.support, 10)
    assert bool(overflow)


@eqx.filter_jit
def _ghosts_overflow(physics, model, state, x, nbrs):
    """Whether each link's ghosts overflow 4 slots (the full list's links and neighbours)."""
    n = physics.fluid.n_particles
    fp, _ = fluid_pairs(x, state.fluid.mask, nbrs.idx, physics.fluid.support, model.fluid.volume)
    _, _, links, _ = stage.near_wall_links(
        nbrs.idx, nbrs.n_points, state.fluid.mask, state.walls.anchor_features,
        physics.walls.n_features, n_rows=n, n_slots=CANDIDATES, n_links=CANDIDATES * n)
    feats = ierp.features(physics.walls, state.walls)
    i = jnp.clip(links.particle, 0, n - 1)
    rows = jax.tree.map(lambda a: a[jnp.clip(links.feature, 0, physics.walls.n_features - 1)], feats)
    return _ghosts_in_support(x, i, fp.j[i], fp.ok[i] & (links.particle < n)[:, None], rows,
                              physics.fluid.support, 4)[-1]


if __name__ == "__main__":
    box = _jiggled(_box())
    print(json.dumps([_packing_deviations(*box), bool(_ghosts_overflow(*box))]))
