"""The simulation state pytree (DESIGN.md §2): absent subsystems are ``None``."""

from __future__ import annotations

from typing import Any

import equinox as eqx
from jaxtyping import Array, Float, Int


class Energy(eqx.Module):
    """Energy ledger of the fluid and walls (J, or J/m in 2D), accumulated every step.

    Viscosity, the projection and the wall guard only remove energy, so kinetic + potential should
    never exceed ``initial`` plus ``wall_work``; ``peak_excess`` records by how much it ever did
    (the hard cases bound it).

    Attributes:
        kinetic, potential: the current values.
        initial: kinetic + potential at t = 0.
        wall_work: work done on the fluid by moving walls so far.
        peak_excess: max over the steps so far of kinetic + potential − initial − wall_work.
    """

    kinetic: Float[Array, ""]
    potential: Float[Array, ""]
    initial: Float[Array, ""]
    wall_work: Float[Array, ""]
    peak_excess: Float[Array, ""]


class State(eqx.Module):
    """Everything that changes during a run.

    Attributes:
        t: simulated time (s); in a static frame analysis the load factor.
        step: number of steps taken.
        fluid: ``jaxfsi.sph.FluidState`` or ``None``.
        walls: ``jaxfsi.walls.WallState`` or ``None``.
        frame: the frame solver's state or ``None``.
        coupling: ``jaxfsi.coupling.types.CouplingState`` when the scene has fluid and frame.
        nbrs: the fluid particles' neighbour list over particles and wall anchors (jax-md cell list),
            or ``None``.
        errors: OR of :class:`jaxfsi.errors.ErrorBit` over all steps.
        energy: :class:`Energy` ledger of the fluid, or ``None``.
    """

    t: Float[Array, ""]
    step: Int[Array, ""]
    fluid: Any = None
    walls: Any = None
    frame: Any = None
    coupling: Any = None
    nbrs: Any = None
    errors: Int[Array, ""] = None
    energy: Energy | None = None
