"""IERP wall model in 3D (paper §2(2), eqs. (7)–(9), and its ref. [9]; DESIGN.md §4).

Same "mirrored neighbour" form as the 2D model (:mod:`jaxfsi.walls.ierp`): each feature k is an
involutive isometry M_k, and eq. (7)'s ghost sum at iᵏ is a sum over the mirrored neighbours M_k x_j
of i itself. The features of a mesh and their mirrors:

* face: reflection in its plane. A pair counts when both particles are in front of the face and the
  line from x_i to M x_j crosses the plane inside the face. The face runs on (is not clipped) past a
  concave edge, where eq. (8)'s inclusion–exclusion expects the whole mirror; it is clipped at
  convex, flat and open (rim) sides, so that a flat wall split into faces is counted once. The
  crossing point is symmetric in i and j, which keeps the PPE operator symmetric.
* edge of fluid dihedral angle θ: reflection through the edge line (a point mirror in the plane
  normal to the edge). Concave (θ < π): eq. (8) in that plane, weight (2π − 3θ)/θ. Convex (θ > π):
  the 2D convex-corner rule in the edge's normal plane (:mod:`jaxfsi.walls.ierp`): each adjacent
  face keeps a pair only when both its reflections land behind the other face, and the edge takes
  the pairs whose particles both lie in front of both faces, in no face's region and in the edge's
  wedge (nearest wall point on the edge), weighted by :func:`convex_corner_weight`. Along the edge
  the pair's midpoint must lie on the edge, except past an end that is a concave vertex (the edge
  runs on) or a convex one (each particle must, so that the vertex's cone is the vertex's alone).
* vertex: point reflection. Concave (a closed fan whose non-flat edges are all concave): weight
  from the inclusion–exclusion of solid angles, see :func:`concave_vertex_weight`. Convex (all
  non-flat edges convex): eq. (9), for pairs whose particles both lie in the vertex's cone (their
  nearest wall point is the vertex), which its mirror maps behind all adjacent faces. At a box's
  corner the faces', edges' and vertex's regions tile the fluid and the kernel sum is exact.
  Saddle (concave and convex edges, a column's foot on the floor): point reflection for pairs
  whose particles both lie in every convex edge's wedge, the region whose image (under the
  column) no face or concave edge reaches; concave edges clip each particle at a saddle end.
  An inner saddle (one concave edge between faces A and B, two convex edges: the ends of an L
  joint's inner corner) also changes the faces of the third plane C near it: they take every
  pair of particles each behind A or behind B (the octants beside the two members, whose images
  in C fill the joint), the faces along its first convex edge run on past that edge into C's
  open quadrant, and the convex edges' collinear chains keep each particle on their side of the
  saddle; there the regions tile the kernel and the sum is exact (:func:`_inner_saddle_sides`).
  A saddle of three concave and three convex edges (a block's corner between a column and two
  beams) has four fluid octants; its point mirror takes the pairs within one octant (both
  particles on one side of the plane normal to each concave edge), mapping it onto the solid
  octant opposite, and the sum is exact there too.
* ties: of two collinear edges, or two faces meeting on one line, the one lying along
  ``TIE_BREAK`` from their shared vertex or line owns a midpoint or crossing point on it.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

from ..sph.kernel import inner, safe_norm
from .types import KIND_CONCAVE, KIND_CONVEX, KIND_NONE, KIND_POLYGON, MeshFeatures, MeshPhysics, MeshState

#: Edges within this dihedral angle (rad) of π are flat: no edge term, faces split there.
FLAT_TOLERANCE = 1.0e-3

#: A fixed direction off every plane a frame's or a tank's edges lie in: which of two collinear
#: edges owns the midpoints on their shared vertex (unit length is not needed, only the sign).
TIE_BREAK = (0.8506508083520399, 0.3090169943749474, 0.4253254041760200)


def _unit(v):
    n, n_safe = safe_norm(v)
    return v / n_safe[..., None], n


def concave_edge_weight(theta):
    """Eq. (8) in the plane normal to an edge: the fluid (θ), the two face mirrors (θ each) and the
    edge's own mirror (weighted) cover the kernel's full angle 2π: w = (2π − 3θ)/θ."""
    return (2.0 * math.pi - 3.0 * theta) / theta


def convex_corner_weight(theta):
    """Kernel factor of a convex corner's point mirror (2D) or a convex edge's (3D), fluid angle θ
    (rad); 1 outside (4π/3, 3π/2). The corner's region, the fluid no adjacent polygon serves, spans
    g = 2π − 3β, β = 2π − θ the wall block's angle; between 240° and 270° that is narrower than the
    block it must fill, and the factor β/g matches the ghosts' volume to the block's, as eq. (8)
    does at a concave corner."""
    beta = 2.0 * math.pi - theta
    g = 2.0 * math.pi - 3.0 * beta
    return jnp.maximum(1.0, beta / jnp.where(g > 0.0, g, beta))


def reflect(v, n):
    """v reflected in the plane (line, in 2D) of unit normal n."""
    return v - 2.0 * jnp.sum(v * n, -1, keepdims=True) * n


def concave_vertex_weight(omega, n_edges, edge_weight_sum):
    """Kernel factor of a concave vertex's point mirror (the 3D generalisation of eq. (8)).

    Near a concave vertex the fluid fills a polyhedral cone of solid angle Ω (sr). Every mirror is an
    isometry that fixes the vertex, so each maps the fluid cone onto a cone of the same solid angle
    Ω: the n faces (one plane between each pair of consecutive non-flat edges, n the number of
    non-flat edges) give n Ω, the edges Σ_e w_e Ω, the vertex w_v Ω. Matching the ghost volume to
    the wall region, i.e. fluid plus ghosts filling the full solid angle 4π of the kernel,

        Ω (1 + n + Σ_e w_e + w_v) = 4π   ⇒   w_v = 4π/Ω − 1 − n − Σ_e w_e,

    with Ω = Σ_e θ_e − (n − 2) π (the area of the spherical polygon whose interior angles are the
    dihedral angles θ_e; flat edges add π and one side, and cancel). At a box corner (three 90°
    edges, w_e = 1, Ω = π/2) w_v = 8 − 1 − 3 − 3 = 1: the eight octants, each counted once; there the
    images tile the sphere and the kernel sum is exact. In 2D the same count gives eq. (8) itself.
    """
    return 4.0 * math.pi / omega - 1.0 - n_edges - edge_weight_sum


def face_normals(x, faces, face_edges):
    """Unit normals (F, 3) into the fluid of the faces (a quad's from its diagonals, so that it
    is the plane's for any planar quad)."""
    c = x[faces]
    is_quad = face_edges[:, 3] >= 0
    n_raw = jnp.where(is_quad[:, None], jnp.cross(c[:, 2] - c[:, 0], c[:, 3] - c[:, 1]),
                      jnp.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]))
    return _unit(n_raw)[0]


