"""Static switches and counts derived from the scene, never from parameter values (DESIGN.md §2).

Everything here is a Python bool, int, float-as-geometry-constant or string; changing it recompiles. A
subsystem that is ``None`` is never traced.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx


class Physics(eqx.Module):
    """Which subsystems exist and their static configuration.

    Attributes:
        dim: 2 or 3.
        dtype: "float64" or "float32", the dtype of state and operators.
        fluid: ``jaxfsi.sph.FluidPhysics`` or ``None``.
        walls: ``jaxfsi.walls.WallPhysics`` or ``None``.
        frame: the frame solver's static part or ``None``.
        coupling: ``jaxfsi.coupling.types.CouplingPhysics`` when fluid and frame interact.
    """

    dim: int = eqx.field(static=True)
    dtype: str = eqx.field(static=True)
    fluid: Any = None
    walls: Any = None
    frame: Any = None
    coupling: Any = None


class Model(eqx.Module):
    """Traced parameters: every continuous quantity a user may calibrate or sweep (DESIGN.md §2).

    Attributes:
        dt: time step (s).
        gravity: (dim,) acceleration (m/s²).
        fluid, walls, frame, coupling: the subsystems' parameters, ``None`` where absent.
    """

    dt: Any
    gravity: Any
    fluid: Any = None
    walls: Any = None
    frame: Any = None
    coupling: Any = None
