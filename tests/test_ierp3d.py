"""3D IERP wall contributions (eqs. (7)–(9) on meshes; DESIGN.md §4): near faces, edges and vertices
the fluid's kernel sum plus the mirrored contributions recovers the full-support value."""

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfsi as jf
from jaxfsi.scene import Mesh, WallSpec
from jaxfsi.sph import kernel
from jaxfsi.walls import ierp
from jaxfsi.walls.mesh import MeshTopology, mesh_walls, open_box
from jaxfsi.walls.types import KIND_CONCAVE, KIND_CONVEX

DX = 0.01
H = 2.4 * DX
#: Quadrature spacing of the test's fluid, finer than DX so that the sums measure the wall model
#: rather than the lattice's ragged edge along slanted walls.
FINE = DX / 8
R = 0.06  # extent of the test walls: beyond the kernel support of every probe


def _mesh(faces):
    """A Mesh from faces given as (corner coordinates, wanted normal into the fluid): shared corners
    become shared vertices, and each face is ordered so that its normal points into the fluid."""
    verts, ids = [], []
    for corners, normal in faces:
        pts = [tuple(float(round(c, 12)) for c in p) for p in corners]
        for p in pts:
            if p not in verts:
                verts.append(p)
        c = np.asarray(pts)
        if np.dot(np.cross(c[1] - c[0], c[2] - c[0]), normal) < 0:
            pts = pts[::-1]
        ids.append(tuple(verts.index(p) for p in pts))
    return Mesh(vertices=tuple(verts), faces=tuple(ids))


def _features(mesh):
    topo = MeshTopology(WallSpec(polygons=(mesh,)), DX, H)
    phys, state = mesh_walls(topo, candidate_capacity=8, slip=False, dtype=jnp.float64)
    return eqx.filter_jit(ierp.features)(phys, state)


def _lattice(probe):
    """The fine lattice (offset FINE/2 from the coordinate planes) around the probe, reaching past
    its kernel support."""
    m = int(math.ceil(H / FINE)) + 1
    base = np.floor(np.asarray(probe) / FINE)
    g = np.stack(np.meshgrid(*[np.arange(-m, m + 1)] * 3, indexing="ij"), -1).reshape(-1, 3)
    return (g + base + 0.5) * FINE


def _n0():
    g = _lattice((0.0, 0.0, 0.0)) - 0.5 * FINE
    return float(np.sum(np.asarray(kernel.w(np.linalg.norm(g, axis=1), H, 3)) * FINE**3))


@jax.jit
def _sums(feats, pts, fluid, x_i):
    """Σ V W and the first moment Σ V W (x_j − x_i)/h over the fluid points (``fluid`` 1) of the
    lattice ``pts`` and all their mirrors."""

    def one_feature(f):
        feat = jax.tree.map(lambda a: a[f], feats)
        weight, x_m, *_ = jax.vmap(lambda x_j: ierp.mirror(feat, x_i, x_j))(pts)
        return weight * fluid, x_m

    weight, x_m = jax.vmap(one_feature)(jnp.arange(feats.kind.shape[0]))
    all_pts = jnp.concatenate([pts, x_m.reshape(-1, 3)])
    wts = jnp.concatenate([fluid, weight.reshape(-1)])
    w = wts * kernel.w(jnp.linalg.norm(all_pts - x_i, axis=1), H, 3) * FINE**3
    return jnp.sum(w), jnp.sum(w[:, None] * (all_pts - x_i), axis=0) / H


def _errors(mesh, keep, probes):
    """Relative error of the kernel sum and the largest first-moment component at each probe."""
    feats = _features(mesh)
    n0 = _n0()
    out = []
    for p in probes:
        pts = _lattice(p)
        total, moment = _sums(feats, jnp.asarray(pts), jnp.asarray(keep(pts), float),
                              jnp.asarray(p, float))
        out.append((float(total) / n0 - 1.0, float(jnp.max(jnp.abs(moment)))))
    return out


def _floor(split):
    """A floor z = 0 over [−R, R]², one quad, two quads (a flat joint at x = 0) or two triangles."""
    up = (0, 0, 1)
    a, b, c, d = (-R, -R, 0), (R, -R, 0), (R, R, 0), (-R, R, 0)
    if split == "quad":
        return _mesh([((a, b, c, d), up)])
    if split == "quads":
        m0, m1 = (0, -R, 0), (0, R, 0)
        return _mesh([((a, m0, m1, d), up), ((m0, b, c, m1), up)])
    return _mesh([((a, b, c), up), ((a, c, d), up)])


F = FINE