def features(physics: MeshPhysics, walls: MeshState) -> MeshFeatures:
    """The per-step feature table (faces, edges, vertices) from the current vertex positions."""
    x, vel, acc = walls.vertices, walls.velocity, walls.acceleration
    n_f, n_e, n_v = physics.n_faces, physics.n_edges, physics.n_vertices
    n_bounds = max(12, 2 * physics.max_valence)
    pi = math.pi

    # Faces: plane, centroid.
    c = x[walls.faces]
    is_quad = walls.face_edges[:, 3] >= 0
    normal = face_normals(x, walls.faces, walls.face_edges)
    centroid = jnp.where(is_quad[:, None], jnp.mean(c, axis=1), jnp.mean(c[:, :3], axis=1))

    # Edges: direction, the in-face direction u into each adjacent face, the dihedral angle.
    ea, eb = x[walls.edges[:, 0]], x[walls.edges[:, 1]]
    t, length = _unit(eb - ea)
    has = walls.edge_faces >= 0
    owner = jnp.clip(walls.edge_faces, 0, n_f - 1)
    w = centroid[owner] - ea[:, None, :]
    u, _ = _unit(w - jnp.sum(w * t[:, None, :], -1, keepdims=True) * t[:, None, :])
    two = has[:, 0] & has[:, 1]
    phi = jnp.arctan2(jnp.linalg.norm(jnp.cross(u[:, 0], u[:, 1]), axis=-1),
                      jnp.sum(u[:, 0] * u[:, 1], -1))
    rises = jnp.sum(u[:, 1] * normal[owner[:, 0]], -1) > 0.0  # face 1 rises into face 0's fluid
    theta = jnp.where(rises, phi, 2.0 * pi - phi)
    e_concave = two & (theta < pi - FLAT_TOLERANCE)
    e_convex = two & (theta > pi + FLAT_TOLERANCE)
    e_flat = two & ~e_concave & ~e_convex
    e_weight = jnp.where(e_concave, concave_edge_weight(jnp.where(e_concave, theta, 1.0)),
                         convex_corner_weight(theta))
    # A convex edge's region cuts (planes through the edge line): face k keeps x when its
    # reflection of x lies behind the other face, (x − a)·reflect(n_other, n_k) ≤ 0.
    n_adj = normal[owner]
    e_cut = jnp.stack([reflect(n_adj[:, 1], n_adj[:, 0]), reflect(n_adj[:, 0], n_adj[:, 1])], 1)

    # Vertices: classification by their edges, solid angle of a concave vertex.
    ve = walls.vertex_edges
    ve_ok = ve >= 0
    vk = jnp.clip(ve, 0, n_e - 1)
    closed = jnp.all(~ve_ok | two[vk], axis=1)
    nonflat = ve_ok & (e_concave | e_convex)[vk]
    n_nf = jnp.sum(nonflat, axis=1)
    fan = closed & (n_nf >= 3)
    v_concave = fan & jnp.all(~nonflat | e_concave[vk], axis=1)
    v_convex = fan & jnp.all(~nonflat | e_convex[vk], axis=1)
    # a saddle (concave and convex edges, a column's foot corner on the floor): its point mirror
    # serves the convex edges' wedges, which no face or concave edge maps into the wall below
    v_saddle = fan & ~v_concave & ~v_convex
    # three concave and three convex edges (a block corner joining a column and two beams): the
    # fluid is four octants, each of which the point mirror maps onto its opposite solid one
    v_three = (v_saddle & (jnp.sum(ve_ok & e_concave[vk], 1) == 3)
               & (jnp.sum(ve_ok & e_convex[vk], 1) == 3))
    omega = jnp.sum(jnp.where(nonflat, theta[vk], 0.0), axis=1) - (n_nf - 2) * pi
    w_sum = jnp.sum(jnp.where(nonflat, e_weight[vk], 0.0), axis=1)
    v_weight = jnp.where(v_concave, concave_vertex_weight(jnp.where(v_concave, omega, 1.0), n_nf,
                                                          w_sum), 1.0)

    # Face bounds: the crossing point must lie inside every clipped side. A side shared with a
    # coplanar face is tested in the edge's own coordinates, ≥ 0 on one face and < 0 on the other,
    # so that the two faces split the pairs exactly.
    fe = walls.face_edges
    fe_ok = fe >= 0
    fk = jnp.clip(fe, 0, n_e - 1)
    first = walls.edge_faces[fk, 0] == jnp.arange(n_f)[:, None]
    f_dir = jnp.where(first[..., None], u[fk, 0], jnp.where(e_flat[fk][..., None], -u[fk, 0], u[fk, 1]))
    f_cut = jnp.where(first[..., None], e_cut[fk, 0], e_cut[fk, 1])
    relaxed, run_on, v_at, wedge_a, wedge_b, chain_to = _inner_saddle_sides(
        walls, normal, owner, t, e_concave, e_convex, v_saddle, ve_ok, vk)
    # a side is closed where the face lies along TIE_BREAK from it: of two faces meeting on one
    # line (a flat joint, or a face run on past an inner saddle beside another's convex side)
    # exactly one takes a crossing point on it
    f_closed = f_dir @ jnp.asarray(TIE_BREAK, x.dtype) > 0.0
    f_sides = (ea[fk], f_dir, fe_ok & ~e_concave[fk] & ~run_on, f_closed, jnp.zeros_like(first))
    yes_f = jnp.ones_like(first)
    f_cuts = (jnp.where(relaxed[..., None], x[v_at], ea[fk]), jnp.where(relaxed[..., None], wedge_a, -f_cut),
              fe_ok & (e_convex[fk] | relaxed), yes_f, yes_f)
    f_alts = (x[v_at], wedge_b, relaxed, yes_f, yes_f)
    f_bounds = [jnp.concatenate(parts, axis=1) for parts in zip(f_sides, f_cuts, f_alts)]

    # Edge bounds: the midpoint within [a, b) at clipped ends (each particle at a convex vertex);
    # each particle in a convex edge's wedge (slots 2–3, also the guard's region) and its region.
    clip_lo = ~v_concave[walls.edges[:, 0]]
    clip_hi = ~v_concave[walls.edges[:, 1]]
    each_lo = (v_convex | v_saddle)[walls.edges[:, 0]]
    each_hi = (v_convex | v_saddle)[walls.edges[:, 1]]
    # A midpoint end is closed where the edge leaves it along TIE_BREAK, so that of two edges
    # continuing each other through a vertex exactly one takes a pair whose midpoint lies on it,
    # whichever way each runs; an end that clips each particle is closed, the vertex's cone
    # beyond it being open.
    runs_up = t @ jnp.asarray(TIE_BREAK, t.dtype) > 0.0
    yes, no = jnp.ones_like(two), jnp.zeros_like(two)
    # slot 8: a convex edge on a collinear chain to an inner saddle keeps each particle on its
    # side of the saddle, as the chain's last edge does at the saddle itself
    saddle_x = x[jnp.clip(chain_to, 0, n_v - 1)]
    towards = jnp.sign(jnp.sum((0.5 * (ea + eb) - saddle_x) * t, -1))[:, None] * t
    e_bounds = (
        jnp.stack([ea, eb, ea, ea, ea, ea, ea, ea, saddle_x], axis=1),
        jnp.stack([t, -t, -u[:, 0], -u[:, 1], n_adj[:, 0], n_adj[:, 1], e_cut[:, 0], e_cut[:, 1],
                   towards], axis=1),
        jnp.stack([clip_lo, clip_hi] + [e_convex] * 6 + [chain_to >= 0], axis=1),
        jnp.stack([each_lo | runs_up, each_hi | ~runs_up, no, no, no, no, no, no, no], axis=1),
        jnp.stack([each_lo, each_hi] + [two] * 6 + [yes], axis=1),
    )

    # Vertex bounds: each particle on the far side of every edge direction (a convex cone); at a
    # saddle, inside every convex edge's wedge (both of its in-face directions); at a saddle of
    # three concave and three convex edges, both particles on one side of the plane normal to
    # each concave edge (in one fluid octant: the pair's images then fill the opposite octant,
    # which no face or edge mirror of the octant reaches).
    other = jnp.where(walls.edges[vk, 0] == jnp.arange(n_v)[:, None], walls.edges[vk, 1],
                      walls.edges[vk, 0])
    e_out, _ = _unit(x[other] - x[:, None, :])
    wedge = ve_ok & (v_saddle & ~v_three)[:, None] & e_convex[vk]
    octant = ve_ok & v_three[:, None] & e_concave[vk]
    no_v = jnp.zeros((n_v, ve.shape[1]), bool)
    v_bounds = (
        jnp.concatenate([jnp.broadcast_to(x[:, None, :], e_out.shape)] * 2, axis=1),
        jnp.concatenate([jnp.where((v_saddle & ~v_three)[:, None, None], -u[vk, 0], -e_out), -u[vk, 1]],
                        axis=1),
        jnp.concatenate([(ve_ok & v_convex[:, None]) | wedge | octant, wedge], axis=1),
        jnp.concatenate([octant, no_v], axis=1), jnp.concatenate([~octant, ~no_v], axis=1),
    )

    def pad(arrays):
        def one(a):
            widths = [(0, 0)] * a.ndim
            widths[1] = (0, n_bounds - a.shape[1])
            return jnp.pad(a, widths)

        return [one(a) for a in arrays]

    bounds = [jnp.concatenate(parts) for parts in zip(pad(f_bounds), pad(e_bounds), pad(v_bounds))]

    def corner_kind(concave, convex):
        return jnp.where(concave, KIND_CONCAVE, jnp.where(convex, KIND_CONVEX, KIND_NONE))

    def four(p):
        return jnp.broadcast_to(p[:, None, :], (p.shape[0], 4, p.shape[-1]))

    def edge_four(field):
        a, b = field[walls.edges[:, 0]], field[walls.edges[:, 1]]
        return jnp.stack([a, b, b, b], axis=1)

    zeros = jnp.zeros((n_v, 3), x.dtype)
    return MeshFeatures(
        kind=jnp.concatenate([jnp.full((n_f,), KIND_POLYGON), corner_kind(e_concave, e_convex),
                              corner_kind(v_concave, v_convex | v_saddle)]).astype(jnp.int32),
        is_edge=jnp.concatenate([jnp.zeros(n_f, bool), jnp.ones(n_e, bool), jnp.zeros(n_v, bool)]),
        origin=jnp.concatenate([c[:, 0], ea, x]),
        normal=jnp.concatenate([normal, t, zeros]),
        length=jnp.concatenate([jnp.zeros(n_f, x.dtype), length, jnp.zeros(n_v, x.dtype)]),
        weight=jnp.concatenate([jnp.ones(n_f, x.dtype), e_weight, v_weight]),
        corners=jnp.concatenate([c, edge_four(x), four(x)]),
        is_quad=jnp.concatenate([is_quad, jnp.zeros(n_e + n_v, bool)]),
        vel=jnp.concatenate([vel[walls.faces], edge_four(vel), four(vel)]),
        acc=jnp.concatenate([acc[walls.faces], edge_four(acc), four(acc)]),
        bound_point=bounds[0],
        bound_dir=bounds[1],
        bound_on=bounds[2],
        bound_closed=bounds[3],
        bound_each=bounds[4],
        side_on=jnp.concatenate([fe_ok, jnp.zeros((n_e + n_v, 4), bool)]),
    )


