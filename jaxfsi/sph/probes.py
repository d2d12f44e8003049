"""Probes of fluid and wall state (see :mod:`jaxfsi.probes`)."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from ..probes import Probe


class WallPressure(Probe):
    """Mean pressure the fluid puts on a set of wall segments: −Σ F·n_out / length (Pa).

    ``direction`` is the unit vector of the load measured (e.g. (0, −1) for the floor: the fluid
    pushes it down); ``length`` the total length (m, 2D) or area (m², 3D) of the segments.
    """

    features: tuple[int, ...] = eqx.field(static=True)
    direction: tuple[float, ...] = eqx.field(static=True)
    length: float = eqx.field(static=True)

    def __call__(self, physics, model, state):
        f = state.walls.force[jnp.asarray(self.features)]
        return jnp.sum(f @ jnp.asarray(self.direction, f.dtype)) / self.length


class SurgeFront(Probe):
    """Dam-break front: largest distance from the back wall of the particles on the bed, plus
    dx/2, ignoring isolated droplets (summed density below ``droplet_fraction`` ρ₀) (m). The
    front runs along x; the last axis is vertical (y in 2D, z in 3D)."""

    back_wall: float = eqx.field(static=True)
    bed: float = eqx.field(static=True)
    dx: float = eqx.field(static=True)
    droplet_fraction: float = eqx.field(static=True, default=0.3)

    def __call__(self, physics, model, state):
        fl = state.fluid
        on_bed = fl.mask & (fl.x[:, -1] < self.bed + 1.5 * self.dx)
        attached = fl.rho > self.droplet_fraction * model.fluid.density
        dist = jnp.where(on_bed & attached, fl.x[:, 0] - self.back_wall, -jnp.inf)
        return jnp.max(dist) + 0.5 * self.dx


class KineticEnergy(Probe):
    """Kinetic energy of the fluid (J; J/m in 2D)."""

    def __call__(self, physics, model, state):
        return state.energy.kinetic


class CGIterations(Probe):
    """Iterations of the last PPE solve."""

    def __call__(self, physics, model, state):
        return state.fluid.cg_iterations


class PeakSpeed(Probe):
    """Largest particle speed (m/s)."""

    def __call__(self, physics, model, state):
        fl = state.fluid
        return jnp.max(jnp.where(fl.mask, jnp.linalg.norm(fl.v, axis=1), 0.0))
