"""Scene → (Physics, Model, State): host-side numpy work, particle generation and validation."""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

from . import energy
from .physics import Model, Physics
from .scene import FluidSpec, Scene
from .sph import kernel, neighbours
from .sph.types import FluidModel, FluidPhysics, FluidState
from .state import State
from .walls import motion
from .walls.ierp import anchor_positions
from .walls.mesh import MeshTopology, mesh_walls
from .walls.topology import Topology, polyline_walls
from .walls.types import WallModel

#: Courant number on the particle spacing: dt ≤ COURANT · dx / u_expected. Every hard case
#: (tests/hard: dam breaks in float32 and viscous, still water, the piston bore's impact on the far
#: wall, the jet into a 40° wedge) runs stably at 0.9× this limit, and the 40-across dam-break front
#: is as close to MPS at 0.36 as at 0.225 (max 2.4 % against 2.6 %).
COURANT = 0.4
#: Viscous limit: dt ≤ VISCOUS · dx² / ν.
VISCOUS = 0.125
#: Wall-anchor spacing over dx. The neighbour cutoff is h + spacing/2; in 3D the fluid neighbours
#: grow with its cube, so anchors are denser on edges there (faces need few, see MeshTopology).
ANCHOR_SPACING = {2: 1.0, 3: 0.5}


def lattice(lo, hi, dx) -> np.ndarray:
    """Particle centres filling the box [lo, hi] on a square lattice, dx/2 inside its faces.

    A layer thinner than dx (a wet bed: a vertical edge t < dx) gets one row dx/2 above its
    bottom, where a lattice's first row sits next to a wall, with the particles spaced dx²/t
    along x instead of dx (at most the layer's width) so that the row holds the layer's volume.
    """
    thin = 0.0 < hi[-1] - lo[-1] < dx * (1.0 - 1e-6)
    axes = []
    for k, (a, b) in enumerate(zip(lo, hi)):
        if thin and k == len(lo) - 1:
            axes.append(np.array([a + 0.5 * dx]))
            continue
        if thin and k == 0:
            n = max(1, int(round((b - a) * (hi[-1] - lo[-1]) / dx**2)))
            axes.append(a + (b - a) / n * (np.arange(n) + 0.5))
            continue
        n = int(round((b - a) / dx))
        if n < 1 or abs(n * dx - (b - a)) > 1e-6 * dx:
            raise ValueError(
                f"fluid.blocks: a block edge of {b - a:g} m is not a whole number of dx = {dx:g} m;"
                " make the block size a multiple of dx (a vertical edge thinner than dx is a wet"
                " bed: one row, spaced to hold its volume)"
            )
        axes.append(a + dx * (np.arange(n) + 0.5))
    grid = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.reshape(-1) for g in grid], axis=1)


def _lattice_distances(dim: int, dx: float, support: float):
    """Distances (m) from a particle to the sites of a complete lattice around it, out to
    beyond the support (the particle itself included, at 0)."""
    m = int(math.ceil(support / dx)) + 1
    offsets = np.stack(np.meshgrid(*[np.arange(-m, m + 1)] * dim, indexing="ij"), -1).reshape(-1, dim)
    return np.linalg.norm(offsets * dx, axis=1)


def full_support_sums(dim: int, dx: float, support: float) -> tuple[float, float]:
    """Σ V W (the reference n₀ of eq. (6), ≈ 1) and Σ V 2|W'|/r (eq. (5)'s weights, m⁻²) over a
    complete lattice around a particle."""
    r = _lattice_distances(dim, dx, support)
    n0 = float(np.sum(dx**dim * np.asarray(kernel.w(r, support, dim))))
    others = r > 0
    lap = float(np.sum(dx**dim * -2.0 * np.asarray(kernel.dw_dr(r[others], support, dim)) / r[others]))
    return n0, lap


#: Head-room of the PPE's slots over a lattice particle's neighbours inside the support.
PPE_SLOT_MARGIN = 1.5


def ppe_slots(dim: int, dx: float, support: float) -> int:
    """Slots per row of the PPE operator: PPE_SLOT_MARGIN times the lattice neighbours inside the
    support (20 in 2D at h = 2.4 dx, 80 in 3D at 2.6 dx), room for a compression of 1.5×."""
    r = _lattice_distances(dim, dx, support)
    return int(math.ceil(PPE_SLOT_MARGIN * np.sum((r > 0) & (r < support))))