@pytest.mark.parametrize("split", ["quad", "quads", "triangles"])
def test_flat_face_and_flat_joints_are_exact(split):
    probes = [(0.5 * F, 0.5 * F, 0.5 * F), (-0.5 * F, 1.5 * F, 0.5 * F), (2.5 * F, -3.5 * F, 4.5 * F),
              (0.5 * F, -0.5 * F, 9.5 * F)]
    for err, moment in _errors(_floor(split), lambda p: p[:, 2] > 0, probes):
        assert abs(err) < 1e-9 and moment < 1e-9, (split, err, moment)


def test_90_degree_edge_is_exact():
    """Floor x > 0 and wall x = 0 meeting along the y axis: a concave 90° edge, weight 1."""
    mesh = _mesh([(((0, -R, 0), (R, -R, 0), (R, R, 0), (0, R, 0)), (0, 0, 1)),
                  (((0, -R, 0), (0, R, 0), (0, R, R), (0, -R, R)), (1, 0, 0))])
    feats = _features(mesh)
    assert int(jnp.sum(feats.kind == KIND_CONCAVE)) == 1
    probes = [(0.5 * F, 0.5 * F, 0.5 * F), (0.5 * F, -2.5 * F, 4.5 * F), (6.5 * F, 0.5 * F, 0.5 * F)]
    keep = lambda p: (p[:, 0] > 0) & (p[:, 2] > 0)  # noqa: E731
    for err, moment in _errors(mesh, keep, probes):
        assert abs(err) < 1e-9 and moment < 1e-9, (err, moment)


def test_box_corner_is_exact():
    """The floor corner of an open box: three faces, three 90° edges and a concave vertex whose
    solid-angle weight (ierp3d.concave_vertex_weight) is 1."""
    mesh = open_box((0.0, 0.0, 0.0), (R, R, R))
    feats = _features(mesh)
    n_f, n_e = 5, 12
    assert np.allclose(np.asarray(feats.weight[n_f + n_e : n_f + n_e + 4]), 1.0)
    assert np.all(np.asarray(feats.kind[n_f + n_e : n_f + n_e + 4]) == KIND_CONCAVE)
    probes = [(0.5 * F, 0.5 * F, 0.5 * F), (1.5 * F, 0.5 * F, 3.5 * F), (4.5 * F, 2.5 * F, 0.5 * F),
              (8.5 * F, 8.5 * F, 8.5 * F)]
    keep = lambda p: np.all((p > 0) & (p < R), axis=1)  # noqa: E731
    for err, moment in _errors(mesh, keep, probes):
        assert abs(err) < 1e-9 and moment < 1e-9, (err, moment)


def _wedge_mesh(theta):
    """Floor x > 0 and a second wall through the y axis at fluid dihedral angle θ."""
    d = (math.cos(theta), 0.0, math.sin(theta))
    n2 = (math.sin(theta), 0.0, -math.cos(theta))
    far = tuple(R * c for c in d)
    return _mesh([(((0, -R, 0), (R, -R, 0), (R, R, 0), (0, R, 0)), (0, 0, 1)),
                  (((0, -R, 0), (0, R, 0), (far[0], R, far[2]), (far[0], -R, far[2])), n2)]), n2


@pytest.mark.parametrize("degrees, bound", [(120, 0.07), (60, 0.16)])
def test_other_concave_edges_are_bounded(degrees, bound):
    """Eq. (8) in the plane normal to the edge is exact only where the mirrors tile the plane;
    elsewhere the error is measured at 0.25 dx, dx and 2 dx from the edge on the bisector and
    bounded (the 2D values, tests/test_ierp.py: 120° 5.4 %, 60° 14 %). Measured here: see
    docs/walls3d.md."""
    theta = math.radians(degrees)
    mesh, n2 = _wedge_mesh(theta)
    bis = np.array([math.cos(theta / 2), 0.0, math.sin(theta / 2)])
    keep = lambda p: (p[:, 2] > 0) & (p @ np.asarray(n2) > 0.5 * F * 0.999)  # noqa: E731
    probes = [r * bis + np.array([0, 0.5 * F, 0]) for r in (0.25 * DX, DX, 2.0 * DX)]
    errors = [abs(e) for e, _ in _errors(mesh, keep, probes)]
    assert max(errors) < bound, (degrees, errors)


#: Probes around a convex feature at the origin: the tip, inside the wedge or cone, beside each
#: face, at a few distances (quadrature nodes, where the full lattice's sum is n₀ exactly).
CONVEX_PROBES = [(0.5 * F, 0.5 * F, 0.5 * F), (4.5 * F, 0.5 * F, 4.5 * F), (-0.5 * F, 0.5 * F, 4.5 * F),
                 (4.5 * F, 0.5 * F, -0.5 * F), (-4.5 * F, 2.5 * F, 8.5 * F), (12.5 * F, -3.5 * F, 0.5 * F),
                 (4.5 * F, 4.5 * F, 4.5 * F), (-4.5 * F, -4.5 * F, 0.5 * F), (0.5 * F, -4.5 * F, 4.5 * F)]