#: Collinear convex edges followed from an inner saddle (a member's side split by its rings): the
#: faces along them within this many edges take the saddle's region rule.
CHAIN_EDGES = 4


def _inner_saddle_sides(walls: MeshState, normal, owner, t, e_concave, e_convex, v_saddle, ve_ok, vk):
    """Face sides beside an inner saddle: a vertex with one concave edge (faces A, B: an L's inner
    corner) and two convex ones (the members' side edges, each between a face in a third plane C
    and A or B). Near it the fluid octant W in front of A, B and C (the convex edges' common
    wedge) is served by the edges' and the vertex's mirrors alone; the plane C must serve every
    other particle in front of it: the faces of C take a pair when each particle lies behind A or
    behind B (not in W), whatever the crossing point, and the quadrant of C's plane past both
    convex edges (open to W) is taken by the faces along the first convex edge (their side there
    runs on). No region made of half-spaces alone does this: the pairs between the octants beside
    the two members (behind A, in front of B; in front of A, behind B) cross C anywhere.

    Returns, per face side (F, 4): whether its cut is the saddle's "behind A or behind B" (a
    convex side along the collinear chain of a convex edge from an inner saddle, or the side
    starting at an inner saddle's corner, for faces of C), whether the side runs on, the saddle's
    vertex, and the in-between directions −n_A, −n_B (slots 4–7 and their alternatives 8–11)."""
    n_e = t.shape[0]
    n_v = walls.vertex_edges.shape[0]
    edges = walls.edges
    is_inner = v_saddle & (jnp.sum(ve_ok & e_concave[vk], 1) == 1) & (jnp.sum(ve_ok & e_convex[vk], 1) == 2)
    concave_at = jnp.take_along_axis(vk, jnp.argmax(ve_ok & e_concave[vk], 1)[:, None], 1)[:, 0]
    first_convex = jnp.take_along_axis(vk, jnp.argmax(ve_ok & e_convex[vk], 1)[:, None], 1)[:, 0]
    n_a, n_b = normal[owner[concave_at, 0]], normal[owner[concave_at, 1]]

    def follow(end):
        """The inner saddle (or −1) reached from each convex edge's ``end`` along collinear
        convex edges, and whether the chain arrives on that saddle's first convex edge."""
        cur, v = jnp.arange(n_e), edges[:, end]
        alive, found, arrived = e_convex, jnp.full(n_e, -1), jnp.zeros(n_e, bool)
        for _ in range(CHAIN_EDGES):
            hit = alive & is_inner[v]
            found = jnp.where(hit, v, found)
            arrived = jnp.where(hit, cur == first_convex[v], arrived)
            cand = vk[v]
            nxt_ok = (ve_ok[v] & e_convex[cand] & (cand != cur[:, None])
                      & (jnp.abs(jnp.sum(t[cand] * t[cur][:, None], -1)) > 1.0 - 1e-9))
            nxt = jnp.take_along_axis(cand, jnp.argmax(nxt_ok, 1)[:, None], 1)[:, 0]
            alive = alive & ~hit & jnp.any(nxt_ok, 1)
            far = jnp.where(edges[nxt, 0] == v, edges[nxt, 1], edges[nxt, 0])
            cur, v = jnp.where(alive, nxt, cur), jnp.where(alive, far, v)
        return found, arrived

    found_0, arrived_0 = follow(0)
    found_1, arrived_1 = follow(1)
    saddle = jnp.where(found_0 >= 0, found_0, found_1)
    runs = jnp.where(found_0 >= 0, arrived_0, arrived_1)

    fe = walls.face_edges
    fk = jnp.clip(fe, 0, n_e - 1)
    corner = walls.faces
    on_chain = (fe >= 0) & e_convex[fk] & (saddle[fk] >= 0)
    at_corner = (fe >= 0) & is_inner[corner]
    v_at = jnp.where(on_chain, saddle[fk], jnp.where(at_corner, corner, 0))
    v_at = jnp.clip(v_at, 0, n_v - 1)
    # faces of the plane C: normal across both of the concave edge's faces'
    in_c = ((jnp.abs(jnp.sum(normal[:, None] * n_a[v_at], -1)) < 0.5)
            & (jnp.abs(jnp.sum(normal[:, None] * n_b[v_at], -1)) < 0.5))
    relaxed = (on_chain | at_corner) & in_c
    run_on = on_chain & in_c & runs[fk]
    return relaxed, run_on, v_at, -n_a[v_at], -n_b[v_at], saddle


