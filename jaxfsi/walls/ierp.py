"""IERP wall model in 2D (paper §2(2), eqs. (7)–(11); DESIGN.md §4), and the entry points that
hand 3D meshes to :mod:`jaxfsi.walls.ierp3d` (chosen by the pytree type, a static property).

Written in the "mirrored neighbour" form: polygon k reflects fluid particle j to
``M_k x_j``; because a reflection is an isometry, ``W(M_k x_i − x_j) = W(x_i − M_k x_j)`` and
``R_k ∇W_{iᵏ j} = ∇_i W(x_i − M_k x_j)``, so eq. (7)'s ghost sum at iᵏ equals a sum over mirrored
neighbours of i itself. Each (i, j, k) triple carries a weight:

* segment k: 1 if both particles are in front of it and the line from x_i to M_k x_j crosses the
  wall inside the segment. The segment is open-ended (not clipped) under a concave corner, where
  eq. (8)'s inclusion–exclusion expects the whole mirror; clipped at convex corners, flat joints and
  open ends, so that a flat wall split into segments is counted exactly once. At a flat joint the
  two segments share the pairs that cross near it, by a smooth partition of unity in the crossing
  point (:func:`joint_share`), so that a lattice whose pairs cross at the joint itself does not
  hand them wholly to one side as it settles by a round-off. The crossing point is
  symmetric in i and j, which keeps the PPE operator symmetric. At a concave end both particles
  must also be in front of the neighbouring polygon: the whole mirror eq. (8) expects is that of
  the corner's fluid wedge, and fluid behind the neighbour (beyond a member thinner than the
  support, above a step lower than it) belongs to other features.
* concave corner (θ < π): the point mirror through the vertex, weighted (2π − 3θ)/θ (eq. 8), for
  pairs whose particles both lie in front of both polygons (the corner's wedge).
* convex corner (θ > π): the wall block B behind both polygons must be mirrored once. A segment's
  reflection maps B onto its own region O = R(B); the segment keeps a pair only when both
  particles lie in O, i.e. their reflections land behind the other polygon, in the wall rather
  than in the fluid (the paper: the adjacent polygons' kernels are modified "on the same idea").
  The corner's own mirror takes the pairs whose particles both lie where neither segment serves
  them: in front of both polygons (eq. 9's condition) and outside both segments' regions. It
  reflects across the line through the vertex normal to the region's bisector: the region's
  image is the point reflection's (the region is symmetric about its bisector), but a ghost
  moves with its particle round the corner rather than against it. At
  θ = 270° the three regions tile the fluid and the kernel sum is exact; between 240° and 270° the
  corner's region is a sliver narrower than B and its kernel is scaled by the angle ratio
  (eq. 8's volume matching); below 240° the segments' regions overlap and the crossing rule
  splits B between them, and above 270° part of the fluid is served by none (measured in
  ``tests/test_ierp.py``).
"""

from __future__ import annotations

import math

import jax.numpy as jnp

from ..sph.kernel import safe_norm
from . import ierp3d
from .types import (
    KIND_CONCAVE, KIND_CONVEX, KIND_NONE, KIND_POLYGON, Features, MeshFeatures, MeshState,
    WallPhysics, WallState,
)
#: Corners within this angle (rad) of π are flat joints: no corner term, segments clipped.
FLAT_TOLERANCE = 1.0e-3
#: A concave corner's form (segments running on past it, eq. (8)'s point mirror) fades in
#: between FLAT_TOLERANCE and this angle (rad) short of π. The two forms differ by a line mirror
#: less a point mirror, a finite amount even as θ → π, so a switch would jump wherever a bending
#: member's face kinks through the tolerance; over the blend both forms are weighted (a
#: smoothstep), and the flat form's deficit there is at most (π − θ)/2π of the support.
CONCAVE_BLEND = 0.05


