"""Host-side wall topology for 3D meshes: faces, edges, vertices and candidate anchors.

Built once by ``jaxfsi.build`` with numpy. Connectivity is stored as integer arrays (traced in the
state, so that beam surfaces can re-mesh at fracture); the counts are static and live in
:class:`~jaxfsi.walls.types.MeshPhysics`.

Feature numbering (IERP, paper §2(2) and its 3D extension): faces ``0 … F−1`` (the polygons),
edges ``F … F+E−1`` ("2D corners"), vertices ``F+E … F+E+V−1`` ("3D corners"). Edges are the
sides of the faces, numbered in order of their sorted (lower, higher) vertex pair.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from ..scene import Mesh, WallSpec
from .topology import append_body
from .types import MeshPhysics, MeshState


def open_box(lo, hi, motion=None) -> Mesh:
    """An open-topped rectangular tank ``[lo, hi]`` (m) with the fluid inside, z up.

    Vertices 0–3 are the floor corners (x0y0, x1y0, x1y1, x0y1) and 4–7 the rim above them; faces
    are 0 the floor, 1 the y = y0 wall, 2 x = x1, 3 y = y1, 4 x = x0, each a quad.
    """
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    bottom = [(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0)]
    top = [(x, y, z1) for x, y, _ in bottom]
    faces = ((0, 1, 2, 3), (0, 4, 5, 1), (1, 5, 6, 2), (2, 6, 7, 3), (3, 7, 4, 0))
    return Mesh(vertices=tuple(bottom + top), faces=faces, motion=motion)


def channel(lo, hi) -> Mesh:
    """A closed rectangular channel ``[lo, hi]`` (m), z up, open only at its x = x0 end, where a
    piston (:func:`piston_plate`) closes it: the faces of :func:`open_box` without its x = x0 wall,
    plus the lid (4, 7, 6, 5)."""
    box = open_box(lo, hi)
    return Mesh(vertices=box.vertices, faces=box.faces[:4] + ((4, 7, 6, 5),))


def piston_plate(x, lo, hi, motion) -> Mesh:
    """A plate at x = ``x`` (m) across the channel section [lo, hi] (the (y, z) corners), facing +x,
    moved by ``motion``."""
    (y0, z0), (y1, z1) = lo, hi
    vertices = ((x, y0, z0), (x, y1, z0), (x, y1, z1), (x, y0, z1))
    return Mesh(vertices=vertices, faces=((0, 1, 2, 3),), motion=motion)


def mesh_walls(topo: "MeshTopology", *, candidate_capacity: int, slip: bool, dtype):
    """The static :class:`MeshPhysics` and the initial, resting :class:`MeshState` of a topology."""
    physics = MeshPhysics(
        n_vertices=len(topo.vertices), n_faces=topo.n_faces, n_edges=topo.n_edges,
        n_anchors=len(topo.anchor_vertices), max_valence=topo.vertex_edges.shape[1],
        candidate_capacity=candidate_capacity, moving=bool(topo.motions), slip=slip,
    )
    zeros_v = jnp.zeros(topo.vertices.shape, dtype)
    state = MeshState(
        vertices=jnp.asarray(topo.vertices, dtype), velocity=zeros_v, acceleration=zeros_v,
        faces=jnp.asarray(topo.faces), face_edges=jnp.asarray(topo.face_edges),
        edges=jnp.asarray(topo.edges), edge_faces=jnp.asarray(topo.edge_faces),
        vertex_edges=jnp.asarray(topo.vertex_edges),
        motion_of_vertex=jnp.asarray(topo.motion_of_vertex),
        anchor_vertices=jnp.asarray(topo.anchor_vertices),
        anchor_weights=jnp.asarray(topo.anchor_weights, dtype),
        anchor_features=jnp.asarray(topo.anchor_features),
        force=jnp.zeros((topo.n_features, 3), dtype),
        moment=jnp.zeros((topo.n_features, 3), dtype),
    )
    return physics, state


class MeshTopology:
    """Plain numpy connectivity of a set of 3D meshes (host side only)."""

    #: What the fluid-overlap check calls one wall element.
    element = "face"

    def __init__(self, spec: WallSpec, anchor_spacing: float, support: float):
        vertices, faces, motion_of_vertex, motions = [], [], [], []
        for k, mesh in enumerate(spec.polygons):
            if not isinstance(mesh, Mesh):
                raise ValueError(
                    f"walls.polygons[{k}]: a 3D scene takes jaxfsi.Mesh walls; got "
                    f"{type(mesh).__name__} (polylines need dim=2)"
                )
            pts = np.asarray(mesh.vertices, dtype=float)
            if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 3:
                raise ValueError(f"walls.polygons[{k}].vertices: give at least three (x, y, z) points")
            base = append_body(pts, mesh.motion, vertices, motion_of_vertex, motions)
            for face in mesh.faces:
                faces.append(_checked_face(k, face, pts, base))
        self.vertices = np.asarray(vertices, dtype=float)
        self.motion_of_vertex = np.asarray(motion_of_vertex, dtype=np.int32)
        self.motions = tuple(motions)
        self.faces = np.asarray([f + [f[-1]] * (4 - len(f)) for f in faces], np.int32).reshape(-1, 4)
        self._build_edges(faces)
        self._build_anchors(faces, anchor_spacing, support)

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    @property
    def n_edges(self) -> int:
        return len(self.edges)

    @property
    def n_features(self) -> int:
        return self.n_faces + self.n_edges + len(self.vertices)

    def _build_edges(self, faces) -> None:
        """Edges as sorted vertex pairs, the faces on each side, and the edges at each vertex."""
        sides = {}
        for f, face in enumerate(faces):
            for s in range(len(face)):
                a, b = face[s], face[(s + 1) % len(face)]
                sides.setdefault((min(a, b), max(a, b)), []).append((f, a < b))
        keys = sorted(sides)
        index = {key: e for e, key in enumerate(keys)}
        self.edges = np.asarray(keys, np.int32).reshape(-1, 2)
        self.edge_faces = np.full((len(keys), 2), -1, np.int32)
        for e, key in enumerate(keys):
            owners = sides[key]
            if len(owners) > 2 or (len(owners) == 2 and owners[0][1] == owners[1][1]):
                raise ValueError(
                    f"walls.polygons: the edge between vertices {key} is shared by faces "
                    f"{[o[0] for o in owners]} that are not oriented alike; give every face "
                    "counter-clockwise as seen from the fluid, at most two faces per edge"
                )
            self.edge_faces[e, : len(owners)] = [o[0] for o in owners]
        self.face_edges = np.full((len(faces), 4), -1, np.int32)
        for f, face in enumerate(faces):
            for s in range(len(face)):
                a, b = face[s], face[(s + 1) % len(face)]
                self.face_edges[f, s] = index[(min(a, b), max(a, b))]
        at_vertex = [[] for _ in range(len(self.vertices))]
        for e, (a, b) in enumerate(self.edges):
            at_vertex[a].append(e)
            at_vertex[b].append(e)
        valence = max(1, max(len(v) for v in at_vertex))
        self.vertex_edges = np.asarray([v + [-1] * (valence - len(v)) for v in at_vertex], np.int32)

    def _build_anchors(self, faces, spacing: float, support: float) -> None:
        """Points on the walls, each naming the features it stands for, such that a neighbour pass
        over particles and anchors with cutoff c = h + spacing/2 finds every feature within h of a
        particle. Edges and vertices: anchors at most ``spacing`` apart, so that every point of them
        lies within spacing/2 of one. Faces: a particle within h of a face point p sees every face
        point within ρ = sqrt(c² − h²) of p inside the cutoff, so a grid on the face whose every
        point lies within ρ of a node suffices (ρ = 1.1 dx at h = 2.4 dx, spacing dx/2: far fewer
        anchors than a grid at the spacing). Anchors are weights over up to four vertices, so that
        they follow moving walls."""
        n_f, n_e = self.n_faces, self.n_edges
        radius = math.sqrt(support * spacing + 0.25 * spacing**2)
        rows = []  # (vertex ids, weights, feature ids)
        for f, face in enumerate(faces):
            rows += [(face, w, [f]) for w in _face_samples(self.vertices[face], radius)]
        for e, (a, b) in enumerate(self.edges):
            length = float(np.linalg.norm(self.vertices[b] - self.vertices[a]))
            n_inner = max(int(math.ceil(length / spacing)) - 1, 0)
            owners = [int(f) for f in self.edge_faces[e] if f >= 0]
            for m in range(1, n_inner + 1):
                t = m / (n_inner + 1)
                rows.append(([a, b], [1.0 - t, t], [n_f + e] + owners))
        for v in range(len(self.vertices)):
            edges = [int(e) for e in self.vertex_edges[v] if e >= 0]
            owners = sorted({int(f) for e in edges for f in self.edge_faces[e] if f >= 0})
            rows.append(([v], [1.0], [n_f + n_e + v] + [n_f + e for e in edges] + owners))
        width = max(len(r[2]) for r in rows)
        pad = self.n_features
        self.anchor_vertices = np.asarray([list(r[0]) + [r[0][0]] * (4 - len(r[0])) for r in rows],
                                          np.int32)
        self.anchor_weights = np.asarray([list(r[1]) + [0.0] * (4 - len(r[1])) for r in rows])
        self.anchor_features = np.asarray([r[2] + [pad] * (width - len(r[2])) for r in rows],
                                          np.int32)

    def features_on(self, vertex_ids) -> tuple[int, ...]:
        """Ids of the faces, edges and vertices made only of the given vertices (e.g. a floor with
        its rim edges and corners, for a wall-load probe)."""
        vs = set(int(v) for v in vertex_ids)
        faces = [f for f, face in enumerate(self.faces) if set(face.tolist()) <= vs]
        edges = [self.n_faces + e for e, (a, b) in enumerate(self.edges) if {a, b} <= vs]
        verts = [self.n_faces + self.n_edges + v for v in sorted(vs)]
        return tuple(faces + edges + verts)

    def _triangles(self):
        """(T, 3, 3) corner positions of the faces split into triangles, and each one's face."""
        f = self.faces
        quads = np.flatnonzero(f[:, 3] != f[:, 2])
        tris = np.concatenate([f[:, [0, 1, 2]], f[quads][:, [0, 2, 3]]])
        return self.vertices[tris], np.concatenate([np.arange(len(f)), quads])

    def distances(self, points: np.ndarray):
        """Distance (m) from each point to the nearest face, and that face's index."""
        tri, face_of = self._triangles()
        best = np.full(len(points), np.inf)
        which = np.zeros(len(points), np.int64)
        for start in range(0, len(points), 2048):
            d = _point_triangle_distance(points[start : start + 2048], tri)
            best[start : start + 2048] = d.min(axis=1)
            which[start : start + 2048] = d.argmin(axis=1)
        return best, face_of[which]

    def check_closed_around(self, points: np.ndarray, gravity) -> None:
        """Raise if the tank leaks: a ray from every fluid particle along ±x, ±y and ±z must hit a
        face, except straight up against gravity (an open top is a free surface)."""
        tri, _ = self._triangles()
        up = -np.asarray(gravity, float)
        for axis in range(3):
            for sign in (-1.0, 1.0):
                if sign * up[axis] > 0.5 * np.linalg.norm(up):
                    continue
                hit = np.concatenate([_ray_hits(points[s : s + 2048], tri, axis, sign)
                                      for s in range(0, len(points), 2048)])
                if not np.all(hit):
                    k = int(np.argmin(hit))
                    direction = ("-x", "+x", "-y", "+y", "-z", "+z")[2 * axis + (sign > 0)]
                    raise ValueError(
                        f"walls: the tank leaks — fluid particle at {points[k].tolist()} sees no "
                        f"wall in the {direction} direction; close the mesh or extend it"
                    )


