"""Stabilized ISPH (paper §2(1); Asai et al. 2012) with IERP walls: predictor, PPE, projection.

Time stepping of one step (DESIGN.md §3, steps 2–4):

1. v* = vⁿ + Δt (ν ∇²vⁿ + g)                                  viscosity by eq. (5) + walls
2. ∇²pⁿ⁺¹ = ρ₀/Δt ∇·v* + a ρ₀ (1 − ⟨n⟩ⁿ/n₀)/(Δt Δt_c)          eq. (6), ⟨ρ⟩ = ρ₀ ⟨n⟩/n₀,
   a = max(α, |1 − ⟨n⟩ⁿ/n₀|) and Δt_c the CFL step (:func:`relaxation_source`),
   the walls entering as a Neumann condition on the ghosts' pressure
3. vⁿ⁺¹ = v* − Δt/ρ₀ ∇pⁿ⁺¹,  xⁿ⁺¹ = xⁿ + Δt vⁿ⁺¹              symmetric gradient, eq. (10)

All operators use ρ₀ (constant particle volume V), so that the PPE operator is symmetric and the
pressure forces between particles, and between particles and walls, are equal and opposite
(DESIGN.md §4). Free-surface particles (⟨n⟩ < β n₀) are Dirichlet p = 0.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ..walls import ierp
from . import cg, coarse
from .pairs import FluidPairs, WallLinks, WallPairs


class WallLoads(eqx.Module):
    """What the fluid exerts on each wall feature in one step (the exact reaction, eq. (25)).

    Attributes:
        force: (F, dim) force on each feature (N; N/m in 2D).
        moment: (F,) moment about the feature's origin (N·m; N·m/m in 2D).
        power: power the walls deliver to the fluid (W; W/m in 2D).
        link_force: (L, dim) force of each (particle, feature) link on its feature, guard
            impulses included (the summands of ``force``; what the coupling distributes).
        link_point: (L, dim) where it acts: the feature's nearest point to the particle (m).
        link_feature: (L,) the link's feature (padding = the feature count).
        link_power: (L,) the power its feature puts into the fluid through that link (W; W/m).
    """

    force: jax.Array
    moment: jax.Array
    power: jax.Array
    link_force: jax.Array
    link_point: jax.Array
    link_feature: jax.Array
    link_power: jax.Array


def ghost_velocity(v_j, v_wall, normal, slip: bool):
    """Velocity carried by a mirrored particle: no-slip reverses v_j − v_wall; slip reverses only
    its normal part (point mirrors at corners always reverse fully)."""
    rel = v_j - v_wall
    if not slip:
        return v_wall - rel
    reflected = rel - 2.0 * jnp.sum(rel * normal, axis=-1, keepdims=True) * normal
    has_normal = jnp.sum(normal * normal, axis=-1, keepdims=True) > 0.5
    return v_wall + jnp.where(has_normal, reflected, -rel)


def _wall_ghosts(u, wp: WallPairs, slip: bool):
    return ghost_velocity(u[wp.j], wp.v_wall, wp.normal, slip)


def laplacian_vector(u, fp: FluidPairs, wp: WallPairs | None, slip: bool):
    """⟨∇²u⟩ᵢ (eq. 5) with the wall terms derived the same way (the paper's (11) repeats (10)).
    Returns the total and the per-(link, slot) wall contributions."""
    total = jnp.sum(fp.lap[..., None] * (u[fp.j] - u[:, None, :]), axis=1)
    if wp is None:
        return total, None
    i, _ = wp.particles(u.shape[0])
    per_triple = wp.lap[..., None] * (_wall_ghosts(u, wp, slip) - u[i][:, None, :])
    return total + wp.to_particles(jnp.sum(per_triple, axis=1), u.shape[0]), per_triple


def divergence(u, fp: FluidPairs, wp: WallPairs | None):
    """⟨∇·u⟩ᵢ by eq. (4) for the PPE source, the mirrored neighbours carrying u_j unchanged.

    The ghosts only complete the kernel support here (an even extension, no jump at the wall); the
    wall itself enters the PPE once, as the Neumann head of :func:`neumann_source`. Reversing the
    ghosts' normal velocity as well would impose the wall twice — once as a compression in this
    source and once as the head in the gradient — and the projection would overshoot an approach
    by a factor of about two, so that near-wall pressures flip sign from step to step and impacts
    diverge."""
    total = jnp.sum(fp.gw * (u[fp.j] - u[:, None, :]), axis=(1, 2))
    if wp is None:
        return total
    i, _ = wp.particles(u.shape[0])
    per_link = jnp.sum(wp.gw * (u[wp.j] - u[i][:, None, :]), axis=(1, 2))
    return total + wp.to_particles(per_link, u.shape[0])


def relaxation_source(n_ratio, surface, density, alpha, step, dt):
    """The density-relaxation part of the PPE source (Pa/m²), eq. (6) with two departures
    (README, "Departures from the paper").

    ``n_ratio`` is ⟨n⟩/n₀, ε = 1 − ⟨n⟩/n₀ the particle's density error. The source is
    ρ₀ a ε/(Δt Δt_c) instead of eq. (6)'s ρ₀ α ε/Δt², with

    - a = max(α, |ε|): the coefficient grows with the particle's own error, as in the
      error-compensating source of Khayyer & Gotoh (2011). A particle squeezed 15 % at an impact
      is then pushed back to n₀ at once instead of by α = 0.5 % of its error per step, which left
      it to be over-corrected by the next step's divergence term: the pressure flipped sign from
      step to step, and in float32 a particle could be shot off at 37 m/s;
    - Δt_c = ``step`` (s), the scene's CFL step, in place of one of the Δt: the projection then
      aims at ∇·v = −a ε/Δt_c, a decay of the density error at the rate a/Δt_c whatever Δt.
      With Δt² a fixed α relaxed faster the smaller the step, and the work a piston does
      depended on Δt through it. At Δt = Δt_c the two forms agree.

    The relaxation acts in the bulk only: at the ``surface`` ⟨n⟩ < n₀ is missing support, not
    expansion.
    """
    error = 1.0 - n_ratio
    coefficient = jnp.maximum(alpha, jnp.abs(error))
    return jnp.where(surface, 0.0, coefficient * density * error / (dt * step))


def neumann_source(wp: WallPairs, density, n: int):
    """ρ₀ Σ lap · head (Pa/m²) on each of the n particles: the part of ∇²p (eq. 5) that the
    ghosts' pressure head adds to the mirrored pairs, which carry p_j + ρ₀·head. It is known
    before the solve, so it moves to the right-hand side, and the PPE and the projection see the
    same ghost pressure."""
    return wp.to_particles(density * jnp.sum(wp.lap * wp.head, axis=1), n)


def pressure_acceleration(p, density, fp: FluidPairs, wp: WallPairs | None):
    """−⟨∇p/ρ⟩ᵢ in the symmetric form of eq. (10); also the per-(link, slot) wall parts.

    A mirrored neighbour carries p_j plus the wall's hydrostatic head (``WallPairs.head``)."""
    pij = (p[:, None] + p[fp.j]) / density
    total = -jnp.sum(fp.gw * pij[..., None], axis=1)
    if wp is None:
        return total, None
    i, _ = wp.particles(p.shape[0])
    pw = (p[i][:, None] + p[wp.j]) / density + wp.head
    per_triple = -wp.gw * pw[..., None]
    return total + wp.to_particles(jnp.sum(per_triple, axis=1), p.shape[0]), per_triple


def ppe_coefficients(fp: FluidPairs, wp: WallPairs | None):
    """Off-diagonal weights c_ik of −∇²: (−∇²p)ᵢ = Σ_k c_ik (pᵢ − p_j), fluid plus mirrored pairs
    (a mirrored pair couples i to the same j, so its weight adds to that slot)."""
    coef = fp.lap
    if wp is None:
        return coef
    if wp.column is None:
        return coef + wp.to_particles(wp.lap[:, :-1], coef.shape[0])  # the last slot is i's own ghost
    return coef.at[wp.links.particle[:, None], wp.column].add(wp.lap[:, :-1], mode="drop")


def solve_pressure(rhs, coef, j, deficit, padding, p_guess, x, *, tol, maxiter, n_coarse: int):
    """Solve −∇²p = −rhs for every particle, in float64.

    The free surface enters through the kernel's missing support: where a particle lacks
    neighbours, the missing Laplacian weight ``deficit`` couples it to p = 0 outside — a Dirichlet
    condition at the true surface, about dx/2 beyond the outermost particles, instead of p = 0 on
    those particles themselves. The operator stays symmetric positive definite.
    ``padding`` rows are p = 0. CG is preconditioned by Jacobi plus a coarse correction on
    ``n_coarse`` aggregates of the particles at ``x`` (:mod:`jaxfsi.sph.coarse`), or by Jacobi
    alone where ``n_coarse`` is 0.
    """
    live = ~padding
    coef64 = jnp.where(live[:, None], coef.astype(jnp.float64), 0.0)
    deficit = jnp.where(live, deficit, 0.0)
    diag = jnp.where(padding, 1.0, jnp.sum(coef64, axis=1) + deficit)
    diag = jnp.where(diag > 0.0, diag, 1.0)

    inv_diag = 1.0 / diag

    def jacobi(r):
        return inv_diag * r

    precondition = jacobi
    if n_coarse > 0:
        precondition = coarse.two_level(coef64, j, deficit, diag, x, live, n_coarse)

    def matvec(q):
        # A q = diag·q − Σ_k c_ik q_jk: padding rows are the identity (diag 1, no weights), and
        # no weight couples a live row to padding, so q needs no masking. Masking it here (a
        # select feeding the gather) doubled the cost of each product on the CPU.
        return diag * q - jnp.sum(coef64 * q[j], axis=1)

    b = jnp.where(padding, 0.0, -rhs.astype(jnp.float64))
    x0 = jnp.where(padding, 0.0, p_guess.astype(jnp.float64))
    return cg.solve(matvec, b, x0=x0, precondition=precondition, tol=tol, maxiter=maxiter)


#: Gauss–Seidel sweeps of the guard over the candidate faces. In a wedge of angle θ, stopping the
#: approach to one face moves a particle towards the other by cos θ of the correction, so one sweep
#: leaves particles creeping through an acute apex; each sweep shrinks the remainder by cos²θ
#: (0.59 at 40°), and four leave 12 % of one sweep's.
GUARD_SWEEPS = 4


class Guard(eqx.Module):
    """What the impermeability guard did in one step, on the near-wall rows.

    Attributes:
        dv: (R, C, dim) velocity change given to row r's particle by its candidate feature c (m/s).
        v_wall: (R, C, dim) wall velocity at the nearest point of that feature (m/s).
    """

    dv: jax.Array
    v_wall: jax.Array


def impermeability(x, v, dt, feats, rows, links: WallLinks, n_slots: int, clearance_min):
    """Stop particles from approaching a wall closer than ``clearance_min`` within one step.

    The mirrored terms bound the wall-normal velocity only in proportion to how complete the kernel
    support is, so a free-surface particle sliding on a wall (the toe of a surge) is held up by a
    fraction of its weight and creeps into the wall. Here, after the projection, the velocity
    relative to each candidate feature (segments where i projects onto them, convex corners in their
    wedge) is limited so that the clearance after the position update is not below
    ``clearance_min`` — or, if it already is, does not shrink. The guard only ever removes approach
    velocity (it never pushes a particle out), so it dissipates energy; the impulse is returned per
    feature so that the exact wall reaction keeps momentum conserved. Slots are treated one after the
    other, so that two faces of a corner do not both remove the same velocity, and the sweep over
    them is repeated ``GUARD_SWEEPS`` times, so that an acute wedge's two faces are both met.
    Only the near-wall ``rows`` (:func:`jaxfsi.sph.pairs.near_wall_rows`, padding = N) have
    candidates, ``n_slots`` each; the clearances are measured on the ``links`` (the slots that
    hold a feature, :func:`jaxfsi.sph.pairs.wall_links`) and laid out by row and slot for the
    sweeps, since in 3D one slot in six holds a feature and a feature's row is some 1.5 kB.
    Every other particle is left as it is.

    Returns the corrected velocity (N, dim) and the :class:`Guard` record.
    """
    n, n_feat = x.shape[0], feats.kind.shape[0]
    feat_rows = jax.tree.map(lambda a: a[jnp.clip(links.feature, 0, n_feat - 1)], feats)
    i = jnp.clip(links.particle, 0, n - 1)
    dist, normal, v_wall, valid = jax.vmap(ierp.clearance)(feat_rows, x[i])
    shape = (rows.shape[0], n_slots)

    def by_slot(a, fill):
        out = jnp.full(shape + a.shape[1:], fill, a.dtype)
        return out.at[links.row, links.slot].set(a, mode="drop")  # padding links (row = R) drop

    dist, normal, v_wall = (by_slot(a, 0) for a in (dist, normal, v_wall))
    valid = by_slot(valid & (links.particle < n), False)
    v_row = v[jnp.clip(rows, 0, n - 1)]
    dvs = [jnp.zeros_like(v_row) for _ in range(n_slots)]
    for _ in range(GUARD_SWEEPS):
        for c in range(n_slots):
            u_n = jnp.sum((v_row - v_wall[:, c]) * normal[:, c], axis=-1)
            slowest = jnp.minimum(0.0, (dist[:, c] - clearance_min) / -dt)
            dv_n = jnp.where(valid[:, c] & (u_n < slowest), slowest - u_n, 0.0)
            dv = dv_n[:, None] * normal[:, c]
            v_row = v_row + dv
            dvs[c] = dvs[c] + dv
    dv = jnp.stack(dvs, axis=1)
    return v.at[rows].add(jnp.sum(dv, axis=1), mode="drop"), Guard(dv=dv, v_wall=v_wall)


def wall_loads(per_triple_accel, mass, wp: WallPairs, n_features: int, guard: Guard, dt):
    """Sum −m aᵢ over the triples of each feature, and the guard's impulses −m Δv/Δt: the force
    each feature receives (eq. 25), per link for the moments, and the power the walls put into
    the fluid, in all and per link."""
    f_triple = -mass * per_triple_accel  # (L, K+1, dim): force on the wall
    f_guard = -mass * guard.dv / dt  # (R, C, dim)
    links = wp.links
    real = links.row < f_guard.shape[0]
    row = jnp.clip(links.row, 0, f_guard.shape[0] - 1)
    guard_link = jnp.where(real[:, None], f_guard[row, links.slot], 0.0)
    f_link = jnp.sum(f_triple, axis=1) + guard_link
    force = jax.ops.segment_sum(f_link, links.feature, num_segments=n_features + 1)
    power = -jnp.sum(f_triple * wp.v_wall) - jnp.sum(f_guard * guard.v_wall)
    p_link = (-jnp.sum(f_triple * wp.v_wall, axis=(1, 2))
              - jnp.sum(guard_link * guard.v_wall[row, links.slot], axis=1))
    return force[:n_features], f_link, power, p_link


def moments(f_link, wp: WallPairs, origin, n_features: int):
    """Moment of each feature's load about its origin, applied at the nearest points: the
    z-moment (F,) in 2D, the vector (F, 3) in 3D."""
    feature = wp.links.feature
    arm = wp.contact - origin[jnp.clip(feature, 0, n_features - 1)]
    if arm.shape[-1] == 2:
        m = arm[..., 0] * f_link[..., 1] - arm[..., 1] * f_link[..., 0]
    else:
        m = jnp.cross(arm, f_link)
    live = (feature < n_features).reshape(feature.shape + (1,) * (m.ndim - 1))
    m = jnp.where(live, m, 0.0)
    return jax.ops.segment_sum(m, feature, num_segments=n_features + 1)[:n_features]