def _smoothstep(u):
    """The C¹ smoothstep 3u² − 2u³ of u clipped to [0, 1]."""
    u = jnp.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def joint_share(z):
    """The part of a pair's weight that a segment keeps at a flat joint, by where the pair
    crosses the wall: z the crossing point's distance from the joint into the segment over the
    band's half-width. A C¹ smoothstep from 0 (z ≤ −1) to 1 (z ≥ 1); joint_share(z) +
    joint_share(−z) = 1, so the two collinear segments' weights sum to the one the wall needs
    and the total reaction is unchanged."""
    return _smoothstep(0.5 * (z + 1.0))


def concave_strength(theta):
    """How much of the concave corner's form acts at fluid angle θ (rad): 0 up to
    FLAT_TOLERANCE short of π, 1 beyond CONCAVE_BLEND, a C¹ smoothstep between."""
    return _smoothstep((math.pi - theta - FLAT_TOLERANCE) / (CONCAVE_BLEND - FLAT_TOLERANCE))


def _left_normal(t):
    return jnp.stack([-t[..., 1], t[..., 0]], axis=-1)


def corner_angle(t_in, t_out):
    """Fluid-side angle θ (rad) at a vertex between an incoming and an outgoing unit tangent,
    with the fluid on the left: a left turn closes the fluid in (concave, θ < π)."""
    cross = t_in[..., 0] * t_out[..., 1] - t_in[..., 1] * t_out[..., 0]
    dot = jnp.sum(t_in * t_out, axis=-1)
    return math.pi - jnp.arctan2(cross, dot)


