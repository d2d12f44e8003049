"""What a user describes of a frame: nodes, members, sections, materials, supports and loads.

Host-side, immutable plain data (frozen dataclasses), SI units. :func:`jaxfsi.frame.build_frame`
validates it and turns it into the solver's static physics, traced model and initial state.

Degrees of freedom per node: in 2D ``(ux, uy, θz)``; in 3D ``(ux, uy, uz, θx, θy, θz)``.
A member's local axes: x along the member from ``a`` to ``b``; y from the member's ``orientation``
vector (3D; made perpendicular to x), z = x × y. In 2D y is x turned +90° in the plane; in 3D the
default y is ẑ × x (the same in the x–y plane), or global x for members along z.
"""

from __future__ import annotations

import dataclasses
from typing import Literal


@dataclasses.dataclass(frozen=True)
class Fracture:
    """Explicit fracture (paper §3(3)): an element end breaks when (21) reaches 1 on its strains.

    Critical strains: ``axial`` ε_zz^c, ``curvature`` χ^c (1/m; both bending axes in 3D) and
    ``shear`` ε_xz^c = ε_yz^c; each None takes the "breaks at yield" value of the member's section
    (σy/E, M_p/(EI), σy/(√3 G)): the strain of full plasticity in that mode alone, as the paper's
    brittle timber. ``smoothing`` τ_f (s) of the release force (23): 0.01 in the paper's table."""

    axial: float | None = None
    curvature: float | None = None
    shear: float | None = None
    smoothing: float = 0.01


@dataclasses.dataclass(frozen=True)
class Material:
    """Isotropic elastic–perfectly plastic material: Young's modulus ``E`` (Pa), Poisson's ratio
    ``nu``, yield stress ``sigma_y`` (Pa), density ``rho`` (kg/m³); ``fracture`` (:class:`Fracture`)
    makes its members breakable (None: they never break, and no fracture code is traced)."""

    E: float
    nu: float
    sigma_y: float
    rho: float
    fracture: Fracture | None = None


@dataclasses.dataclass(frozen=True)
class Rectangle:
    """Solid rectangle: depth ``d`` along local y (in 2D: in the plane), width ``b`` along local z
    (in 2D: the out-of-plane depth), both in m. Shear factor κ = 5/6."""

    b: float
    d: float


@dataclasses.dataclass(frozen=True)
class Circle:
    """Solid circle of ``diameter`` (m). Shear factor κ = 0.9 (Cowper's value is 0.886 at ν = 0.3)."""

    diameter: float


@dataclasses.dataclass(frozen=True)
class GeneralSection:
    """A section given by its constants: area ``A`` (m²), second moments ``Iy``, ``Iz`` (m⁴, about
    local y and z), torsion constant ``J`` (m⁴), shear factor ``kappa``, and plastic moduli ``Zy``,
    ``Zz`` (m³) and ``Zt`` (m³, full-plastic torque over the shear yield stress σy/√3)."""

    A: float
    Iy: float
    Iz: float
    J: float
    kappa: float
    Zy: float
    Zz: float
    Zt: float


Section = Rectangle | Circle | GeneralSection


@dataclasses.dataclass(frozen=True)
class Member:
    """A straight member from node ``a`` to node ``b`` (indices into ``FrameSpec.nodes``), made of
    ``section`` and ``material`` (indices into their tuples). ``orientation`` (3D only) is any
    vector not parallel to the member that fixes its local y axis; ``None`` picks ẑ × x (global
    x for members along z)."""

    a: int
    b: int
    section: int = 0
    material: int = 0
    orientation: tuple[float, float, float] | None = None


@dataclasses.dataclass(frozen=True)
class Support:
    """Restrained degrees of freedom of ``node``: ``dofs[k]`` True holds DOF k at zero displacement
    (see the module docstring for the order). Use :func:`fixed`, :func:`pinned`, :func:`roller`."""

    node: int
    dofs: tuple[bool, ...]