def passes(value, closed):
    """A half-space test's result: value ≥ 0 where closed, > 0 where open."""
    return jnp.where(closed, value >= 0.0, value > 0.0)


def _face_weights(feat: MeshFeatures, y):
    """Barycentric weights (4,) of a point y in a face's plane over its corners, clamped into the
    face (a quad is split along its diagonal 0–2); linear, so rigid motions interpolate exactly."""
    c, n = feat.corners, feat.normal
    second = feat.is_quad & (inner(jnp.cross(c[2] - c[0], y - c[0]), n) > 0.0)
    p, q, r = c[0], jnp.where(second, c[2], c[1]), jnp.where(second, c[3], c[2])
    area = inner(jnp.cross(q - p, r - p), n)
    area = jnp.where(jnp.abs(area) > 0.0, area, 1.0)
    wp = jnp.maximum(inner(jnp.cross(q - y, r - y), n) / area, 0.0)
    wq = jnp.maximum(inner(jnp.cross(r - y, p - y), n) / area, 0.0)
    wr = jnp.maximum(inner(jnp.cross(p - y, q - y), n) / area, 0.0)
    total = wp + wq + wr
    total = jnp.where(total > 0.0, total, 1.0)
    wp, wq, wr = wp / total, wq / total, wr / total
    zero = jnp.zeros_like(wp)
    return jnp.where(second, jnp.stack([wp, zero, wq, wr]), jnp.stack([wp, wq, wr, zero]))