def features(physics: WallPhysics, walls: WallState) -> Features:
    """The per-step feature table (segments then corners) from the current vertex positions."""
    if isinstance(walls, MeshState):
        return ierp3d.features(physics, walls)
    x, v, acc = walls.vertices, walls.velocity, walls.acceleration
    a_idx, b_idx = walls.segments[:, 0], walls.segments[:, 1]
    seg_vec = x[b_idx] - x[a_idx]
    seg_len = jnp.linalg.norm(seg_vec, axis=-1)
    seg_t = seg_vec / seg_len[:, None]

    has_corner = (walls.seg_in >= 0) & (walls.seg_out >= 0)
    t_in = seg_t[jnp.maximum(walls.seg_in, 0)]
    t_out = seg_t[jnp.maximum(walls.seg_out, 0)]
    theta = corner_angle(t_in, t_out)
    concave = has_corner & (theta < math.pi - FLAT_TOLERANCE)
    convex = has_corner & (theta > math.pi + FLAT_TOLERANCE)
    corner_kind = jnp.where(concave, KIND_CONCAVE, jnp.where(convex, KIND_CONVEX, KIND_NONE))
    safe_theta = jnp.where(concave, theta, 1.0)
    strength = jnp.where(concave, concave_strength(theta), 0.0)
    corner_weight = jnp.where(concave, strength * (2.0 * math.pi - 3.0 * safe_theta) / safe_theta,
                              ierp3d.convex_corner_weight(theta))

    # A segment runs on past an end where that end is a concave corner, by its strength.
    run_lo = strength[a_idx]
    run_hi = strength[b_idx]
    # At a flat joint the two segments share the pairs crossing within a band about it. Its
    # half-width: physics.joint_band (half the anchor spacing, so that a pair crossing up to it
    # past a segment's end still finds that segment among its candidates), at most a quarter of
    # either segment (a segment's two bands never overlap). As the joint bends to FLAT_TOLERANCE,
    # where the corner forms take over from the split at the joint, the shared split gives way to
    # the hard one linearly in the angle (``flat``): narrowing the band instead would turn each
    # pair's share into a step in the angle as the band closes on its crossing point.
    seg_len_in = seg_len[jnp.maximum(walls.seg_in, 0)]
    seg_len_out = seg_len[jnp.maximum(walls.seg_out, 0)]
    flat = jnp.where(has_corner, jnp.clip(1.0 - jnp.abs(theta - math.pi) / FLAT_TOLERANCE, 0.0, 1.0), 0.0)
    band = jnp.where(flat > 0.0, jnp.minimum(physics.joint_band,
                                             0.25 * jnp.minimum(seg_len_in, seg_len_out)), 0.0)

    # Region cuts, half-planes through the vertex that each particle of a pair must pass. A
    # segment's at a convex end: its reflection of x lies behind the neighbour, R n_adj·(x − c) ≤ 0.
    # A convex corner's: in front of both polygons and outside both segments' regions. A concave
    # corner's: in front of both polygons.
    n_in, n_out = _left_normal(t_in), _left_normal(t_out)
    cut_in = ierp3d.reflect(n_out, n_in)    # the incoming segment's cut at its end
    cut_out = ierp3d.reflect(n_in, n_out)   # the outgoing segment's cut at its start
    seg_cut_lo = jnp.where(convex[a_idx][:, None], -cut_out[a_idx], 0.0)
    seg_cut_hi = jnp.where(convex[b_idx][:, None], -cut_in[b_idx], 0.0)
    # A segment's at a concave end: in front of the neighbour there, n_adj·(x − c) ≥ 0. The run-on
    # past that end is meant for the corner's own fluid wedge, in front of both polygons; without
    # the cut it also mirrors what lies behind the neighbour, within the support only where the
    # neighbour is a member thinner than the support (the floor behind a column running on under
    # it and mirroring a second floor for the water on the other side) or is shorter than the
    # support (a low step). At a near-flat concave corner the cut removes only a wedge (π − θ)
    # wide along the neighbour's back, which holds fluid only where the wall there is thinner
    # than (π − θ) times the distance: the switch at FLAT_TOLERANCE stays continuous in practice.
    seg_front_lo = jnp.where(concave[a_idx][:, None], n_in[a_idx], 0.0)
    seg_front_hi = jnp.where(concave[b_idx][:, None], n_out[b_idx], 0.0)
    # A concave corner's point mirror, likewise, is eq. (8)'s image of its own wedge alone: each
    # particle in front of both polygons (a convex corner's first two cuts too).
    front = (concave | convex)[:, None, None]
    corner_cuts = jnp.concatenate([jnp.where(front, jnp.stack([n_in, n_out], 1), 0.0),
                                   jnp.where(convex[:, None, None], jnp.stack([cut_in, cut_out], 1), 0.0)], 1)
    seg_cuts = jnp.stack([seg_cut_lo, seg_cut_hi, seg_front_lo, seg_front_hi], 1)
    seg_cut_points = jnp.stack([x[a_idx], x[b_idx], x[a_idx], x[b_idx]], 1)

    n_seg = physics.n_segments
    seg_kind = jnp.full((n_seg,), KIND_POLYGON)
    if walls.segment_on is not None:  # walls that re-mesh: a masked segment is no feature
        seg_kind = jnp.where(walls.segment_on, KIND_POLYGON, KIND_NONE)
    return Features(
        kind=jnp.concatenate([seg_kind, corner_kind]).astype(jnp.int32),
        origin=jnp.concatenate([x[a_idx], x]),
        end=jnp.concatenate([x[b_idx], x]),
        tangent=jnp.concatenate([seg_t, t_in]),
        tangent_out=jnp.concatenate([seg_t, t_out]),
        normal=jnp.concatenate([_left_normal(seg_t), jnp.zeros_like(x)]),
        length=jnp.concatenate([seg_len, jnp.zeros(x.shape[0], x.dtype)]),
        run_lo=jnp.concatenate([run_lo, jnp.zeros(x.shape[0], x.dtype)]),
        run_hi=jnp.concatenate([run_hi, jnp.zeros(x.shape[0], x.dtype)]),
        share_lo=jnp.concatenate([band[a_idx], jnp.zeros(x.shape[0], x.dtype)]),
        share_hi=jnp.concatenate([band[b_idx], jnp.zeros(x.shape[0], x.dtype)]),
        flat_lo=jnp.concatenate([flat[a_idx], jnp.zeros(x.shape[0], x.dtype)]),
        flat_hi=jnp.concatenate([flat[b_idx], jnp.zeros(x.shape[0], x.dtype)]),
        cut_point=jnp.concatenate([seg_cut_points, jnp.broadcast_to(x[:, None], corner_cuts.shape)]),
        cut_dir=jnp.concatenate([seg_cuts, corner_cuts]),
        cut_closed=jnp.concatenate([jnp.ones((n_seg, 4), bool),
                                    jnp.broadcast_to(~convex[:, None], corner_cuts.shape[:2])]),
        weight=jnp.concatenate([jnp.ones(n_seg, x.dtype), corner_weight]),
        vel_a=jnp.concatenate([v[a_idx], v]),
        vel_b=jnp.concatenate([v[b_idx], v]),
        acc_a=jnp.concatenate([acc[a_idx], acc]),
        acc_b=jnp.concatenate([acc[b_idx], acc]),
    )


