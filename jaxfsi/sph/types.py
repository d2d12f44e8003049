"""Static part, traced parameters and state of the ISPH fluid."""

from __future__ import annotations

import equinox as eqx
from jaxtyping import Array, Bool, Float, Int


class FluidPhysics(eqx.Module):
    """Static fluid configuration.

    Attributes:
        n_particles: particle slots (real + padding).
        support: kernel support radius h (m) — a geometric constant of the discretisation.
        cutoff: neighbour-list cutoff (m): h plus half the wall-anchor spacing.
        box: (dim,) size of the neighbour-list box (m); positions are shifted by ``origin``.
        origin: (dim,) lower corner of the domain (m).
        skin: neighbour-list skin (m).
        capacity_multiplier: the neighbour list's head-room factor at allocation (cells and rows).
        cg_maxiter: CG iteration cap.
        cg_coarse: aggregates of the two-level CG preconditioner (0: Jacobi only).
        ppe_slots: slots per particle for its neighbours inside the support, on which every
            pair operator and the PPE run (``pairs.support_neighbours``; overflow sets
            PPE_SLOTS_OVERFLOW).
        viscous: whether the viscous term is traced (ν > 0 in the scene).
        wall_rows: near-wall particles that get wall candidates and the guard, one row each
            (overflow sets WALL_ROWS_OVERFLOW); unused without walls.
        wall_links: rows of the mirrored-pair arrays, one per (near-wall particle, candidate
            feature) link (overflow sets WALL_LINKS_OVERFLOW); unused without walls.
    """

    n_particles: int = eqx.field(static=True)
    support: float = eqx.field(static=True)
    cutoff: float = eqx.field(static=True)
    box: tuple[float, ...] = eqx.field(static=True)
    origin: tuple[float, ...] = eqx.field(static=True)
    skin: float = eqx.field(static=True)
    capacity_multiplier: float = eqx.field(static=True)
    cg_maxiter: int = eqx.field(static=True)
    cg_coarse: int = eqx.field(static=True)
    ppe_slots: int = eqx.field(static=True)
    viscous: bool = eqx.field(static=True)
    wall_rows: int = eqx.field(static=True)
    wall_links: int = eqx.field(static=True)


class FluidModel(eqx.Module):
    """Traced fluid parameters (all differentiable).

    Attributes:
        density: reference density ρ₀ (kg/m³).
        viscosity: kinematic viscosity ν (m²/s).
        relaxation: α of eq. (6), the least coefficient of the density relaxation
            (``isph.relaxation_source``).
        relaxation_step: the CFL step Δt_c = COURANT·dx/u (s) on which the relaxation acts.
        volume: particle volume V = dxᵈⁱᵐ (m³, m² in 2D).
        n0: full-support value of Σ V W (≈ 1) on the initial lattice.
        laplacian_full: full-support value of Σ V 2|W'|/r on that lattice (m⁻²).
        surface_threshold: free surface where Σ V W < threshold · n0.
        cg_tol: relative residual at which CG stops.
        clearance: closest approach to a wall within a step (m), see ``isph.impermeability``.
    """

    density: Float[Array, ""]
    viscosity: Float[Array, ""]
    relaxation: Float[Array, ""]
    relaxation_step: Float[Array, ""]
    volume: Float[Array, ""]
    n0: Float[Array, ""]
    laplacian_full: Float[Array, ""]
    surface_threshold: Float[Array, ""]
    cg_tol: Float[Array, ""]
    clearance: Float[Array, ""]


class FluidState(eqx.Module):
    """Particles.

    Attributes:
        x, v: (N, dim) positions (m) and velocities (m/s).
        p: (N,) pressure (Pa) from the last PPE solve.
        rho: (N,) summed density ⟨ρ⟩ = ρ₀ Σ V W / n0 (kg/m³).
        mask: (N,) True for real particles, False for padding.
        surface: (N,) free-surface flag of the last step (Dirichlet p = 0).
        cg_iterations: iterations of the last PPE solve.
        cg_residual: its final relative residual.
    """

    x: Float[Array, "n d"]
    v: Float[Array, "n d"]
    p: Float[Array, " n"]
    rho: Float[Array, " n"]
    mask: Bool[Array, " n"]
    surface: Bool[Array, " n"]
    cg_iterations: Int[Array, ""]
    cg_residual: Float[Array, ""]
