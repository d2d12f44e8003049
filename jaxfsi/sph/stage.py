"""The fluid stages of one CSS step (DESIGN.md §3, steps 1–4), as pure functions of
(physics, model, state)."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ..errors import ErrorBit, flag
from ..walls import ierp
from . import isph, neighbours
from .pairs import (
    cut_across_walls, fluid_pairs, mirror_slots, near_wall_rows, support_neighbours, wall_links,
    wall_pairs,
)


class FluidStep(eqx.Module):
    """Intermediate results of a fluid step that other stages and diagnostics read."""

    x: jax.Array
    v: jax.Array
    p: jax.Array
    rho: jax.Array
    surface: jax.Array
    iterations: jax.Array
    residual: jax.Array
    loads: isph.WallLoads | None
    errors: jax.Array


def update_neighbours(physics, state):
    """Stage 1: refresh the particles' neighbour list over particles and wall anchors."""
    anchors = None if physics.walls is None else ierp.anchor_positions(state.walls)
    pts = neighbours.list_positions(physics.fluid, state.fluid.x, anchors)
    nbrs = neighbours.update(physics.fluid, state.nbrs, pts)
    return nbrs, flag(nbrs.overflow, ErrorBit.NEIGHBOUR_OVERFLOW)


def near_wall_links(idx, list_length: int, mask, anchor_features, n_features: int, *,
                    n_rows: int, n_slots: int, n_links: int):
    """The near-wall rows, their candidate features and the (particle, feature) links, from the
    neighbour list's fluid rows ``idx`` (N, K) (padding = ``list_length``).

    Returns rows (R,), candidates (R, C), :class:`~jaxfsi.sph.pairs.WallLinks` and the
    CANDIDATE / WALL_ROWS / WALL_LINKS overflow bits.
    """
    n = idx.shape[0]
    rows, too_many_rows = near_wall_rows(idx, n, anchor_features.shape[0], mask, n_rows)
    idx_rows = jnp.where((rows < n)[:, None], idx[jnp.clip(rows, 0, n - 1)], list_length)
    cand, bit = neighbours.candidates(idx_rows, n, anchor_features, n_features, n_slots)
    links, too_many_links = wall_links(rows, cand, n, n_features, n_links)
    bits = (bit | flag(too_many_rows, ErrorBit.WALL_ROWS_OVERFLOW)
            | flag(too_many_links, ErrorBit.WALL_LINKS_OVERFLOW))
    return rows, cand, links, bits


def fluid_step(physics, model, state, nbrs) -> FluidStep:
    """Stages 2–4: predictor, pressure Poisson equation and projection at xⁿ."""
    fp_static, fm, fl = physics.fluid, model.fluid, state.fluid
    dtype = fl.x.dtype
    dt = model.dt.astype(dtype)
    n = fp_static.n_particles
    idx = nbrs.idx
    inside, too_many = support_neighbours(fl.x, fl.mask, idx, fp_static.support,
                                          min(fp_static.ppe_slots, idx.shape[1]))
    errors = flag(too_many, ErrorBit.PPE_SLOTS_OVERFLOW)

    wp = None
    slip = False
    if physics.walls is not None:
        slip = physics.walls.slip
        n_feat = physics.walls.n_features
        feats = ierp.features(physics.walls, state.walls)
        rows, cand, links, bits = near_wall_links(
            idx, nbrs.n_points, fl.mask, state.walls.anchor_features, n_feat,
            n_rows=fp_static.wall_rows, n_slots=physics.walls.candidate_capacity,
            n_links=fp_static.wall_links,
        )
        errors = errors | bits
        if physics.walls.thin:
            inside = cut_across_walls(fl.x, inside, rows, cand, feats)
    fp, wsum = fluid_pairs(fl.x, fl.mask, inside, fp_static.support, fm.volume.astype(dtype))
    if physics.walls is not None:
        wp, wsum_wall, too_many_ghosts = wall_pairs(
            fl.x, fl.v, fl.mask, fp, feats, links, fp_static.support, fm.volume.astype(dtype),
            model.gravity.astype(dtype), dt, mirror_slots(fl.x.shape[1], fp_static.ppe_slots))
        errors = errors | flag(too_many_ghosts, ErrorBit.PPE_SLOTS_OVERFLOW)
        wsum = wsum + wsum_wall

    density = fm.density.astype(dtype)
    surface = (wsum < fm.surface_threshold * fm.n0) | ~fl.mask

    # Predictor: viscosity and gravity.
    accel = jnp.broadcast_to(model.gravity.astype(dtype), fl.v.shape)
    visc_triple = None
    if fp_static.viscous:
        lap_v, visc_lap_triple = isph.laplacian_vector(fl.v, fp, wp, slip)
        nu = fm.viscosity.astype(dtype)
        accel = accel + nu * lap_v
        visc_triple = None if visc_lap_triple is None else nu * visc_lap_triple
    v_star = jnp.where(fl.mask[:, None], fl.v + dt * accel, 0.0)

    # Pressure Poisson equation (6).
    div = isph.divergence(v_star, fp, wp)
    relax = isph.relaxation_source(wsum / fm.n0, surface, density, fm.relaxation,
                                   fm.relaxation_step.astype(dtype), dt)
    rhs = density / dt * div + relax
    if wp is not None:
        rhs = rhs - isph.neumann_source(wp, density, n)
    coef = isph.ppe_coefficients(fp, wp)
    present = jnp.sum(coef, axis=1)
    if wp is not None:
        present = present + wp.to_particles(wp.lap[:, -1], n)  # own ghosts
    deficit = jnp.maximum(fm.laplacian_full - present, 0.0).astype(jnp.float64)
    p64, iterations, residual = isph.solve_pressure(
        rhs, coef, fp.j, deficit, ~fl.mask, fl.p, fl.x, tol=fm.cg_tol,
        maxiter=fp_static.cg_maxiter, n_coarse=fp_static.cg_coarse,
    )
    errors = errors | flag(residual > fm.cg_tol, ErrorBit.CG_NOT_CONVERGED)
    p = p64.astype(dtype)

    # Projection and position update.
    a_p, p_triple = isph.pressure_acceleration(p, density, fp, wp)
    v_new = jnp.where(fl.mask[:, None], v_star + dt * a_p, 0.0)
    if wp is not None:
        v_new, guard = isph.impermeability(fl.x, v_new, dt, feats, rows, links, cand.shape[1],
                                           fm.clearance.astype(dtype))
    x_new = fl.x + dt * v_new

    loads = None
    if wp is not None:
        triple = p_triple if visc_triple is None else p_triple + visc_triple
        mass = density * fm.volume.astype(dtype)
        force, f_link, power, p_link = isph.wall_loads(triple, mass, wp, n_feat, guard, dt)
        moment = isph.moments(f_link, wp, feats.origin, n_feat)
        loads = isph.WallLoads(force=force, moment=moment, power=power, link_force=f_link,
                               link_point=wp.contact, link_feature=wp.links.feature,
                               link_power=p_link)

    return FluidStep(
        x=x_new, v=v_new, p=p, rho=density * wsum / fm.n0, surface=surface,
        iterations=iterations, residual=residual.astype(dtype), loads=loads, errors=errors,
    )