def mirror(feat: Features, x_i, x_j):
    """Mirror of neighbour j for one feature (a single row of :class:`Features`).

    Returns:
        weight: kernel factor of the pair for this feature (0 where it does not act).
        x_m: M_k x_j, the mirrored position (m).
        v_wall: wall velocity where the pair interacts (m/s).
        a_wall: wall acceleration there (m/s²).
        reflect_normal: the unit normal of the reflection for slip ghosts (zero for point mirrors).
    """
    if isinstance(feat, MeshFeatures):
        return ierp3d.mirror(feat, x_i, x_j)
    polygon = feat.kind == KIND_POLYGON
    corner = (feat.kind == KIND_CONCAVE) | (feat.kind == KIND_CONVEX)

    # Segment: crossing point of x_i → M x_j with the wall line, in the segment's coordinate.
    d_i, d_j, in_front, denom = ierp3d.plane_pair(feat.origin, feat.normal, x_i, x_j)

    def crossing_from(p):
        return (d_j * jnp.dot(x_i - p, feat.tangent) + d_i * jnp.dot(x_j - p, feat.tangent)) / denom

    # Each end is tested in coordinates of its own vertex, so that two segments meeting at a
    # joint evaluate the same number there and split the pairs [·, 0) / [0, ·) exactly, or, at a
    # flat joint, share them by the same ramp seen from either side.
    s_cross = crossing_from(feat.origin)
    s_past = crossing_from(feat.end)
    lo_share = joint_share(s_cross / jnp.where(feat.share_lo > 0.0, feat.share_lo, 1.0))
    hi_share = joint_share(-s_past / jnp.where(feat.share_hi > 0.0, feat.share_hi, 1.0))
    hard_lo = jnp.where(s_cross < 0.0, feat.run_lo, 1.0)
    hard_hi = jnp.where(s_past >= 0.0, feat.run_hi, 1.0)
    # flat is 0 wherever no band is shared (share = 0), and the blend is then the hard split
    reach_lo = feat.flat_lo * lo_share + (1.0 - feat.flat_lo) * hard_lo
    reach_hi = feat.flat_hi * hi_share + (1.0 - feat.flat_hi) * hard_hi
    reach = reach_lo * reach_hi
    in_region = _passes_cuts(feat, x_i) & _passes_cuts(feat, x_j)
    seg_weight = jnp.where(in_front & in_region, reach, 0.0)
    x_seg = x_j - 2.0 * d_j * feat.normal
    frac = jnp.clip(s_cross / jnp.where(polygon, feat.length, 1.0), 0.0, 1.0)
    v_seg = (1.0 - frac) * feat.vel_a + frac * feat.vel_b
    a_seg = (1.0 - frac) * feat.acc_a + frac * feat.acc_b

    # Corner: a concave corner reflects through its vertex. A convex corner reflects across the
    # line through its vertex normal to the bisector b of its own region: that maps the region onto
    # the same image as the point reflection (the region is symmetric about b), but a particle
    # moving round the corner (across b) takes its ghost along instead of sending it the opposite
    # way. Under the point reflection that counter-motion made sliding round the corner a mode of
    # negative stiffness, released by gravity: still water beside a 270° corner was unstable
    # (tests/test_convex_corner.py).
    corner_weight = jnp.where(in_region, feat.weight, 0.0)
    bisector = _left_normal(feat.tangent + feat.tangent_out)
    bisector = bisector / safe_norm(bisector)[1][..., None]
    x_point = 2.0 * feat.origin - x_j
    x_line = x_j - 2.0 * jnp.dot(x_j - feat.origin, bisector) * bisector
    x_corner = jnp.where(feat.kind == KIND_CONVEX, x_line, x_point)

    weight = jnp.where(polygon, seg_weight, jnp.where(corner, corner_weight, 0.0))
    x_m = jnp.where(polygon, x_seg, x_corner)
    v_wall = jnp.where(polygon, v_seg, feat.vel_a)
    a_wall = jnp.where(polygon, a_seg, feat.acc_a)
    reflect_normal = jnp.where(polygon, feat.normal, 0.0)
    return weight, x_m, v_wall, a_wall, reflect_normal


