"""Probes that read the frame state (``state.frame``), for ``Result.series``."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from ..probes import Probe


class NodeDisplacement(Probe):
    """Displacement (m) of ``node`` along axis ``component`` (0 = x, 1 = y, 2 = z)."""

    node: int = eqx.field(static=True, default=0)
    component: int = eqx.field(static=True, default=0)

    def __call__(self, physics, model, state):
        return state.frame.x[self.node, self.component] - model.frame.X0[self.node, self.component]


class NodePosition(Probe):
    """Position (m) of ``node`` along axis ``component``."""

    node: int = eqx.field(static=True, default=0)
    component: int = eqx.field(static=True, default=0)

    def __call__(self, physics, model, state):
        return state.frame.x[self.node, self.component]


class NodeVelocity(Probe):
    """Velocity (m/s, or rad/s for a rotational DOF) of ``node`` in DOF ``component``."""

    node: int = eqx.field(static=True, default=0)
    component: int = eqx.field(static=True, default=0)

    def __call__(self, physics, model, state):
        return state.frame.v[self.node, self.component]


class NodeRotation(Probe):
    """Rotation (rad) of ``node`` about z (2D: its angle; 3D: the z-axis angle of its rotation
    matrix, atan2(R₁₀, R₀₀), meaningful for rotations mostly about z)."""

    node: int = eqx.field(static=True, default=0)

    def __call__(self, physics, model, state):
        rot = state.frame.rot[self.node]
        return rot if rot.ndim == 0 else jnp.arctan2(rot[1, 0], rot[0, 0])


class LoadFactor(Probe):
    """λ of the scaled loads (static analyses; 1 in dynamics)."""

    def __call__(self, physics, model, state):
        return state.frame.load_factor


class HingeCount(Probe):
    """Number of elements that currently hold a plastic hinge."""

    def __call__(self, physics, model, state):
        return jnp.sum(state.frame.hinge != 0)


class Reaction(Probe):
    """Support reaction (N or N·m) in DOF ``dof`` summed over ``nodes`` (all nodes when empty):
    e.g. the base shear of a pushover."""

    dof: int = eqx.field(static=True, default=0)
    nodes: tuple[int, ...] = eqx.field(static=True, default=())

    def __call__(self, physics, model, state):
        r = state.frame.reaction[:, self.dof]
        return jnp.sum(r[jnp.asarray(self.nodes)]) if self.nodes else jnp.sum(r)


class Energy(Probe):
    """One energy-ledger entry of the frame (J): ``field`` is "kinetic", "elastic",
    "plastic_dissipation", "damping_dissipation" or "external_work"."""

    field: str = eqx.field(static=True, default="kinetic")

    def __call__(self, physics, model, state):
        return getattr(state.frame, self.field)


class CenterVelocity(Probe):
    """Velocity (m/s) of the frame's centre of mass along axis ``component`` (lumped masses)."""

    component: int = eqx.field(static=True, default=1)

    def __call__(self, physics, model, state):
        from .assembly import lumped_mass

        m = lumped_mass(physics.frame, model.frame, state.frame.conn)[:, self.component]
        return jnp.sum(m * state.frame.v[:, self.component]) / jnp.sum(m)


class ContactGap(Probe):
    """The smallest surface gap (m) of any contact particle to a wall or to another member at the
    start of the last step (negative when penetrated)."""

    def __call__(self, physics, model, state):
        return state.frame.contact.min_gap


class ContactPairs(Probe):
    """Active contact pairs of the last step."""

    def __call__(self, physics, model, state):
        return state.frame.contact.pairs


class Momentum(Probe):
    """Linear momentum (kg·m/s) of the frame along axis ``component`` (lumped masses)."""

    component: int = eqx.field(static=True, default=0)

    def __call__(self, physics, model, state):
        from .assembly import lumped_mass

        m = lumped_mass(physics.frame, model.frame, state.frame.conn)[:, self.component]
        return jnp.sum(m * state.frame.v[:, self.component])


class AngularMomentum(Probe):
    """Angular momentum (kg·m²/s) of the frame about the origin, z component: Σ m (x × v)_z of the
    lumped node masses plus the nodes' rotary inertia times their spin about z."""

    def __call__(self, physics, model, state):
        from .assembly import lumped_mass

        fr, dim = state.frame, physics.frame.dim
        m = lumped_mass(physics.frame, model.frame, fr.conn)
        orbital = m[:, 0] * (fr.x[:, 0] * fr.v[:, 1] - fr.x[:, 1] * fr.v[:, 0])
        return jnp.sum(orbital + m[:, -1] * fr.v[:, -1])


class Fractures(Probe):
    """Number of broken element ends so far (explicit fracture, eqs. (21)–(23))."""

    def __call__(self, physics, model, state):
        return jnp.sum(state.frame.broken)