def _edge_weights(feat: MeshFeatures, y):
    """Linear weights (4,) along an edge at the point of the edge nearest to y."""
    f = jnp.clip(inner(y - feat.origin, feat.normal) / jnp.where(feat.length > 0, feat.length, 1.0),
                 0.0, 1.0)
    zero = jnp.zeros_like(f)
    return jnp.stack([1.0 - f, f, zero, zero])


def _combine(weights, rows):
    """Σ_c weights[c] rows[c]: a corner field (4, 3) at a point, as products and a sum rather than
    ``@``, which under ``vmap`` over the links becomes an unfused ``dot_general`` (see ``inner``)."""
    return jnp.sum(weights[:, None] * rows, axis=0)


def _corner_weights(feat: MeshFeatures, y):
    """Interpolation weights over the corners at the point of the feature nearest to y."""
    vertex = jnp.array([1.0, 0.0, 0.0, 0.0], y.dtype)
    on_face = y - inner(y - feat.origin, feat.normal) * feat.normal
    return jnp.where(feat.kind == KIND_POLYGON, _face_weights(feat, on_face),
                     jnp.where(feat.is_edge, _edge_weights(feat, y), vertex))


def plane_pair(origin, normal, x_i, x_j):
    """Distances d_i, d_j (m) of a pair in front of a wall plane, whether both are in front, and
    d_i + d_j safe to divide by (the crossing point of x_i → M x_j divides the pair d_j : d_i)."""
    d_i = inner(x_i - origin, normal)
    d_j = inner(x_j - origin, normal)
    in_front = (d_i > 0.0) & (d_j > 0.0)
    return d_i, d_j, in_front, jnp.where(in_front, d_i + d_j, 1.0)