def expected_speed(spec: FluidSpec, gravity) -> float:
    """The scene's stated peak speed, or 2·sqrt(g H) with H the fluid's height (a dam-break bound)."""
    if spec.expected_speed is not None:
        return spec.expected_speed
    g = float(np.linalg.norm(gravity))
    heights = [b.hi[-1] - b.lo[-1] for b in spec.blocks]
    return 2.0 * math.sqrt(max(g, 1e-12) * max(heights))


def time_step_limits(spec: FluidSpec, gravity) -> dict[str, float]:
    """The stable time steps (s) a fluid allows: ``cfl`` = COURANT·dx/u on the expected speed, and
    ``viscous`` = VISCOUS·dx²/ν when the fluid is viscous."""
    limits = {"cfl": COURANT * spec.dx / expected_speed(spec, gravity)}
    if spec.viscosity > 0:
        limits["viscous"] = VISCOUS * spec.dx**2 / spec.viscosity
    return limits


def _check_positive(name, value):
    if not (value > 0):
        raise ValueError(f"{name} must be positive, got {value!r}")


def _check_fluid(scene: Scene) -> None:
    spec = scene.fluid
    _check_positive("fluid.dx", spec.dx)
    _check_positive("fluid.density", spec.density)
    if spec.viscosity < 0:
        raise ValueError(f"fluid.viscosity must be ≥ 0 (m²/s), got {spec.viscosity!r}")
    if not 0.0 <= spec.relaxation < 1.0:
        raise ValueError(f"fluid.relaxation (α of eq. 6) must be in [0, 1), got {spec.relaxation!r}")
    if not spec.blocks:
        raise ValueError("fluid.blocks is empty; give at least one FluidBlock")
    u = expected_speed(spec, scene.gravity)
    limits = time_step_limits(spec, scene.gravity)
    dt_cfl = limits["cfl"]
    if scene.dt > dt_cfl:
        raise ValueError(
            f"dt = {scene.dt:.3g} s exceeds the CFL limit {dt_cfl:.3g} s "
            f"({COURANT:g}·dx/u with u = {u:.3g} m/s) by {scene.dt / dt_cfl:.2f}×; use dt ≤ {dt_cfl:.3g}"
        )
    if "viscous" in limits:
        dt_visc = limits["viscous"]
        if scene.dt > dt_visc:
            raise ValueError(
                f"dt = {scene.dt:.3g} s exceeds the viscous limit {dt_visc:.3g} s ({VISCOUS:g}·dx²/ν) by "
                f"{scene.dt / dt_visc:.2f}×; use dt ≤ {dt_visc:.3g}"
            )


def _check_inside(points, domain, what):
    lo, hi = (np.asarray(c, float) for c in domain)
    outside = np.any((points < lo) | (points > hi), axis=1)
    if np.any(outside):
        k = int(np.argmax(outside))
        raise ValueError(
            f"{what}: point {points[k].tolist()} lies outside the domain {lo.tolist()}–{hi.tolist()}; "
            "enlarge Scene.domain or move the body"
        )


def _check_clearance(points, topo, dx: float):
    """Fluid overlapping a wall: a particle nearer than dx/4 to a segment or face (lattice
    particles sit dx/2 from a wall that bounds their block)."""
    dist, which = topo.distances(points)
    bad = dist < 0.25 * dx
    if np.any(bad):
        k = int(np.argmax(bad))
        raise ValueError(
            f"fluid overlaps a wall: particle at {points[k].tolist()} is {dist[k]:.3g} m from wall "
            f"{topo.element} {int(which[k])}; keep fluid blocks at least dx/2 inside the walls"
        )


def _nearest_member(frame, point) -> int:
    """The member whose axis (node a to node b, reference configuration) is nearest ``point``."""
    nodes = np.asarray(frame.nodes, float)
    a = nodes[[m.a for m in frame.members]]
    ab = nodes[[m.b for m in frame.members]] - a
    s = np.clip(np.einsum("md,md->m", point - a, ab) / np.einsum("md,md->m", ab, ab), 0.0, 1.0)
    return int(np.argmin(np.linalg.norm(a + s[:, None] * ab - point, axis=1)))