def _checked_face(k, face, pts, base):
    """A face's global vertex ids, after checking it is a planar, non-degenerate polygon."""
    ids = [int(i) for i in face]
    if len(ids) not in (3, 4) or len(set(ids)) != len(ids) or min(ids) < 0 or max(ids) >= len(pts):
        raise ValueError(
            f"walls.polygons[{k}].faces: face {tuple(face)} must list 3 or 4 distinct vertex "
            f"indices in 0…{len(pts) - 1}"
        )
    c = pts[ids]
    n = np.cross(c[1] - c[0], c[2] - c[0])
    size = max(np.linalg.norm(c - c[0], axis=1))
    if np.linalg.norm(n) <= 1e-12 * size**2:
        raise ValueError(f"walls.polygons[{k}].faces: face {tuple(face)} has zero area")
    if len(ids) == 4 and abs(np.dot(c[3] - c[0], n / np.linalg.norm(n))) > 1e-9 * size:
        raise ValueError(
            f"walls.polygons[{k}].faces: quad {tuple(face)} is not planar; split it into triangles"
        )
    return [base + i for i in ids]


def _face_samples(corners, radius):
    """Weights over a face's corners of a grid fine enough that every point of the face lies within
    ``radius`` of a grid point (corners excluded: their vertex anchors name the face)."""
    if len(corners) == 4:
        # Cells of sides ≤ √2 ρ have half-diagonals ≤ ρ.
        n_u = int(math.ceil(max(np.linalg.norm(corners[1] - corners[0]),
                                np.linalg.norm(corners[2] - corners[3])) / (math.sqrt(2.0) * radius)))
        n_v = int(math.ceil(max(np.linalg.norm(corners[3] - corners[0]),
                                np.linalg.norm(corners[2] - corners[1])) / (math.sqrt(2.0) * radius)))
        out = []
        for i in range(n_u + 1):
            for j in range(n_v + 1):
                if (i in (0, n_u)) and (j in (0, n_v)):
                    continue
                u, v = i / n_u, j / n_v
                out.append([(1 - u) * (1 - v), u * (1 - v), u * v, (1 - u) * v])
        return out
    longest = max(np.linalg.norm(corners[s] - corners[s - 1]) for s in range(3))
    # The farthest point of a triangle from its corners is at most its longest side / √3.
    n = int(math.ceil(longest / (math.sqrt(3.0) * radius)))
    return [[i / n, j / n, (n - i - j) / n] for i in range(n + 1) for j in range(n + 1 - i)
            if max(i, j, n - i - j) < n]


