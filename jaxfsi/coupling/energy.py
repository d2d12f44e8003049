"""The energy budget of a coupled run: fluid and structure together (DESIGN.md §2).

The fluid's ledger books the work every wall does on it, the frame's the work of every load on
it (gravity and the fluid's). Summed, the interface's two works cancel when the coupling passes
energy on exactly, and what remains is the work of the prescribed motions. So

    E(t) − E(0) − W_prescribed ≤ 0,   E = K_f + P_f + (K_s + U_s + D_s + P_s) / b,

with K kinetic, P potential (gravity), U the frame's elastic energy, D_s what plasticity and
damping dissipated (less the stored-energy change at hinge events) and W_prescribed the fluid's
wall work less the members' part of it; in 2D everything is per metre of depth, the frame's
energy spread over its members' width b. A positive excess is energy the staggered scheme
created.
"""

from __future__ import annotations

import jax.numpy as jnp

from ..frame.assembly import lumped_mass
from .transfer import member_links


def frame_energy(physics, model, frame):
    """K_s + U_s + D_s + P_s of the frame (J: the whole frame's, its members' width b included)."""
    mass = lumped_mass(physics.frame, model.frame, frame.conn)[:, : physics.dim]
    potential = -jnp.sum(mass * frame.x * model.gravity.astype(frame.x.dtype))
    return (frame.kinetic + frame.elastic + frame.plastic_dissipation + frame.damping_dissipation
            - frame.event_energy + potential)


def member_depth(model):
    """The out-of-plane width b (m) over which the frame's energy is spread in 2D: the members'
    width, their mass-weighted mean where they differ.

    The 2D fluid's ledger is per metre of depth, the frame's is its members' own (mass ρ b d L,
    loads the fluid's times b), so the frame's energy over b is its share per metre. With one
    width for all members (every library scene) that is exact: a frame of width b and one of
    width 1 m move alike, and their budgets per metre agree to round-off. With mixed widths the
    fluid beside each member stands for a different depth and no single ledger is exact; the
    mean is the stated approximation."""
    frame = model.frame
    mass = frame.rho * frame.A * frame.L0 * frame.mask
    width = model.coupling.width.astype(mass.dtype)
    return jnp.sum(mass * width) / jnp.maximum(jnp.sum(jnp.where(width > 0, mass, 0.0)), jnp.finfo(mass.dtype).tiny)


def system_energy(physics, model, state):
    """E = K_f + P_f + (K_s + U_s + D_s + P_s) / b (J; J/m in 2D): the fluid's energies per metre
    of depth and the frame's spread over its members' width b (:func:`member_depth`); in 3D
    both are whole-body energies (J)."""
    fluid = state.energy.kinetic + state.energy.potential
    frame = frame_energy(physics, model, state.frame)
    return fluid + (frame / member_depth(model) if physics.dim == 2 else frame)


def excess(physics, model, state):
    """E(t) − E(0) − W_prescribed (J): energy the coupled scheme created (≤ 0 when it does not)."""
    prescribed = state.energy.wall_work - state.coupling.member_work
    return system_energy(physics, model, state) - state.coupling.initial_energy - prescribed


def member_power(coupling, walls, loads):
    """The power the member surfaces put into the fluid in one step (W): the links whose feature
    is (partly) a member's (:func:`coupling.transfer.member_links`)."""
    member = member_links(coupling, walls, loads.link_feature)
    return jnp.sum(jnp.where(member, loads.link_power, 0.0))