def fixed(node: int, *, dim: int) -> Support:
    """All DOFs of ``node`` held."""
    return Support(node, (True,) * (3 if dim == 2 else 6))


def pinned(node: int, *, dim: int) -> Support:
    """Translations held, rotations free."""
    return Support(node, (True, True, False) if dim == 2 else (True,) * 3 + (False,) * 3)


def roller(node: int, *, dim: int, axis: int = 1) -> Support:
    """Only the translation along ``axis`` (0 = x, 1 = y, 2 = z) held."""
    n = 3 if dim == 2 else 6
    return Support(node, tuple(k == axis for k in range(n)))


@dataclasses.dataclass(frozen=True)
class NodalLoad:
    """A force/moment vector ``values`` (N and N·m, one entry per DOF) at ``node``.

    Dynamic analyses apply ``values × h(t)`` with ``history = (times, factors)`` a piecewise-linear
    h (s, dimensionless; held beyond the knots) or h = 1 when ``history`` is None. Static analyses
    apply ``values × λ`` (λ the load factor) when ``scaled``, else ``values`` at every λ (a dead
    load, like gravity, which is never scaled).
    """

    node: int
    values: tuple[float, ...]
    history: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    scaled: bool = True


@dataclasses.dataclass(frozen=True)
class DisplacementControl:
    """Static analysis driven by the displacement of one DOF (pushover): the load factor λ of the
    scaled loads is the unknown. The DOF's displacement (m, or rad for a 2D rotation) at
    pseudo-time t is t itself, or the piecewise-linear ``history = (times, displacements)``
    (for reversals: load, then unload)."""

    node: int
    dof: int
    history: tuple[tuple[float, ...], tuple[float, ...]] | None = None


@dataclasses.dataclass(frozen=True)
class HalfPlane:
    """A rigid wall the members may touch (a floor, an obstacle): the half-space behind the plane
    through ``point`` (m) with unit outward ``normal`` (pointing into the open side), each of length
    ``dim``. Fixed in space; it has infinite mass in the contact model."""

    point: tuple[float, ...]
    normal: tuple[float, ...]


@dataclasses.dataclass(frozen=True)
class Contact:
    """Particle-based contact of the members (paper §3(2), eqs. (15)–(20)).

    Contact particles of diameter ``particle_diameter`` (m; 0.02 in the paper's tsunami case) are
    laid on every member's surface (sections must be a :class:`Rectangle` or a :class:`Circle`);
    each particle's outermost point lies on the real surface, so a member touches a wall when its
    surface does. Against ``walls`` (half-planes) the impulse-based normal force (15) acts with
    restitution ``restitution`` (e), Coulomb friction (17)(18) with coefficient ``friction`` (μ),
    and a stabilising force pushes penetrated particles out at a speed of at most
    penetration / (``stabilisation_steps`` Δt). With ``members`` the members also touch each other
    (elements that share a node never do); ``pair_capacity`` candidate element pairs are kept per
    step (default 4 per element, rounded up to a multiple of 8); more set ``ErrorBit.CONTACT_OVERFLOW``.
    """

    walls: tuple[HalfPlane, ...] = ()
    restitution: float = 0.15
    friction: float = 0.0
    particle_diameter: float = 0.02
    stabilisation_steps: float = 10.0
    members: bool = False
    pair_capacity: int | None = None


