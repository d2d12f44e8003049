"""Energy ledger of the fluid (DESIGN.md §2): kinetic, potential and work of moving walls."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from .state import Energy


def fluid_energies(physics, model, fluid):
    """Kinetic ½ Σ m v² and potential −Σ m g·x of the real particles (J; J/m in 2D)."""
    mass = model.fluid.density * model.fluid.volume
    w = fluid.mask.astype(fluid.x.dtype)
    kinetic = 0.5 * mass * jnp.sum(w[:, None] * fluid.v**2)
    potential = -mass * jnp.sum(w[:, None] * fluid.x * model.gravity.astype(fluid.x.dtype))
    return kinetic, potential


@eqx.filter_jit
def initial(physics, model, fluid) -> Energy:
    """The ledger at t = 0 (compiled: at build time its operations would each compile alone)."""
    kinetic, potential = fluid_energies(physics, model, fluid)
    zero = jnp.zeros_like(kinetic)
    return Energy(kinetic=kinetic, potential=potential, initial=kinetic + potential,
                  wall_work=zero, peak_excess=zero)


def update(physics, model, state, wall_work_increment) -> Energy:
    """The ledger after a step: current energies, the accumulated wall work and the peak excess."""
    kinetic, potential = fluid_energies(physics, model, state.fluid)
    e = state.energy
    wall_work = e.wall_work + wall_work_increment.astype(kinetic.dtype)
    excess = kinetic + potential - e.initial - wall_work
    return Energy(kinetic=kinetic, potential=potential, initial=e.initial, wall_work=wall_work,
                  peak_excess=jnp.maximum(e.peak_excess, excess))