def image(feat: MeshFeatures, x_j):
    """M x_j (m), the image of x_j under one feature's mirror: reflection in a face's plane,
    through an edge's line, or through a vertex (a single row of :class:`MeshFeatures`)."""
    d_j = inner(x_j - feat.origin, feat.normal)
    along = feat.origin + d_j * feat.normal
    return jnp.where(feat.kind == KIND_POLYGON, x_j - 2.0 * d_j * feat.normal,
                     jnp.where(feat.is_edge, 2.0 * along - x_j, 2.0 * feat.origin - x_j))


def image_distance_sq(feat: MeshFeatures, x_i, x_j):
    """|x_i − M x_j|² (m²) without forming the image, from a = x_i − o (once per link) and
    Δ = x_j − x_i, the small quantities: a face (unit normal n) gives |Δ|² + 4 d_i d_j with
    d = (· − o)·n; an edge (unit direction t) |2 a⊥ + Δ − 2 (Δ·t) t|², a⊥ the part of a normal
    to t; a vertex |2a + Δ|². Written out component by component, it fuses into the test that
    reads it, where the image itself was kept in memory for every neighbour slot of every link."""
    a = x_i - feat.origin
    delta = x_j - x_i
    n = feat.normal
    d_i = inner(a, n)
    face = inner(delta, delta) + 4.0 * d_i * (d_i + inner(delta, n))
    twice_a = 2.0 * jnp.where(feat.is_edge, a - d_i * n, a)  # d_i is a·t for an edge
    along = jnp.where(feat.is_edge, 2.0 * inner(delta, n), 0.0)
    rest = sum((twice_a[..., c] + delta[..., c] - along * n[c]) ** 2 for c in range(a.shape[-1]))
    return jnp.where(feat.kind == KIND_POLYGON, face, rest)


