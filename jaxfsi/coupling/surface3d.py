"""Host-side member surfaces of a 3D frame as closed IERP meshes (paper §4(1), eq. (24)).

A member's surface is the prism its section sweeps along its axis: a box for a ``Rectangle``
(``d`` along the member's local y, ``b`` along local z), a regular polygonal prism for a
``Circle`` (of the circle's area, so that it displaces as much water). Its vertices form one ring
of the section around every node of the member, so that the surface bends with the member, and
each vertex follows the node of its ring by eq. (24) with the node's rotation. Members that
continue one another in a straight line (the same section and local axes, meeting at a node no
other member touches) make one prism with a ring at the shared node; a free end is closed by a
cap (a quad, or a fan of triangles round the end node for a polygon).

Members of one ``Rectangle`` section that meet at right angles along their local axes (an L, a
T, a building's corner) meet in a joint block: the section's box round the joint node, whose
vertices follow that node. Each member's prism starts at the block's face (its ring there is
the face's corners, following the joint node); that face and the member's end face are both
dropped and their vertices merged, so that every connected piece of the frame is one closed,
2-manifold mesh of the union of its prisms and blocks. The block's faces load the element of
the lowest-numbered member at the joint that ends there (any element would balance: the
transfer passes the full moment). Other joints are refused naming the node and members.

A box run whose supported end node stands on a fixed wall's quad face (its axis along the
face's normal: a column on the floor) is spliced into that wall's mesh, so that the fluid sees
one surface: the face is replaced by the four quads between its sides and the foot's, the foot's
cap is dropped and the foot's vertices stay fixed (they stand on the support), and the foot's
edges are concave edges between the floor and the column. A foot side lying on a side of the
face seals the column to the wall beyond it (a column spanning a tank's breadth): its faces in
that wall's plane are dropped and the wall is re-made as fans of triangles round the column's
edge, whose vertices follow the column.
Several feet on one rectangular face cut it into a grid of quads along its sides and the feet's
(the walls beyond its sides take the cut points into fans of triangles).

Faces are numbered as ``walls.mesh.MeshTopology`` numbers them (the fixed walls' first); each
member face belongs to the element whose two nodes carry its rings (a cap: the end element), and
its load, and that of the edges and vertices whose faces are all the member's, goes to that
element's nodes; a feature shared with a fixed wall passes the member its part
(``coupling.transfer``). A Circle column standing on a wall is refused.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..frame.spec import Circle, FrameSpec, GeneralSection, Rectangle
from ..scene import Mesh

#: Sides of the prism that stands for a ``Circle`` section.
CIRCLE_SIDES = 8

#: Relative tolerance of "collinear" and "the same local axes" when joining members.
ALIGN = 1.0e-9


@dataclasses.dataclass(frozen=True)
class MemberSurfaces:
    """The walls a coupled 3D scene's fluid sees, and how they follow the frame.

    Attributes:
        meshes: every wall, the fixed ones first (with the pieces standing on them spliced in),
            then one closed mesh per free-standing piece of the frame (straight runs joined by
            joint blocks; faces counter-clockwise seen from the fluid outside them).
        vertex_node: (V,) the frame node each vertex follows, −1 for fixed vertices (in
            ``MeshTopology``'s vertex order).
        vertex_offset: (V, 3) X⁰_M − X⁰_B, the vertex's reference offset from its node (m).
        segment_element: (F,) the element whose nodes receive a face's load, −1 for fixed walls
            (in ``MeshTopology``'s face order; named as in 2D, where the polygons are segments).
        solids: the members' prisms (trimmed at their joint blocks) and the blocks as convex
            half-space sets ``(normals (k, 3), offsets (k,))``,
            a point being inside one when ``normals @ x < offsets``, to carve the initial fluid.
        thinnest: the smallest section extent of a member (m).
        element_width: (elements,) ones: in 3D the fluid's loads are forces, not per unit depth.
        switches: None: a 3D member's surface is not split at a fracture yet (see
            ``coupling.pieces2d`` for 2D).
    """

    meshes: tuple[Mesh, ...]
    vertex_node: np.ndarray
    vertex_offset: np.ndarray
    segment_element: np.ndarray
    solids: tuple[tuple[np.ndarray, np.ndarray], ...]
    thinnest: float
    element_width: np.ndarray
    switches: None = None


def section_outline(section, index: int) -> np.ndarray:
    """The section's outline (k, 2) in the member's local (y, z) plane, counter-clockwise about
    local x (m)."""
    if isinstance(section, Rectangle):
        y, z = 0.5 * section.d, 0.5 * section.b
        return np.array([[-y, -z], [y, -z], [y, z], [-y, z]])
    if isinstance(section, Circle):
        n = CIRCLE_SIDES
        # circumradius of the regular n-gon of the circle's area
        radius = 0.5 * section.diameter * math.sqrt(2.0 * math.pi / (n * math.sin(2.0 * math.pi / n)))
        angle = 2.0 * math.pi * (np.arange(n) + 0.5) / n
        return radius * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    if isinstance(section, GeneralSection):
        raise ValueError(
            f"frame.sections[{index}] is a GeneralSection, which has no outline for the fluid to "
            "see; give the wetted members a Rectangle or Circle section")
    raise ValueError(f"frame.sections[{index}]: {section!r} is not a Rectangle or Circle")


def _member_chain(m_index, conn, member_of):
    """The member's nodes in order from a to b and its elements between them."""
    elements = np.flatnonzero(member_of == m_index)
    nodes = [int(conn[elements[0], 0])] + [int(conn[e, 1]) for e in elements]
    return nodes, [int(e) for e in elements]


def _continues(spec, frames, conn, member_of, m, k, node, nodes):
    """Whether member k continues member m straight through ``node`` (same section and axes)."""
    if spec.members[m].section != spec.members[k].section:
        return False
    fm, fk = frames[np.flatnonzero(member_of == m)[0]], frames[np.flatnonzero(member_of == k)[0]]
    if abs(abs(fm[0] @ fk[0]) - 1.0) > ALIGN or abs(abs(fm[1] @ fk[1]) - 1.0) > ALIGN:
        return False
    other = [n for n in _member_chain(k, conn, member_of)[0] if n != node]
    return np.linalg.norm(np.cross(nodes[other[0]] - nodes[node], fm[0])) <= ALIGN * np.linalg.norm(
        nodes[other[0]] - nodes[node])


@dataclasses.dataclass(frozen=True)
class _Joint:
    """The block of a joint: a box of the members' section round the joint node.

    Attributes:
        axes: (3, 3) the block's unit axes (rows): the members' directions, completed to an
            orthonormal set.
        half: (3,) its half-extents along them (m).
        element: the element that receives the load on the block's faces (the first member's
            element at the joint; any would do, since the transfer passes the full moment).
    """

    axes: np.ndarray
    half: np.ndarray
    element: int

    def depth(self, direction):
        """The half-extent along a unit direction parallel to one of the axes (m)."""
        return float(self.half @ np.abs(self.axes @ direction))


def _end_element(m, node, conn, member_of):
    """The element of member m that ends at ``node``, and the node at its other end."""
    for e in np.flatnonzero(member_of == m):
        if node in conn[e]:
            return int(e), int(conn[e, 1] if conn[e, 0] == node else conn[e, 0])
    raise AssertionError(f"member {m} does not end at node {node}")


def _joint(spec, nodes, conn, member_of, frames, node, ms) -> _Joint:
    """The block of the joint of members ``ms`` at ``node``, or a ValueError naming them where
    the joint is not one of a single Rectangle section meeting at right angles along the
    members' local axes."""
    def refuse(why):
        raise ValueError(
            f"frame: members {ms} meet at node {node} in a joint (L, T or cross) {why}; the fluid "
            "surface of a 3D joint is built only for members of one Rectangle section meeting at "
            "right angles, their sections' sides along the other members' axes")

    sections = {spec.members[m].section for m in ms}
    if len(sections) > 1:
        refuse("of different sections")
    section = spec.sections[sections.pop()]
    if not isinstance(section, Rectangle):
        refuse(f"of a {type(section).__name__} section")
    axes, directions, ends = [], [], []
    for m in ms:
        e, other = _end_element(m, node, conn, member_of)
        u = (nodes[other] - nodes[node]) / np.linalg.norm(nodes[other] - nodes[node])
        if any(u @ d > 1.0 - ALIGN for d in directions):
            refuse("with two of them leaving it the same way")
        directions.append(u)
        ends.append(e)
        if not any(abs(abs(u @ a) - 1.0) <= ALIGN for a in axes):
            if any(abs(u @ a) > ALIGN for a in axes):
                refuse("at an angle other than 90°")
            axes.append(u)
    if len(axes) < 2:
        refuse("in one line but with their sections turned differently")
    if len(axes) == 2:
        axes.append(np.cross(axes[0], axes[1]))
    axes = np.array(axes)
    half = np.full(3, np.nan)
    for e in ends:
        for local, extent in ((frames[e][1], 0.5 * section.d), (frames[e][2], 0.5 * section.b)):
            p = np.flatnonzero(np.abs(np.abs(axes @ local) - 1.0) <= ALIGN)
            if len(p) != 1:
                refuse("with a section turned off the joint's axes")
            if np.isnan(half[p[0]]):
                half[p[0]] = extent
            elif abs(half[p[0]] - extent) > ALIGN * extent:
                refuse("with sections whose sides do not fit one block (b ≠ d across the joint)")
    return _Joint(axes=axes, half=half, element=ends[int(np.argmin(ms))])


def _runs(spec: FrameSpec, at_node, through):
    """Straight runs of members: lists of (member, reversed) from one end (free, or at a joint)
    to the other, passing only ``through`` nodes (two members continuing each other)."""
    def far(m, node):
        return spec.members[m].b if spec.members[m].a == node else spec.members[m].a

    seen, runs = set(), []
    for start in range(len(spec.members)):
        if start in seen:
            continue
        # walk to one end, then collect the run from there
        m, node = start, spec.members[start].a
        while node in through:
            k = [j for j in at_node[node] if j != m][0]
            if k == start:
                break
            m, node = k, far(k, node)
        run, end = [], node
        while True:
            rev = spec.members[m].b == end
            run.append((m, rev))
            seen.add(m)
            end = far(m, end)
            nxt = [j for j in at_node[end] if j != m] if end in through else []
            if not nxt or nxt[0] in seen:
                break
            m = nxt[0]
        runs.append(run)
    return runs


def _run_ends(run, spec):
    """The run's first and last node."""
    first, last = spec.members[run[0][0]], spec.members[run[-1][0]]
    return (first.b if run[0][1] else first.a), (last.a if run[-1][1] else last.b)


def _prism(run, spec, nodes, conn, member_of, frames, joints):
    """One run's mesh: a ring of the section round every node of the run (at a joint end, on the
    face of the joint's block, following the joint node), side faces between consecutive rings,
    caps at free ends. Returns a dict of its vertices, faces, each vertex's node, each face's
    element, the convex half-space set of every member's prism (trimmed at the blocks), the
    rings' vertex ids, each outline side's faces and the caps' face ids (None at a joint)."""
    chain, elems = [], []
    for m, rev in run:
        ns, es = _member_chain(m, conn, member_of)
        if rev:
            ns, es = ns[::-1], es[::-1]
        chain += ns if not chain else ns[1:]
        elems += es
    m0 = run[0][0]
    sec = spec.members[m0].section
    outline = section_outline(spec.sections[sec], sec)
    frame = frames[np.flatnonzero(member_of == m0)[0]]
    axis = nodes[chain[-1]] - nodes[chain[0]]
    axis = axis / np.linalg.norm(axis)
    y, z = frame[1], np.cross(axis, frame[1])  # local z re-derived so that (axis, y, z) is right-handed
    ring = outline[:, :1] * y + outline[:, 1:] * z  # (k, 3) offsets from the node
    k = len(outline)
    centres = [nodes[n] for n in chain]
    # at a joint the ring stands on the block's face, a block half-extent from the joint node
    trim = [joints[chain[0]].depth(axis) if chain[0] in joints else 0.0,
            joints[chain[-1]].depth(axis) if chain[-1] in joints else 0.0]
    centres[0] = centres[0] + trim[0] * axis
    centres[-1] = centres[-1] - trim[1] * axis
    if (centres[1] - centres[0]) @ axis <= 0.0 or (centres[-1] - centres[-2]) @ axis <= 0.0:
        raise ValueError(f"frame: members {[m for m, _ in run]} end in an element shorter than "
                         "half their joint's block; mesh them into fewer, longer elements")
    vertices = [c + ring for c in centres]
    vertex_node = [np.full(k, n) for n in chain]
    rings = [list(range(r * k, (r + 1) * k)) for r in range(len(chain))]
    faces, face_element, sides = [], [], [[] for _ in range(k)]
    for r, e in enumerate(elems):
        for j in range(k):
            jn = (j + 1) % k
            sides[j].append(len(faces))
            faces.append((r * k + j, r * k + jn, (r + 1) * k + jn, (r + 1) * k + j))
            face_element.append(e)
    last = (len(chain) - 1) * k
    caps = [None, None]
    for end, (node, e) in enumerate(((chain[0], elems[0]), (chain[-1], elems[-1]))):
        if node in joints:
            continue
        caps[end] = len(faces)
        if k == 4:
            faces.append((3, 2, 1, 0) if end == 0 else (last, last + 1, last + 2, last + 3))
            face_element.append(e)
        else:  # a fan round a vertex at the end node
            c = sum(len(v) for v in vertices)
            vertices.append(nodes[node][None])
            vertex_node.append(np.array([node]))
            for j in range(k):
                jn = (j + 1) % k
                faces.append((c, jn, j) if end == 0 else (c, last + j, last + jn))
                face_element.append(e)
    edge_normals = np.array([_outward(outline[j], outline[(j + 1) % k]) for j in range(k)])
    side = edge_normals[:, :1] * y + edge_normals[:, 1:] * z
    solids = []
    for m, _ in run:
        a, b = spec.members[m].a, spec.members[m].b
        # the member's extent along the axis, trimmed to its joints' block faces
        ts = [nodes[n] @ axis + (np.sign((nodes[o] - nodes[n]) @ axis) * joints[n].depth(axis)
                                 if n in joints else 0.0) for n, o in ((a, b), (b, a))]
        offsets = np.einsum("kd,kd->k", side, np.outer(np.ones(k), nodes[spec.members[m].a]) + ring)
        lo, hi = sorted(ts)
        solids.append((np.vstack([side, -axis, axis]), np.concatenate([offsets, [-lo, hi]])))
    return dict(vertices=np.concatenate(vertices), faces=faces, vertex_node=np.concatenate(vertex_node),
                face_element=face_element, solids=solids, rings=rings, sides=sides, caps=caps)


def _block(node, joint, centre, covered):
    """A joint's block: its faces not ``covered`` by a member (directions, unit vectors), each a
    quad counter-clockwise seen from outside, following the joint node; and its half-space set."""
    a, h = joint.axes, joint.half
    vertices, faces = [], []
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        for s in (1.0, -1.0):
            if any(u @ (s * a[i]) > 1.0 - ALIGN for u in covered):
                continue
            quad = [centre + s * h[i] * a[i] + p * h[j] * a[j] + q * h[k] * a[k]
                    for p, q in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
            ids = list(range(len(vertices), len(vertices) + 4))
            if np.cross(quad[2] - quad[0], quad[3] - quad[1]) @ (s * a[i]) < 0.0:
                ids = ids[::-1]
            vertices += quad
            faces.append(tuple(ids))
    solid = (np.vstack([a, -a]), np.concatenate([a @ centre + h, -(a @ centre) + h]))
    return dict(vertices=np.array(vertices).reshape(-1, 3), faces=faces,
                vertex_node=np.full(len(vertices), node), face_element=[joint.element] * len(faces),
                solids=[solid])


def _merged(pieces, tol):
    """One mesh of several pieces, the vertices of one node at one point merged (a member's ring
    on its joint block's face): (vertices, faces, vertex nodes, face elements) and each piece's
    vertex ids in it."""
    verts = np.concatenate([p["vertices"] for p in pieces])
    v_node = np.concatenate([p["vertex_node"] for p in pieces])
    remap = np.full(len(verts), -1)
    count = 0
    for i in range(len(verts)):
        if remap[i] < 0:
            remap[(v_node == v_node[i]) & (np.linalg.norm(verts - verts[i], axis=1) <= tol)] = count
            count += 1
    keep = np.unique(remap, return_index=True)[1]
    base = np.cumsum([0] + [len(p["vertices"]) for p in pieces])
    ids = [remap[base[i]:base[i + 1]] for i in range(len(pieces))]
    faces = [tuple(int(ids[i][v]) for v in f) for i, p in enumerate(pieces) for f in p["faces"]]
    f_elem = [e for p in pieces for e in p["face_element"]]
    return (verts[keep], faces, v_node[keep], f_elem), ids


def _face_under(point, meshes, tol):
    """The fixed face (mesh index, face index, unit normal) whose plane and inside hold
    ``point``, or None."""
    for i, (verts, faces, _, f_elem) in enumerate(meshes):
        for f, face in enumerate(faces):
            if face is None or f_elem[f] >= 0:
                continue
            c = verts[list(face)]
            n = np.cross(c[2] - c[0], c[3 % len(c)] - c[1]) if len(c) == 4 else np.cross(c[1] - c[0], c[2] - c[0])
            n = n / np.linalg.norm(n)
            if abs((point - c[0]) @ n) <= tol and _inside_polygon(point, c, n, tol):
                return i, f, n
    return None


def _foot(node, axis, meshes, tol):
    """Where a supported free end ``node`` (position) stands on a fixed mesh, its member rising
    along ``axis`` (unit, away from it): (mesh index, face index), or None."""
    found = _face_under(node, meshes, tol)
    if found is None:
        return None
    i, f, n = found
    if axis @ n < 1.0 - ALIGN:
        raise ValueError(f"frame: a node at {node.tolist()} stands on a wall face but its member "
                         "does not rise square to it into the fluid; a member may stand on a wall "
                         "only along the wall's normal")
    if len(meshes[i][1][f]) != 4:
        raise ValueError(f"frame: a node at {node.tolist()} stands on a triangular wall face; "
                         "members stand on quad faces only")
    return i, f
def _outward(p, q):
    """Unit outward normal (in the section plane) of the outline side p → q (counter-clockwise)."""
    t = q - p
    n = np.array([t[1], -t[0]])
    return n / np.linalg.norm(n)


#: Relative length below which two points of a surface are the same point.
SNAP = 1.0e-9


def _inside_polygon(p, corners, n, tol):
    """Whether p (in the plane of a convex polygon, normal n) lies inside it or on its sides."""
    return all(np.cross(corners[(k + 1) % len(corners)] - corners[k], p - corners[k]) @ n >= -tol
               for k in range(len(corners)))


def _on_segment(p, a, b, tol):
    ab = b - a
    t = (p - a) @ ab / (ab @ ab)
    return -tol <= t <= 1.0 + tol and np.linalg.norm(a + t * ab - p) <= tol * max(1.0, np.linalg.norm(ab))


def _oriented(tri, verts, normal):
    """The triangle's vertex ids ordered so that its normal is ``normal``'s side; None if it has
    no area."""
    a, b, c = verts[list(tri)]
    n = np.cross(b - a, c - a)
    if np.linalg.norm(n) <= 1e-12 * max(np.linalg.norm(b - a), np.linalg.norm(c - a)) ** 2:
        return None
    return tuple(tri) if n @ normal > 0 else (tri[0], tri[2], tri[1])


def _stand_on(mesh, floor, foot, tol):
    """A fixed mesh, which holds a run already, with the run's foot (its first ring lying in the
    mesh's quad face ``floor``) spliced in: the face is replaced by the four quads between its
    sides and the foot's (so that no face lies under the member and the foot's edges are concave
    edges of one mesh), the foot's cap dropped, the foot ring's vertices fixed (they stand on the
    support). A foot side lying on a side of the face seals the member to the wall face beyond
    that side: the member's faces in that wall's plane are dropped and the wall is re-made as
    fans of triangles round the member's edge, which must reach the wall's top. Dropped faces
    become None (the caller drops them), so that the ids of the faces of other feet hold.

    ``foot``: the run's ``rings`` (vertex ids in the mesh, from the foot), ``sides`` (each
    outline side's face ids) and ``cap`` (the foot cap's face id)."""
    verts, faces, v_node, f_elem = mesh
    rings = foot["rings"]
    if len(rings[0]) != 4:
        raise ValueError("frame: only a box (Rectangle) member can stand on a wall; give a "
                         "Circle column a free end")
    v_node = np.where(np.isin(np.arange(len(v_node)), rings[0]), -1, v_node)
    corner = list(faces[floor])
    normal = np.cross(verts[corner[2]] - verts[corner[0]], verts[corner[3]] - verts[corner[1]])
    normal = normal / np.linalg.norm(normal)
    hole = verts[rings[0]]
    if not all(_inside_polygon(h, verts[corner], normal, tol) for h in hole):
        raise ValueError("frame: a member's foot reaches past the wall face it stands on; stand "
                         "it on one face of the wall")
    shift = min(range(4), key=lambda s: sum(np.linalg.norm(verts[corner[k]] - hole[(k + s) % 4])
                                            for k in range(4)))
    ring0 = [rings[0][(k + shift) % 4] for k in range(4)]  # foot vertex facing floor corner k
    new_faces, new_elem = [], []
    dropped = {floor, foot["cap"]}
    for k in range(4):
        a, b = corner[k], corner[(k + 1) % 4]
        ha, hb = ring0[k], ring0[(k + 1) % 4]
        if _on_segment(verts[ha], verts[a], verts[b], tol) and _on_segment(verts[hb], verts[a], verts[b], tol):
            wall = [w for w, face in enumerate(faces)
                    if face is not None and w != floor and f_elem[w] < 0 and a in face and b in face]
            if len(wall) != 1:
                raise ValueError("frame: a member's foot touches the edge of its wall face where no "
                                 "other face continues the wall; stand it inside the face")
            w = wall[0]
            dropped.add(w)
            wn = np.cross(*(verts[list(faces[w])[i]] - verts[list(faces[w])[0]] for i in (1, 2)))
            tops = [t for t in faces[w] if t not in (a, b)]
            top_a = min(tops, key=lambda t: np.linalg.norm(verts[t] - verts[a]))
            top_b = [t for t in tops if t != top_a][0]
            side = (k + shift) % 4  # the prism's outline side from ha to hb
            dropped.update(foot["sides"][side])
            up_a = [r[side] for r in rings]
            up_b = [r[(side + 1) % 4] for r in rings]
            if not (_on_segment(verts[up_a[-1]], verts[top_a], verts[top_b], tol)
                    and _on_segment(verts[up_b[-1]], verts[top_a], verts[top_b], tol)):
                raise ValueError("frame: a member sealed to a wall must reach the wall's top "
                                 "(the wall's face is split round it); make them equally high")
            fans = [(a, up_a[r], up_a[r + 1]) for r in range(len(rings) - 1)] + [(a, up_a[-1], top_a)]
            fans += [(b, up_b[r + 1], up_b[r]) for r in range(len(rings) - 1)] + [(b, top_b, up_b[-1])]
            for tri in fans:
                tri = _oriented(tri, verts, wn)
                if tri is not None:
                    new_faces.append(tri)
                    new_elem.append(-1)
        else:
            new_faces.append((a, b, hb, ha))
            new_elem.append(-1)
    faces = [None if i in dropped else f for i, f in enumerate(faces)] + new_faces
    return verts, faces, v_node, list(f_elem) + new_elem


def _stand_several(mesh, floor, feet, tol):
    """A fixed mesh, which holds the runs already, with several feet (``_stand_on``'s ``foot``
    dicts) spliced into one rectangular quad face ``floor``: the face is cut along the lines of
    its sides and of every foot's sides into a grid of quads, those under a foot dropped, so that
    each foot's edges are concave edges of one mesh; the walls beyond the face's sides take the
    cut points into their faces (fans of triangles), so that every edge stays between two faces.
    The feet's caps are dropped and their rings fixed; a foot must lie inside the face with its
    sides along the face's."""
    verts, faces, v_node, f_elem = mesh
    corner = list(faces[floor])
    c = verts[corner]
    u, w = c[1] - c[0], c[3] - c[0]
    lu, lw = np.linalg.norm(u), np.linalg.norm(w)
    u, w = u / lu, w / lw
    if abs(u @ w) > ALIGN or np.linalg.norm(c[2] - c[1] - lw * w) > tol:
        raise ValueError("frame: several members stand on one wall face that is not a rectangle; "
                         "give the wall a rectangular face under them")
    rings = [foot["rings"][0] for foot in feet]
    if any(len(r) != 4 for r in rings):
        raise ValueError("frame: only a box (Rectangle) member can stand on a wall; give a "
                         "Circle column a free end")
    coords = [np.stack([(verts[r] - c[0]) @ u, (verts[r] - c[0]) @ w], axis=1) for r in rings]
    for xy in coords:
        sides = np.diff(np.vstack([xy, xy[:1]]), axis=0)
        if not np.all(np.min(np.abs(sides), axis=1) <= tol):
            raise ValueError("frame: a member's foot is turned against the sides of the wall face "
                             "it stands on with other members; turn its section along them")
        if not (np.all(xy > tol) and np.all(xy[:, 0] < lu - tol) and np.all(xy[:, 1] < lw - tol)):
            raise ValueError("frame: a member's foot touches the side of a wall face other members "
                             "stand on too; stand it inside the face")

    def cuts(values, length):
        out = []
        for x in sorted([0.0, length] + list(values)):
            if not out or x - out[-1] > tol:
                out.append(x)
        return out

    su = cuts(np.concatenate([xy[:, 0] for xy in coords]), lu)
    sw = cuts(np.concatenate([xy[:, 1] for xy in coords]), lw)
    known = {(0, 0): corner[0], (len(su) - 1, 0): corner[1], (len(su) - 1, len(sw) - 1): corner[2],
             (0, len(sw) - 1): corner[3]}
    for r, xy in zip(rings, coords):
        for vid, (a, b) in zip(r, xy):
            known[(int(np.argmin(np.abs(np.subtract(su, a)))), int(np.argmin(np.abs(np.subtract(sw, b)))))] = vid
    verts, v_node = list(verts), np.where(np.isin(np.arange(len(v_node)), np.concatenate(rings)), -1, v_node)
    grid = {}
    for i, a in enumerate(su):
        for j, b in enumerate(sw):
            if (i, j) in known:
                grid[i, j] = known[i, j]
            else:
                grid[i, j] = len(verts)
                verts.append(c[0] + a * u + b * w)
    verts = np.array(verts)
    v_node = np.concatenate([v_node, np.full(len(verts) - len(v_node), -1)])
    holes = [(verts[r], np.cross(verts[r[1]] - verts[r[0]], verts[r[2]] - verts[r[1]])) for r in rings]
    new_faces = []
    for i in range(len(su) - 1):
        for j in range(len(sw) - 1):
            centre = c[0] + 0.5 * (su[i] + su[i + 1]) * u + 0.5 * (sw[j] + sw[j + 1]) * w
            if any(_inside_polygon(centre, h, n / np.linalg.norm(n), tol) for h, n in holes):
                continue
            # counter-clockwise about u × w, the face's normal into the fluid
            new_faces.append((grid[i, j], grid[i + 1, j], grid[i + 1, j + 1], grid[i, j + 1]))
    dropped = {floor} | {foot["cap"] for foot in feet}
    # the face's sides, each with its cut points in order from one corner to the next
    border = [[grid[i, 0] for i in range(len(su))], [grid[len(su) - 1, j] for j in range(len(sw))],
              [grid[i, len(sw) - 1] for i in range(len(su))][::-1], [grid[0, j] for j in range(len(sw))][::-1]]
    for line in border:
        a, b = line[0], line[-1]
        beyond = [k for k, face in enumerate(faces) if face is not None and k != floor and f_elem[k] < 0
                  and a in face and b in face]
        if len(line) == 2 or not beyond:
            continue  # no cut on this side, or an open side
        k = beyond[0]
        ring = list(faces[k])
        at = ring.index(b)
        if ring[(at + 1) % len(ring)] != a:
            raise AssertionError("the wall beyond a floor side runs the same way as the floor")
        # insert the cut points between b and a, in the wall's order (b → a)
        ring = ring[:at + 1] + line[-2:0:-1] + ring[at + 1:]
        wn = np.cross(verts[faces[k][1]] - verts[faces[k][0]], verts[faces[k][2]] - verts[faces[k][0]])
        apex = ring[(ring.index(a) + 1) % len(ring)]  # a wall corner off the floor's line
        fan = [(apex, ring[(ring.index(apex) + q) % len(ring)], ring[(ring.index(apex) + q + 1) % len(ring)])
               for q in range(1, len(ring) - 1)]
        dropped.add(k)
        new_faces += [t for t in (_oriented(tri, verts, wn) for tri in fan) if t is not None]
    faces = [None if i in dropped else f for i, f in enumerate(faces)] + new_faces
    return verts, faces, v_node, list(f_elem) + [-1] * len(new_faces)


def _components(runs, spec, joints):
    """The runs grouped by the joints that connect them: lists of run indices."""
    group = list(range(len(runs)))

    def root(i):
        while group[i] != i:
            i = group[i]
        return i

    first_at = {}
    for i, run in enumerate(runs):
        for node in _run_ends(run, spec):
            if node in joints:
                if node in first_at:
                    group[root(i)] = root(first_at[node])
                else:
                    first_at[node] = i
    out: dict[int, list[int]] = {}
    for i in range(len(runs)):
        out.setdefault(root(i), []).append(i)
    return list(out.values())


def member_surfaces(spec: FrameSpec, nodes, conn, member_of, frames,
                    walls: tuple[Mesh, ...]) -> MemberSurfaces:
    """The walls of a coupled 3D scene: the fixed ``walls`` (meshes) with the frame's pieces
    that stand on them spliced in, then one closed mesh per free-standing piece (straight runs
    joined by joint blocks; see the module docstring).

    Args:
        spec: the frame.
        nodes: (nodes, 3) meshed node positions; conn: (elements, 2) element end nodes;
        member_of: (elements,) each element's member; frames: (elements, 3, 3) local axes (rows
            x, y, z), as ``frame.build._mesh`` returns them.
        walls: the scene's fixed (or prescribed-motion) meshes.
    """
    for m in spec.members:
        section_outline(spec.sections[m.section], m.section)
    meshes = [(np.asarray(w.vertices, float), [tuple(f) for f in w.faces], np.full(len(w.vertices), -1),
               [-1] * len(w.faces)) for w in walls]
    supported = {sp.node for sp in spec.supports if any(sp.dofs)}
    scale = max(float(np.max(np.ptp(nodes, axis=0))), 1.0)
    tol = SNAP * scale
    at_node: dict[int, list[int]] = {}
    for k, mem in enumerate(spec.members):
        at_node.setdefault(mem.a, []).append(k)
        at_node.setdefault(mem.b, []).append(k)
    through = {n for n, ms in at_node.items()
               if len(ms) == 2 and _continues(spec, frames, conn, member_of, ms[0], ms[1], n, nodes)}
    joints = {n: _joint(spec, nodes, conn, member_of, frames, n, ms)
              for n, ms in at_node.items() if len(ms) > 1 and n not in through}
    for n in joints:
        if n in supported and _face_under(nodes[n], meshes, tol) is not None:
            raise ValueError(f"frame: the joint at node {n} stands on a wall; stand members on "
                             "walls at their free ends")
    runs = _runs(spec, at_node, through)
    solids, standing = [], {}
    for component in _components(runs, spec, joints):
        pieces, feet = [], []
        for i in component:
            run = runs[i]
            ends = _run_ends(run, spec)
            axis = (nodes[ends[1]] - nodes[ends[0]]) / np.linalg.norm(nodes[ends[1]] - nodes[ends[0]])
            on = [n in supported and n not in joints and _foot(nodes[n], s * axis, meshes, tol) is not None
                  for n, s in zip(ends, (1.0, -1.0))]
            if all(on):
                raise ValueError(f"frame: members {[m for m, _ in run]} stand on walls at both ends; "
                                 "a member may stand on a wall at one end only")
            if on[1]:  # the foot first, so that its ring is the run's first
                run = [(m, not rev) for m, rev in reversed(run)]
            if any(on):
                feet.append((len(pieces), ends[1] if on[1] else ends[0], -axis if on[1] else axis))
            pieces.append(_prism(run, spec, nodes, conn, member_of, frames, joints))
            solids += pieces[-1]["solids"]
        for n in sorted({n for i in component for n in _run_ends(runs[i], spec) if n in joints}):
            covered = [(nodes[o] - nodes[n]) / np.linalg.norm(nodes[o] - nodes[n])
                       for o in (_end_element(m, n, conn, member_of)[1] for m in at_node[n])]
            pieces.append(_block(n, joints[n], nodes[n], covered))
            solids += pieces[-1]["solids"]
        piece_mesh, ids = _merged(pieces, tol)
        if not feet:
            meshes.append(piece_mesh)
            continue
        targets = {_foot(nodes[n], axis, meshes, tol)[0] for _, n, axis in feet}
        if len(targets) > 1:
            raise ValueError(f"frame: one piece of the frame stands on walls.polygons{sorted(targets)}; "
                             "stand a connected frame on one wall mesh")
        w = targets.pop()
        if walls[w].motion is not None:
            raise ValueError(f"frame: a member stands on walls.polygons[{w}], which moves; "
                             "members may stand only on fixed walls")
        verts, faces, v_node, f_elem = meshes[w]
        base, first = len(verts), len(faces) + np.cumsum([0] + [len(p["faces"]) for p in pieces])
        meshes[w] = (np.concatenate([verts, piece_mesh[0]]),
                     faces + [tuple(base + v for v in f) for f in piece_mesh[1]],
                     np.concatenate([v_node, piece_mesh[2]]), f_elem + piece_mesh[3])
        for p, n, axis in feet:
            prism = pieces[p]
            standing.setdefault(w, []).append((n, axis, dict(
                rings=[[base + int(ids[p][v]) for v in r] for r in prism["rings"]],
                sides=[[first[p] + f for f in side] for side in prism["sides"]],
                cap=first[p] + prism["caps"][0])))
    for w, feet in standing.items():
        on_face: dict[int, list[dict]] = {}
        for n, axis, foot in feet:  # the faces as they were before any splice
            on_face.setdefault(_foot(nodes[n], axis, [meshes[w]], tol)[1], []).append(foot)
        for floor, at in on_face.items():
            meshes[w] = (_stand_on(meshes[w], floor, at[0], tol) if len(at) == 1
                         else _stand_several(meshes[w], floor, at, tol))
    meshes = [(v, [f for f in fs if f is not None], n, [e for f, e in zip(fs, es) if f is not None])
              for v, fs, n, es in meshes]
    vertex_node = [m[2] for m in meshes]
    offsets = [np.where((m[2] >= 0)[:, None], m[0] - nodes[np.maximum(m[2], 0)], 0.0) for m in meshes]
    face_element = [np.asarray(m[3], int) for m in meshes]
    motions = [w.motion for w in walls] + [None] * (len(meshes) - len(walls))
    meshes = [Mesh(vertices=tuple(map(tuple, v)), faces=tuple(f), motion=mo)
              for (v, f, _, _), mo in zip(meshes, motions)]
    extents = [np.ptp(section_outline(spec.sections[m.section], m.section), axis=0).min()
               for m in spec.members]
    return MemberSurfaces(
        meshes=tuple(meshes), vertex_node=np.concatenate(vertex_node).astype(np.int32),
        vertex_offset=np.concatenate(offsets), segment_element=np.concatenate(face_element).astype(np.int32),
        solids=tuple(solids), thinnest=float(min(extents)), element_width=np.ones(len(member_of)),
    )


def inside_solids(solids, points: np.ndarray) -> np.ndarray:
    """Which points lie strictly inside a member's prism, for carving the initial fluid."""
    inside = np.zeros(len(points), bool)
    for normals, offsets in solids:
        inside |= np.all(points @ normals.T < offsets, axis=1)
    return inside
