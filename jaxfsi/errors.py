"""Run-time error bits carried in the state and OR-ed every step (DESIGN.md §2, §6).

The bits are plain ``int32`` in the state so that they survive ``jit``/``vmap``/``grad``;
:class:`ErrorBit` names them on the host side.
"""

from __future__ import annotations

import enum

import jax.numpy as jnp


class ErrorBit(enum.IntFlag):
    """One bit per failure mode; a state's ``errors`` field is their OR over all steps so far."""

    NONE = 0
    NEIGHBOUR_OVERFLOW = 1 << 0
    CANDIDATE_OVERFLOW = 1 << 1
    CG_NOT_CONVERGED = 1 << 2
    NEWTON_NOT_CONVERGED = 1 << 3
    NAN = 1 << 4
    PARTICLE_ESCAPE = 1 << 5
    FRACTURE_SLOTS_EXHAUSTED = 1 << 6
    CONTACT_OVERFLOW = 1 << 7
    WALL_ROWS_OVERFLOW = 1 << 8
    PPE_SLOTS_OVERFLOW = 1 << 9
    WALL_LINKS_OVERFLOW = 1 << 10
    CONTACT_TUNNELLING = 1 << 11


#: Bits that a re-allocation and re-run of the chunk can cure.
RECOVERABLE = (ErrorBit.NEIGHBOUR_OVERFLOW | ErrorBit.CANDIDATE_OVERFLOW
               | ErrorBit.CONTACT_OVERFLOW | ErrorBit.WALL_ROWS_OVERFLOW
               | ErrorBit.PPE_SLOTS_OVERFLOW | ErrorBit.WALL_LINKS_OVERFLOW)

_STAGE_OF = {
    ErrorBit.NEIGHBOUR_OVERFLOW: "neighbour update (fluid-fluid list)",
    ErrorBit.CANDIDATE_OVERFLOW: "neighbour update (particle-polygon candidates)",
    ErrorBit.CG_NOT_CONVERGED: "linear solve (the PPE's CG, or the frame's matrix-free Krylov solve)",
    ErrorBit.NEWTON_NOT_CONVERGED: "frame equilibrium iterations (Newmark/Newton)",
    ErrorBit.NAN: "state update (NaN or Inf in positions, velocities or pressure)",
    ErrorBit.PARTICLE_ESCAPE: "position update (a particle left the domain)",
    ErrorBit.FRACTURE_SLOTS_EXHAUSTED: "fracture (no spare node slots)",
    ErrorBit.CONTACT_OVERFLOW: "contact candidate list",
    ErrorBit.WALL_ROWS_OVERFLOW: "neighbour update (more near-wall particles than wall-pair rows)",
    ErrorBit.PPE_SLOTS_OVERFLOW: ("PPE assembly (more neighbours in a particle's support than slots, or in 3D more "
                                  "mirrored neighbours in it than two thirds of them)"),
    ErrorBit.WALL_LINKS_OVERFLOW: "neighbour update (more particle-feature links than wall-pair rows)",
    ErrorBit.CONTACT_TUNNELLING: ("frame contact (a contact particle would travel more than half its diameter in "
                                  "one step and could pass through a wall or member unseen: reduce dt, or enlarge "
                                  "Contact.particle_diameter)"),
}


def flag(condition, bit: ErrorBit):
    """``bit`` where ``condition`` holds, else 0, as a traced int32."""
    return jnp.where(condition, jnp.int32(int(bit)), jnp.int32(0))


def describe(bits: int) -> str:
    """A human sentence for an error word: which stages failed."""
    bits = ErrorBit(int(bits))
    if not bits:
        return "no errors"
    return "; ".join(f"{b.name} in {_STAGE_OF[b]}" for b in ErrorBit if b and b in bits)