def _check_outside_members(scene: Scene, points, inside, block_of):
    """Fluid inside a frame member: refused unless the scene asks for it to be carved out
    (``FluidSpec.carve_members``), so that no water disappears unasked."""
    if np.any(inside):
        k = int(np.argmax(inside))
        b = scene.fluid.blocks[block_of[k]]
        raise ValueError(
            f"fluid.blocks[{block_of[k]}] = {tuple(b.lo)}–{tuple(b.hi)}: {int(inside.sum())} particles lie "
            f"inside the frame's members (the first at {points[k].tolist()} m, in frame.members"
            f"[{_nearest_member(scene.frame, points[k])}]); end the blocks at the members' surfaces, or "
            "set fluid.carve_members = true to drop the fluid inside them"
        )


#: Default kernel support over dx, by dimension (FluidSpec.h_over_dx).
H_OVER_DX = {2: 2.4, 3: 2.6}
#: Default neighbour-list skin over dx, by dimension (Numerics.neighbour_skin). A wider skin
#: rebuilds the list less often and costs more neighbours per step: in 2D 0.6 beats 0.3 (a dam
#: break at 50 across, T ≤ 3: 20.0 s against 23.3 s); in 3D the list grows with the cube of the
#: cutoff, and 0.6 cost 5 % more per step than 0.3.
NEIGHBOUR_SKIN = {2: 0.6, 3: 0.3}
#: Default wall-feature slots per particle, by dimension (Numerics.candidate_capacity).
CANDIDATE_SLOTS = {2: 4, 3: 8}


def candidate_capacity(scene: Scene) -> int:
    """The wall-feature slots per particle that ``scene`` asks for, or its dimension's default."""
    return scene.numerics.candidate_capacity or CANDIDATE_SLOTS[scene.dim]


#: Particles per aggregate and the most aggregates of the default two-level PPE preconditioner.
COARSE_SIZE, COARSE_MAX = 32, 512