@dataclasses.dataclass(frozen=True)
class FrameSpec:
    """A frame of Timoshenko members solved by ASI-Gauss (paper §3(1); Lynn & Isobe 2007).

    Attributes:
        nodes: node coordinates (m), each of length ``dim``.
        members: the members; each is split into ``elements_per_member`` linear elements.
        sections, materials: referenced by index from the members.
        supports: restrained DOFs; nodes without one are free.
        loads: nodal loads (see :class:`NodalLoad`).
        analysis: "dynamic" (Newmark-β, eqs. (12)–(14)) or "static" (pseudo-time = load factor,
            or the control displacement under ``control``).
        control: displacement control of a static analysis, or None for load control.
        elements_per_member: even number of linear elements per member (ASI-Gauss pairs them).
        integration: "asi_gauss" (stress points at each element pair's Gauss points) or
            "conventional" (one-point integration at element centres).
        plasticity: form plastic hinges (ASI-Gauss shift) when the yield function reaches 1.
        geometric_nonlinearity: corotational large displacements and rotations; False is the
            small-displacement linear theory.
        newmark_gamma, newmark_beta: Newmark parameters (the paper's 5/6 and 4/9 by default).
        rayleigh_mass, rayleigh_stiffness: Rayleigh damping C = a M + b K (1/s and s), with K the
            tangent stiffness at the start of each step.
        initial_velocity: per-node initial velocities (one entry per DOF), or None for rest.
        newton_max_iter: cap on equilibrium iterations per step (static, sets the loop bound).
        newton_tol: relative residual tolerance of the equilibrium iterations.
        newton_fixed_iterations: always run ``newton_max_iter`` iterations (a fixed count).
            Gradients do not need it: the step is differentiated by the implicit function
            theorem at the converged state either way (``docs/gradients.md``).
        linear_solver: how each equilibrium iteration solves its linear system: "dense" (LU of
            the assembled tangent), "matrix_free" (block-Jacobi preconditioned CG in 2D, BiCGStab
            in 3D, on element blocks; memory linear in the elements) or "auto": matrix-free when
            the frame has more than ``matrix_free_above`` elements (spare slots included).
        matrix_free_above: the size (elements) above which "auto" goes matrix-free. Measured on
            3D grid frames in dynamics (benchmarks/frame_throughput.py, 2 cores): the matrix-free
            step is 2× faster at 16 elements, 8× at 84 and 10× at 320; below 100 elements the
            dense LU costs milliseconds and has no iteration cap (the robust choice for static
            analyses at collapse). A dense 3D tangent of 1000 elements takes 0.3 GB.
        krylov_tol: relative residual tolerance of the matrix-free solve (max norm, after
            diagonal scaling); krylov_max_iter: its cap per solve. A solve that misses the
            tolerance sets ``ErrorBit.CG_NOT_CONVERGED``.
        spare_nodes, spare_elements: padded slots reserved for fracture (which creates nodes); a
            frame with a breakable material and ``spare_nodes`` = 0 gets one spare node per element
            end that can separate (at a support or where two element ends meet).
        contact: the members' contact model (:class:`Contact`), or None: no contact is traced.
    """

    nodes: tuple[tuple[float, ...], ...]
    members: tuple[Member, ...]
    sections: tuple[Section, ...]
    materials: tuple[Material, ...]
    supports: tuple[Support, ...] = ()
    loads: tuple[NodalLoad, ...] = ()
    analysis: Literal["dynamic", "static"] = "dynamic"
    control: DisplacementControl | None = None
    elements_per_member: int = 2
    integration: Literal["asi_gauss", "conventional"] = "asi_gauss"
    plasticity: bool = True
    geometric_nonlinearity: bool = True
    newmark_gamma: float = 5.0 / 6.0
    newmark_beta: float = 4.0 / 9.0
    rayleigh_mass: float = 0.0
    rayleigh_stiffness: float = 0.0
    initial_velocity: tuple[tuple[float, ...], ...] | None = None
    newton_max_iter: int = 25
    newton_tol: float = 1.0e-9
    newton_fixed_iterations: bool = False
    linear_solver: Literal["auto", "dense", "matrix_free"] = "auto"
    matrix_free_above: int = 100
    krylov_tol: float = 1.0e-10
    krylov_max_iter: int = 2000
    spare_nodes: int = 0
    spare_elements: int = 0
    contact: Contact | None = None