def _in_region(feat: MeshFeatures, d_i, x_i, x_j):
    """Whether the pair (x_i, x_j) passes every bound of one feature's region, d_i (m) the
    distance of x_i in front of the feature's plane.

    A bound (point p, direction u) tests where ``bound_each`` that each particle lies in its
    half-space; else, at a vertex, that both lie on one side of it; else that the pair's crossing
    point with a face's plane (the line x_i → M x_j divides the pair d_j : d_i) or its midpoint,
    for an edge, lies in the half-space. Each test is the sign of an affine function of
    Δ = x_j − x_i, value = Δ·g + h, whose coefficients depend on i alone, so that a link computes
    them once for all its neighbours. With rel_i = (x_i − p)·u, rel_j = rel_i + Δ·u and
    d_j = d_i + Δ·n:

    * x_j in the half-space, or on i's side of it: rel_j (g = u, h = rel_i);
    * the crossing point, d_j rel_i + d_i rel_j (its numerator: d_i + d_j > 0 wherever the weight
      is not zero) = Δ·(rel_i n + d_i u) + 2 d_i rel_i;
    * the midpoint, rel_i + rel_j (twice it) = Δ·u + 2 rel_i.

    Two coplanar faces split along a shared side test it with opposite directions from the same
    point, so their values are exact negatives and a crossing point on the side goes to exactly
    one of them. A face's slots 8–11 are alternatives of its slots 4–7: each particle passes
    either (the region beside an inner saddle, see :func:`_inner_saddle_sides`)."""
    face = feat.kind == KIND_POLYGON
    vertex = ~face & ~feat.is_edge
    each, closed, on = feat.bound_each, feat.bound_closed, feat.bound_on
    rel_i = inner(x_i - feat.bound_point, feat.bound_dir)
    crossing = face & ~each
    g = jnp.where(crossing[:, None], rel_i[:, None] * feat.normal + d_i * feat.bound_dir, feat.bound_dir)
    h = jnp.where(each | vertex, rel_i, 2.0 * jnp.where(crossing, d_i * rel_i, rel_i))
    # i's own tests, once per link: a half-space bound i fails (with its alternative) fails the
    # whole link; a vertex's one-side test passes where j passes as i does
    i_passes = passes(rel_i, closed)
    alt_on = face & each[4:8] & on[8:12]  # slots 4–7 whose alternative is in use
    i_each = i_passes.at[4:8].set(i_passes[4:8] | (alt_on & i_passes[8:12]))
    slot = jnp.arange(rel_i.shape[0])
    skip = ~on | (face & (slot >= 8) & (slot < 12))
    link_ok = jnp.all(skip | ~each | i_each)
    flip = vertex & ~each & ~i_passes

    j_passes = passes(inner(x_j - x_i, g) + h, closed) ^ flip
    grouped = j_passes[4:8] | (alt_on & j_passes[8:12])
    return (link_ok & jnp.all(skip[:4] | j_passes[:4]) & jnp.all(skip[4:8] | grouped)
            & jnp.all(skip[8:] | j_passes[8:]))