def _point_triangle_distance(p, tri):
    """(P, T) distances from points to triangles (vectorised, host)."""
    a, b, c = (tri[None, :, k, :] for k in range(3))
    q = p[:, None, :]
    n = np.cross(b - a, c - a)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    d_plane = np.sum((q - a) * n, axis=-1)
    foot = q - d_plane[..., None] * n
    inside = np.ones(d_plane.shape, bool)
    for u, v in ((a, b), (b, c), (c, a)):
        inside &= np.sum(np.cross(v - u, foot - u) * n, axis=-1) >= 0.0
    best = np.where(inside, np.abs(d_plane), np.inf)
    for u, v in ((a, b), (b, c), (c, a)):
        uv = v - u
        s = np.clip(np.sum((q - u) * uv, -1) / np.sum(uv * uv, -1), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(q - (u + s[..., None] * uv), axis=-1))
    return best


def _ray_hits(points, tri, axis, sign):
    """Whether the axis-aligned ray from each point crosses any triangle (vectorised, host)."""
    i, j = [k for k in range(3) if k != axis]
    a, b, c = (tri[None, :, k, :] for k in range(3))
    q = points[:, None, :]

    def cross2(u, v, w):
        return (v[..., i] - u[..., i]) * (w[..., j] - u[..., j]) - (v[..., j] - u[..., j]) * (w[..., i] - u[..., i])

    area = cross2(a, b, c)
    safe = np.where(area != 0.0, area, 1.0)
    la, lb, lc = cross2(q, b, c) / safe, cross2(a, q, c) / safe, cross2(a, b, q) / safe
    tol = -1e-12
    inside = (area != 0.0) & (la >= tol) & (lb >= tol) & (lc >= tol)
    hit_at = la * a[..., axis] + lb * b[..., axis] + lc * c[..., axis]
    ahead = sign * (hit_at - q[..., axis]) > 0
    return np.any(inside & ahead, axis=1)