def _passes_cuts(feat: Features, x):
    """Whether x passes every region cut of a feature: (x − p)·u ≥ 0 where closed, > 0 where
    open; an unused cut (u = 0, closed) always passes."""
    return jnp.all(ierp3d.passes(jnp.sum((x - feat.cut_point) * feat.cut_dir, -1), feat.cut_closed))


def _in_convex_wedge(feat: Features, x):
    """Whether x lies in a convex corner's Voronoi wedge (its nearest wall point is the vertex)."""
    rel = x - feat.origin
    return (jnp.dot(rel, feat.tangent) > 0.0) & (jnp.dot(rel, feat.tangent_out) < 0.0)


def clearance(feat: Features, x_i):
    """Distance from the wall of one feature (a row of :class:`Features`) to x_i, for the
    impermeability guard.

    Segments measure the signed distance along their normal where x_i projects onto the segment;
    convex corners measure the distance to the vertex inside the wedge that no face serves.
    Concave corners are covered by their two faces.

    Returns:
        distance: signed distance into the fluid (m).
        normal: unit direction of increasing distance.
        v_wall: wall velocity at the nearest point (m/s).
        valid: whether the feature constrains x_i.
    """
    if isinstance(feat, MeshFeatures):
        return ierp3d.clearance(feat, x_i)
    polygon = feat.kind == KIND_POLYGON
    s = jnp.dot(x_i - feat.origin, feat.tangent)
    on_segment = polygon & (s >= 0.0) & (s <= feat.length)
    frac = jnp.clip(s / jnp.where(polygon, feat.length, 1.0), 0.0, 1.0)
    rel = x_i - feat.origin
    r, r_safe = safe_norm(rel)
    convex = (feat.kind == KIND_CONVEX) & _in_convex_wedge(feat, x_i)
    distance = jnp.where(polygon, jnp.dot(rel, feat.normal), r)
    normal = jnp.where(polygon, feat.normal, rel / r_safe)
    v_wall = jnp.where(polygon, (1.0 - frac) * feat.vel_a + frac * feat.vel_b, feat.vel_a)
    return distance, normal, v_wall, on_segment | convex


def nearest_point(feat: Features, x_i):
    """The point of the feature nearest to x_i: where eq. (25)'s force acts (m)."""
    if isinstance(feat, MeshFeatures):
        return ierp3d.nearest_point(feat, x_i)
    s = jnp.clip(jnp.dot(x_i - feat.origin, feat.tangent), 0.0, feat.length)
    return jnp.where(feat.kind == KIND_POLYGON, feat.origin + s * feat.tangent, feat.origin)


def anchor_positions(walls: WallState):
    """Current anchor points on the walls (m)."""
    if isinstance(walls, MeshState):
        return ierp3d.anchor_positions(walls)
    f = walls.anchor_frac[:, None]
    return (1.0 - f) * walls.vertices[walls.anchor_v0] + f * walls.vertices[walls.anchor_v1]