def mirror(feat: MeshFeatures, x_i, x_j):
    """Mirror of neighbour j for one feature (a single row of :class:`MeshFeatures`); the same
    returns as :func:`jaxfsi.walls.ierp.mirror`."""
    face = feat.kind == KIND_POLYGON
    corner = (feat.kind == KIND_CONCAVE) | (feat.kind == KIND_CONVEX)

    d_i, d_j, in_front, _ = plane_pair(feat.origin, feat.normal, x_i, x_j)
    inside = _in_region(feat, d_i, x_i, x_j)

    weight = jnp.where(face, jnp.where(in_front & inside, 1.0, 0.0),
                       jnp.where(corner & inside, feat.weight, 0.0))
    x_m = image(feat, x_j)
    # The wall's motion is taken at i's nearest point of the feature, once per (i, k) rather than
    # per pair: exact for rigid motions, first order in the kernel radius for deforming walls.
    cw = _corner_weights(feat, x_i)
    v_wall = _combine(cw, feat.vel)
    a_wall = _combine(cw, feat.acc)
    reflect_normal = jnp.where(face, feat.normal, 0.0)
    return weight, x_m, v_wall, a_wall, reflect_normal


def clearance(feat: MeshFeatures, x_i):
    """Distance from the wall of one feature to x_i, for the impermeability guard (as
    :func:`jaxfsi.walls.ierp.clearance`): faces where x_i projects inside the face (signed distance
    along the normal); convex edges and vertices inside their wedge or cone (distance to the edge
    line or the vertex). Concave edges and vertices are covered by their faces."""
    face = feat.kind == KIND_POLYGON
    d = inner(x_i - feat.origin, feat.normal)
    side = jnp.sum((x_i - feat.bound_point[:4]) * feat.bound_dir[:4], -1)
    projects_inside = face & jnp.all(~feat.side_on | (side >= 0.0))

    rel = jnp.sum((x_i - feat.bound_point) * feat.bound_dir, -1)
    # The guard's region of a convex edge is its wedge alone (slots 2–3, not its ends or the
    # region no face serves); of a convex vertex, its cone (every slot).
    slot = jnp.arange(rel.shape[0])
    guard = ~feat.is_edge | ((slot >= 2) & (slot < 4))
    # a vertex with a pair bound (a saddle of three concave and three convex edges) has no region
    # of its own: its convex edges are nearer everywhere
    in_region = (jnp.all(~(feat.bound_on & feat.bound_each & guard) | (rel > 0.0))
                 & jnp.all(~(feat.bound_on & guard) | feat.bound_each))
    s = inner(x_i - feat.origin, feat.normal)
    on_edge = ~feat.is_edge | ((s >= 0.0) & (s <= feat.length))
    foot = jnp.where(feat.is_edge, feat.origin + s * feat.normal, feat.origin)
    r_vec = x_i - foot
    r, r_safe = safe_norm(r_vec)
    convex = (feat.kind == KIND_CONVEX) & in_region & on_edge

    distance = jnp.where(face, d, r)
    normal = jnp.where(face, feat.normal, r_vec / r_safe)
    v_wall = _combine(_corner_weights(feat, x_i), feat.vel)
    return distance, normal, v_wall, projects_inside | convex


def nearest_point(feat: MeshFeatures, x_i):
    """The point of the feature nearest to x_i (clamped into a face): where eq. (25)'s force acts."""
    return _combine(_corner_weights(feat, x_i), feat.corners)


def anchor_positions(walls: MeshState):
    """Current anchor points on the walls (m)."""
    return jnp.einsum("ak,akd->ad", walls.anchor_weights, walls.vertices[walls.anchor_vertices])