def test_convex_edge_and_vertex_are_exact():
    """A convex 270° edge (a step) and a convex vertex (the outside corner of a block, three 270°
    edges): the faces', edges' and vertex's regions tile the fluid and each maps onto the block
    once, so the kernel sum and its first moment are exact at the tip, in the wedge or cone and
    beside each face. (Before the regions, with eq. (9)'s wedge and cone on top of the faces'
    crossing rule: 21.5 % excess at the edge's tip, 40 % at the vertex's.)"""
    step = _mesh([(((-R, -R, 0), (0, -R, 0), (0, R, 0), (-R, R, 0)), (0, 0, 1)),
                  (((0, -R, 0), (0, R, 0), (0, R, -R), (0, -R, -R)), (1, 0, 0))])
    assert int(jnp.sum(_features(step).kind == KIND_CONVEX)) == 1
    step_probes = [p for p in CONVEX_PROBES if not (p[0] < 0 and p[2] < 0)]
    for err, moment in _errors(step, lambda p: ~((p[:, 0] < 0) & (p[:, 2] < 0)), step_probes):
        assert abs(err) < 1e-9 and moment < 1e-9, (err, moment)

    o = (0.0, 0.0, 0.0)
    block = _mesh([((o, (-R, 0, 0), (-R, -R, 0), (0, -R, 0)), (0, 0, 1)),
                   ((o, (-R, 0, 0), (-R, 0, -R), (0, 0, -R)), (0, 1, 0)),
                   ((o, (0, -R, 0), (0, -R, -R), (0, 0, -R)), (1, 0, 0))])
    assert int(jnp.sum(_features(block).kind == KIND_CONVEX)) == 4  # three edges and the vertex
    block_probes = [p for p in CONVEX_PROBES if not np.all(np.asarray(p) < 0)]
    for err, moment in _errors(block, lambda p: ~np.all(p < 0, axis=1), block_probes):
        assert abs(err) < 1e-9 and moment < 1e-9, (err, moment)


@pytest.mark.parametrize("degrees, bound", [(243, 0.12), (315, 0.17)])
def test_other_convex_edges_are_bounded(degrees, bound):
    """A convex edge at other dihedral angles is the 2D convex corner in the edge's normal plane
    (tests/test_ierp.py::test_other_convex_angles_are_bounded: 243° 10.6 %, 315° 15.2 %): the
    same probes, 0.25 dx and dx from the edge at nine angles, and the same bounds. Measured here
    (before the regions): 243° 10.4 % (9.8 %), 315° 12.9 % (36.7 %)."""
    theta = math.radians(degrees)
    beta = 2.0 * math.pi - theta
    d = np.array([math.cos(math.pi + beta), 0.0, math.sin(math.pi + beta)])
    n2 = np.array([-d[2], 0.0, d[0]])
    far = R * d
    mesh = _mesh([(((-R, -R, 0), (0, -R, 0), (0, R, 0), (-R, R, 0)), (0, 0, 1)),
                  (((0, -R, 0), (0, R, 0), (far[0], R, far[2]), (far[0], -R, far[2])), tuple(n2))])
    keep = lambda p: ~((p[:, 2] < 0.5 * F * 0.999) & (p @ n2 < 0.5 * F * 0.999))  # noqa: E731
    angles = beta - math.pi + np.linspace(math.radians(5), theta - math.radians(5), 9)
    probes = (np.floor(np.array([r * DX * np.array([math.cos(a), 0.0, math.sin(a)])
                                 for r in (0.25, 1.0) for a in angles]) / F) + 0.5) * F
    errors = [abs(e) for e, _ in _errors(mesh, keep, probes[keep(probes)])]
    assert max(errors) < bound, (degrees, errors)