def cg_coarse(scene: Scene, n: int) -> int:
    """Aggregates of the two-level preconditioner (``Numerics.cg_coarse``) for n particles."""
    if scene.numerics.cg_coarse is not None:
        if scene.numerics.cg_coarse < 0:
            raise ValueError(f"Numerics.cg_coarse = {scene.numerics.cg_coarse}: give the number "
                             "of aggregates (≥ 1), 0 for Jacobi alone, or None for the default")
        return min(scene.numerics.cg_coarse, n)
    return min(-(-n // COARSE_SIZE), COARSE_MAX)


def wall_rows(scene: Scene, x, topo, reach: float) -> int:
    """Rows for the mirrored pairs (``Numerics.wall_rows``): those asked for, else twice the
    particles within ``reach`` (m) of a wall at the start — flows spread along walls — and at
    least a quarter of all particles, at most all of them."""
    n = len(x)
    if scene.numerics.wall_rows is not None:
        if scene.numerics.wall_rows < 1:
            raise ValueError(f"Numerics.wall_rows = {scene.numerics.wall_rows}: give at least 1 "
                             "row, or None for the default")
        return min(scene.numerics.wall_rows, n)
    dist, _ = topo.distances(x)
    return min(n, max(2 * int(np.sum(dist < reach)), n // 4, 1))


def wall_links(scene: Scene, physics, state) -> int:
    """Rows for the mirrored pairs (``Numerics.wall_links``): those asked for, else twice the
    (particle, candidate feature) links of the initial state, at least one per near-wall row, at
    most a link for every candidate slot of every particle."""
    fluid, walls = physics.fluid, physics.walls
    most = fluid.n_particles * walls.candidate_capacity
    if scene.numerics.wall_links is not None:
        if scene.numerics.wall_links < 1:
            raise ValueError(f"Numerics.wall_links = {scene.numerics.wall_links}: give at least 1 "
                             "link, or None for the default")
        return min(scene.numerics.wall_links, most)
    n = fluid.n_particles
    cand, _ = neighbours.candidates(state.nbrs.idx, n, state.walls.anchor_features,
                                    walls.n_features, walls.candidate_capacity)
    links = int(jnp.sum((cand < walls.n_features) & state.fluid.mask[:, None]))
    return min(most, max(2 * links, fluid.wall_rows))


def _build_walls(scene: Scene, dtype, anchor_spacing, support):
    capacity, slip = candidate_capacity(scene), scene.walls.slip
    if scene.dim == 3 and scene.walls.thin:
        raise ValueError("WallSpec.thin: cutting fluid pairs across thin walls is 2D only; give "
                         "3D walls a thickness of at least the kernel's support")
    if scene.dim == 3:
        topo = MeshTopology(scene.walls, anchor_spacing, support)
        wphys, wstate = mesh_walls(topo, candidate_capacity=capacity, slip=slip, dtype=dtype)
    else:
        topo = Topology(scene.walls, anchor_spacing)
        wphys, wstate = polyline_walls(topo, candidate_capacity=capacity, slip=slip, dtype=dtype,
                                       thin=scene.walls.thin)
    _check_inside(topo.vertices, scene.domain, "walls")
    times, vel = motion.tables(topo.motions, scene.dim)
    wmodel = WallModel(motion_times=jnp.asarray(times), motion_velocity=jnp.asarray(vel))
    return topo, wphys, wmodel, wstate


def _initial_pressure(spec: FluidSpec, x, gravity):
    if not spec.hydrostatic_start:
        return np.zeros(len(x))
    g = float(np.linalg.norm(gravity))
    top = np.zeros(len(x))
    for b in spec.blocks:
        inside = np.all((x >= np.asarray(b.lo)) & (x <= np.asarray(b.hi)), axis=1)
        top = np.where(inside, b.hi[-1], top)
    return spec.density * g * np.maximum(top - x[:, -1], 0.0)


def build(scene: Scene):
    """Host-side construction of ``(physics, model, state)`` from a scene, with validation.

    Raises:
        ValueError: naming the offending field and the fix.
    """
    if scene.dim not in (2, 3):
        raise ValueError(f"Scene.dim must be 2 or 3, got {scene.dim!r}")
    if len(scene.gravity) != scene.dim:
        raise ValueError(f"Scene.gravity needs {scene.dim} components, got {scene.gravity!r}")
    _check_positive("Scene.dt", scene.dt)
    if scene.dtype not in ("float64", "float32"):
        raise ValueError(f"Scene.dtype must be 'float64' or 'float32', got {scene.dtype!r}")
    dtype = jnp.dtype(scene.dtype)
    if scene.fluid is None and scene.frame is None:
        raise ValueError("Scene has neither fluid nor frame; give at least one body")

    physics = Physics(dim=scene.dim, dtype=scene.dtype)
    model = Model(dt=jnp.asarray(scene.dt), gravity=jnp.asarray(scene.gravity, float))
    state = State(t=jnp.zeros((), dtype), step=jnp.zeros((), jnp.int32), errors=jnp.zeros((), jnp.int32))

    topo = surfaces = None
    if scene.fluid is not None:
        _check_fluid(scene)
        spec = scene.fluid
        support = (spec.h_over_dx or H_OVER_DX[scene.dim]) * spec.dx
        anchor_spacing = ANCHOR_SPACING[scene.dim] * spec.dx
        pieces = [lattice(b.lo, b.hi, spec.dx) for b in spec.blocks]
        x = np.concatenate(pieces)
        _check_inside(x, scene.domain, "fluid.blocks")
        walls_spec = scene.walls
        if scene.frame is not None:  # members are walls to the fluid
            from .coupling.build import coupled_walls, inside_members

            walls_spec, surfaces = coupled_walls(scene, support)
            inside = inside_members(surfaces, x)
            if not spec.carve_members:
                block_of = np.repeat(np.arange(len(pieces)), [len(p) for p in pieces])
                _check_outside_members(scene, x, inside, block_of)
            x = x[~inside]
        if walls_spec is not None:
            topo, wphys, wmodel, wstate = _build_walls(scene.replace(walls=walls_spec), dtype,
                                                       anchor_spacing, support)
            _check_clearance(x, topo, spec.dx)
            topo.check_closed_around(x, scene.gravity)
            physics = Physics(dim=scene.dim, dtype=scene.dtype, walls=wphys)
            model = Model(dt=model.dt, gravity=model.gravity, walls=wmodel)
            state = State(t=state.t, step=state.step, errors=state.errors, walls=wstate)
        lo, hi = (np.asarray(c, float) for c in scene.domain)
        cutoff = support + 0.5 * anchor_spacing
        skin_over_dx = scene.numerics.neighbour_skin
        if skin_over_dx is None:
            skin_over_dx = NEIGHBOUR_SKIN[scene.dim]
        elif skin_over_dx < 0:
            raise ValueError(f"Numerics.neighbour_skin = {skin_over_dx}: give a skin ≥ 0 (in units "
                             "of dx), or None for the default")
        skin = skin_over_dx * spec.dx
        # A particle has candidate features when an anchor is within the list's cutoff plus skin.
        reach = cutoff + skin + 0.5 * anchor_spacing
        fphys = FluidPhysics(
            n_particles=len(x),
            support=support,
            cutoff=cutoff,
            box=tuple(float(v) for v in hi - lo),
            origin=tuple(float(v) for v in lo),
            skin=skin,
            capacity_multiplier=scene.numerics.neighbour_capacity_multiplier,
            cg_maxiter=scene.numerics.cg_maxiter,
            cg_coarse=cg_coarse(scene, len(x)),
            ppe_slots=ppe_slots(scene.dim, spec.dx, support),
            viscous=spec.viscosity > 0,
            wall_rows=0 if topo is None else wall_rows(scene, x, topo, reach),
            wall_links=0,
        )
        n0, laplacian_full = full_support_sums(scene.dim, spec.dx, support)
        fmodel = FluidModel(
            density=jnp.asarray(spec.density),
            viscosity=jnp.asarray(spec.viscosity),
            relaxation=jnp.asarray(spec.relaxation),
            relaxation_step=jnp.asarray(time_step_limits(spec, scene.gravity)["cfl"]),
            volume=jnp.asarray(spec.dx**scene.dim),
            n0=jnp.asarray(n0),
            laplacian_full=jnp.asarray(laplacian_full),
            surface_threshold=jnp.asarray(spec.surface_threshold),
            cg_tol=jnp.asarray(scene.numerics.cg_tol),
            clearance=jnp.asarray(spec.wall_clearance * spec.dx),
        )
        n = len(x)
        fstate = FluidState(
            x=jnp.asarray(x, dtype),
            v=jnp.zeros((n, scene.dim), dtype),
            p=jnp.asarray(_initial_pressure(spec, x, scene.gravity), dtype),
            rho=jnp.full((n,), spec.density, dtype),
            mask=jnp.ones((n,), bool),
            surface=jnp.zeros((n,), bool),
            cg_iterations=jnp.zeros((), jnp.int32),
            cg_residual=jnp.zeros((), dtype),
        )
        physics = Physics(dim=scene.dim, dtype=scene.dtype, fluid=fphys, walls=physics.walls)
        model = Model(dt=model.dt, gravity=model.gravity, fluid=fmodel, walls=model.walls)
        nbrs = allocate_neighbours(physics, fstate, state.walls)
        state = State(
            t=state.t, step=state.step, errors=state.errors, walls=state.walls, fluid=fstate,
            nbrs=nbrs, energy=energy.initial(physics, model, fstate),
        )
        if topo is not None:
            fphys = dataclasses.replace(fphys, wall_links=wall_links(scene, physics, state))
            physics = Physics(dim=scene.dim, dtype=scene.dtype, fluid=fphys, walls=physics.walls)

    if scene.frame is not None:
        from .frame import build_frame

        frame_phys, frame_model, frame_state = build_frame(
            scene.frame, dim=scene.dim, dtype=scene.dtype, dt=scene.dt, gravity=scene.gravity
        )
        physics = Physics(dim=physics.dim, dtype=physics.dtype, fluid=physics.fluid,
                          walls=physics.walls, frame=frame_phys)
        model = Model(dt=model.dt, gravity=model.gravity, fluid=model.fluid, walls=model.walls,
                      frame=frame_model)
        state = State(t=state.t, step=state.step, errors=state.errors, walls=state.walls,
                      fluid=state.fluid, nbrs=state.nbrs, energy=state.energy, frame=frame_state)
    if surfaces is not None:
        from .coupling.build import build_coupling, with_initial_energy

        cphys, cmodel, cstate, walls = build_coupling(scene, surfaces, physics.frame, state.frame,
                                                      state.walls)
        physics = dataclasses.replace(physics, coupling=cphys)
        model = dataclasses.replace(model, coupling=cmodel)
        state = with_initial_energy(physics, model,
                                    dataclasses.replace(state, coupling=cstate, walls=walls))
    return physics, model, state


def allocate_neighbours(physics, fluid, walls, *, extra_capacity: int = 0):
    """A fresh neighbour list for the current positions (host side, not jittable)."""
    anchors = None if walls is None else anchor_positions(walls)
    pts = neighbours.list_positions(physics.fluid, fluid.x, anchors)
    return neighbours.allocate(physics.fluid, pts, extra_capacity=extra_capacity)