@pytest.mark.parametrize("plan_degrees, bound", [(60, 0.12), (120, 0.08)])
def test_other_convex_vertices_are_bounded(plan_degrees, bound):
    """The outside corner of a block whose plan is a wedge of 60° or 120° (its vertical edge 300°
    or 240°, its top edges 270°), probed 0.25 dx and dx from the vertex in 40 random directions.
    Measured max |Σ/n₀ − 1| (before the faces' and edges' regions): 60°: 10.9 % (34 %); 120°:
    6.4 % (24 %); the medians are 0.9 % and 0.8 %. The same probes at a 90° plan are exact."""
    phi = math.radians(plan_degrees)
    d = np.array([math.cos(math.pi + phi), math.sin(math.pi + phi), 0.0])
    o, a, b = (0.0, 0.0, 0.0), (-R, 0.0, 0.0), tuple(R * d)
    n_a, n_b = np.array([0.0, 1.0, 0.0]), np.array([-d[1], d[0], 0.0])
    block = _mesh([((o, a, (a[0] + b[0], b[1], 0.0), b), (0, 0, 1)),
                   ((o, a, (a[0], 0.0, -R), (0, 0, -R)), tuple(n_a)),
                   ((o, b, (b[0], b[1], -R), (0, 0, -R)), tuple(n_b))])
    assert int(jnp.sum(_features(block).kind == KIND_CONVEX)) == 4

    def keep(p):
        near = 0.5 * F * 0.999
        return ~((p[:, 2] < near) & (p @ n_a < near) & (p @ n_b < near))

    dirs = np.random.default_rng(0).normal(size=(40, 3))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    probes = (np.floor(np.concatenate([0.25 * DX * dirs, DX * dirs]) / F) + 0.5) * F
    errors = [abs(e) for e, _ in _errors(block, keep, probes[keep(probes)])]
    assert max(errors) < bound, (plan_degrees, max(errors))


def _small_tank():
    return jf.scenes.hydrostatic(dim=3, depth=0.05, width=0.05, dx=0.01)


def test_image_distance_is_that_of_the_image():
    """``ierp3d.image_distance_sq`` (the ghost-packing test's |x_i − M x_j|², formed without the
    image) equals the distance to ``ierp3d.image`` for every feature of a convex block (faces,
    convex edges, the vertex) and of a rotated open box (concave edges along no axis, rim edges),
    to round-off (1e-12 of the support²)."""
    from jaxfsi.walls import ierp3d

    o = (0.0, 0.0, 0.0)
    block = _mesh([((o, (-R, 0, 0), (-R, -R, 0), (0, -R, 0)), (0, 0, 1)),
                   ((o, (-R, 0, 0), (-R, 0, -R), (0, 0, -R)), (0, 1, 0)),
                   ((o, (0, -R, 0), (0, -R, -R), (0, 0, -R)), (1, 0, 0))])
    tilt = jnp.asarray(np.linalg.qr(np.random.default_rng(1).normal(size=(3, 3)))[0])
    box = open_box((0.0, 0.0, 0.0), (0.05, 0.04, 0.03))
    box = Mesh(vertices=tuple(tuple(float(c) for c in tilt @ jnp.asarray(v)) for v in box.vertices),
               faces=box.faces)
    rng = np.random.default_rng(0)
    for mesh in (block, box):
        feats = _features(mesh)
        n_feat = feats.kind.shape[0]
        x_i = jnp.asarray(rng.uniform(-R, R, (n_feat, 3)))
        x_j = x_i[:, None, :] + jnp.asarray(rng.uniform(-H, H, (n_feat, 40, 3)))
        got = jax.vmap(jax.vmap(ierp3d.image_distance_sq, in_axes=(None, None, 0)))(feats, x_i, x_j)
        x_m = jax.vmap(jax.vmap(ierp3d.image, in_axes=(None, 0)))(feats, x_j)
        want = jnp.sum((x_i[:, None, :] - x_m) ** 2, axis=-1)
        assert float(jnp.max(jnp.abs(got - want))) < 1e-12 * H**2


def test_3d_input_checks_name_the_field_and_the_fix():
    scene = _small_tank()
    shifted = dataclasses.replace(scene.fluid, blocks=(jf.FluidBlock((-0.003, 0.0, 0.0),
                                                                     (0.047, 0.05, 0.05)),))
    with pytest.raises(ValueError, match="overlaps a wall: .* face 4; keep fluid blocks"):
        jf.build(scene.replace(fluid=shifted))
    floor = _mesh([(((0, 0, 0), (0.05, 0, 0), (0.05, 0.05, 0), (0, 0.05, 0)), (0, 0, 1))])
    with pytest.raises(ValueError, match="leaks .* -x direction"):
        jf.build(scene.replace(walls=WallSpec(polygons=(floor,))))
    with pytest.raises(ValueError, match="takes jaxfsi.Mesh walls"):
        jf.build(scene.replace(walls=WallSpec(polygons=(jf.Polyline(vertices=((0, 0), (1, 0))),))))
    box = scene.walls.polygons[0]
    flipped = dataclasses.replace(box, faces=(box.faces[0][::-1],) + box.faces[1:])
    with pytest.raises(ValueError, match="not oriented alike"):
        jf.build(scene.replace(walls=WallSpec(polygons=(flipped,))))
