"""Member surfaces of a 2D frame that breaks while coupled to the fluid (jaxfsi.coupling.pieces2d)."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
import pytest
import shapely
from coupled_testing import inside_members
from shapely.geometry import LineString

import jaxfsi as jf
from jaxfsi.coupling import energy as coupling_energy
from jaxfsi.coupling import stage as coupling_stage
from jaxfsi.coupling.build import coupled_walls
from jaxfsi.frame import spec as fs
from jaxfsi.scenes import retaining_column
from jaxfsi.sph import stage as fluid_stage
from jaxfsi.step import step

def _breakable(scene, sigma_y, *, contact=True):
    """The scene's frame made of a material that breaks at yield ``sigma_y`` (Pa), with floor
    contact, and room for the candidates of a joint's co-located pieces."""
    mat = dataclasses.replace(scene.frame.materials[0], sigma_y=sigma_y, fracture=fs.Fracture())
    frame = dataclasses.replace(scene.frame, materials=(mat,))
    if contact:
        floor = fs.HalfPlane(point=(0.0, 0.0), normal=(0.0, 1.0))
        frame = dataclasses.replace(frame, contact=fs.Contact(walls=(floor,), restitution=0.15, friction=0.3,
                                                              particle_diameter=0.02))
    return scene.replace(frame=frame, numerics=dataclasses.replace(scene.numerics, candidate_capacity=16))


def _lines(segments):
    return shapely.unary_union([LineString(s) for s in segments])


def _acting_segments(walls):
    x, seg, on = (np.asarray(a) for a in (walls.vertices, walls.segments, walls.segment_on))
    return [(tuple(x[a]), tuple(x[b])) for (a, b), o in zip(seg, on) if o]


def _turn_set(points, t_in, t_out):
    cross = t_in[:, 0] * t_out[:, 1] - t_in[:, 1] * t_out[:, 0]
    return {tuple(np.round(p, 9)) + (bool(c > 0),) for p, c in zip(points, cross) if abs(c) > 1e-9}


def _turns(walls):
    """(x, y, left turn) of every acting corner that is not flat."""
    x, seg = np.asarray(walls.vertices), np.asarray(walls.segments)
    seg_in, seg_out = np.asarray(walls.seg_in), np.asarray(walls.seg_out)
    v = np.nonzero((seg_in >= 0) & (seg_out >= 0))[0]
    t_in = x[seg[seg_in[v], 1]] - x[seg[seg_in[v], 0]]
    t_out = x[seg[seg_out[v], 1]] - x[seg[seg_out[v], 0]]
    return _turn_set(x[v], t_in / np.linalg.norm(t_in, axis=1)[:, None],
                     t_out / np.linalg.norm(t_out, axis=1)[:, None])


def _turns_of(polylines):
    out = set()
    for p in polylines:
        x = np.asarray(p.vertices)
        inner = range(len(x)) if p.closed else range(1, len(x) - 1)
        idx = np.array(list(inner))
        t_in = x[idx] - x[idx - 1]
        t_out = x[(idx + 1) % len(x)] - x[idx]
        out |= _turn_set(x[idx], t_in / np.linalg.norm(t_in, axis=1)[:, None],
                         t_out / np.linalg.norm(t_out, axis=1)[:, None])
    return out


def test_intact_breakable_surfaces_are_the_union_outline():
    """An intact frame that can break shows the fluid exactly today's union outline: the acting
    pieces cover the same lines as ``surface2d``'s polylines (symmetric difference of zero
    length, to 1e-9 m), and they turn (concave or convex) at the same vertices as the union
    outline does, to 1e-9 m (the union keeps some flat vertices, which act as no corner).
    Checked for a column on the floor, and for the same with a beam at its top (an L-joint)."""
    column = retaining_column(dx=0.02, members=2)
    frame = column.frame  # the column with a beam to the right at its top: an L-joint
    l_frame = dataclasses.replace(frame, nodes=frame.nodes + ((0.34, frame.nodes[-1][1]),),
                                  members=frame.members + (fs.Member(len(frame.nodes) - 1, len(frame.nodes)),))
    l_scene = column.replace(frame=l_frame)
    for scene in (column, l_scene):
        _, today = coupled_walls(scene, 0.05)
        physics, model, state = jf.build(_breakable(scene, 1e9, contact=False))
        acting = _acting_segments(state.walls)
        old = [seg for p in today.polylines for seg in zip(p.vertices, p.vertices[1:] + ((p.vertices[0],) if p.closed else ()))]
        assert _lines(acting).symmetric_difference(_lines(old)).length < 1e-9
        assert _turns(state.walls) == _turns_of(today.polylines)


def _first_pass_loads(physics, model, state):
    """One fluid pass from ``state`` and its reaction as nodal loads on the frame, with the
    per-feature wall forces and moments it came from."""
    nbrs, _ = fluid_stage.update_neighbours(physics, state)
    out = fluid_stage.fluid_step(physics, model, state, nbrs)
    return coupling_stage.frame_load(physics, model, state, out.loads), out.loads.force, out.loads.moment


def test_column_base_breaks_in_still_water():
    """A cantilever column (one member, two elements, ρ = 500, E = 1e9) holding still water 0.2 m
    deep, of a timber that breaks at yield σy = 3.5e4 Pa (M_p = 14 N·m/m against the water's
    ρgH³/6 = 13 N·m/m and the start's overshoot): its base breaks within the first steps, and the
    water pushes the freed column over. Asserted over 25 steps (0.025 s; the single pass below
    had blown up by the eighth): the base end broke and re-linked to a spare node; the floor
    under the foot acts again and the column's foot face acts; the surface follows the freed
    column (every member vertex at its node's eq. (24) place, 1e-12 m); no NaN; no particle
    inside a member's current rectangle or below the floor; the nodal loads of a fluid pass sum
    to the member features' forces and moments to 1e-12 relative on the first three steps after
    the break and every tenth (each link's force goes to one element: exact up to round-off);
    and the energy of fluid and frame never above its start (no prescribed motion here) by more
    than 0.5 % of the releasable energy, the water's potential P_f(0) = 39.2 J/m.

    Three fluid passes per step (``CouplingSpec.iterations``): the freed column's added-mass
    ratio ρ_f H/(ρ_s d) is 10, and the single CSS pass is unstable for it (measured: the
    column's kinetic energy alternates 3 ↔ 67 J/m from step to step and E − E(0) reaches
    +36.8 J/m, 94 % of P_f(0), by 0.04 s; two passes end in NaN). With three passes the peak is
    +0.00037 J/m (0.001 %). Before the wall model's concave cuts (``walls.ierp.features``) it was
    +0.31 J/m (0.78 %), and not the coupling's: the same outline as fixed walls, with no frame,
    made a jet at the column's foot (+1.1 J/m within six steps), the floor piece behind the
    column running on past its concave end under the column to the water side and mirroring a
    second floor there (Σ V W = 1.18 to 1.25 n₀ along the wet floor)."""
    scene = _breakable(retaining_column(dx=0.02, E=1e9, rho=500.0, members=1, dt=1e-3), 3.5e4)
    scene = scene.replace(coupling=jf.CouplingSpec(iterations=3))
    physics, model, state = jf.build(scene)
    one = jax.jit(lambda s: step(physics, model, s))
    # With several passes the frame steps under the relaxed load, not the last pass's reaction
    # (they agree only at the fixed point), so the transfer's balance is checked on a pass of
    # its own: the fluid step at tⁿ and the nodal loads it makes.
    first_pass = jax.jit(lambda s: _first_pass_loads(physics, model, s))
    releasable = float(state.energy.potential)
    peak, since_break = -np.inf, 0
    for k in range(25):
        before = state
        state = one(state)
        assert not np.any(np.isnan(np.asarray(state.fluid.x)))
        peak = max(peak, float(coupling_energy.excess(physics, model, state)))
        walls, fr = before.walls, state.frame
        since_break += bool(np.asarray(before.frame.broken)[0, 0])
        if since_break in (1, 2, 3) or (since_break and k % 10 == 9):
            load, wall_force, wall_moment = (np.asarray(a) for a in first_pass(before))
            member = np.concatenate([np.asarray(before.coupling.segment_element) >= 0,
                                     np.asarray(before.coupling.vertex_node) >= 0])
            force = wall_force[member]
            x = np.asarray(walls.vertices)
            origin = np.concatenate([x[np.asarray(walls.segments[:, 0])], x])[member]
            moment = wall_moment[member] + origin[:, 0] * force[:, 1] - origin[:, 1] * force[:, 0]
            xn = np.asarray(before.frame.x)
            np.testing.assert_allclose(load[:, :2].sum(0), force.sum(0), rtol=0, atol=1e-12 * np.abs(force).sum())
            m = np.sum(xn[:, 0] * load[:, 1] - xn[:, 1] * load[:, 0] + load[:, 2])
            assert abs(m - moment.sum()) <= 1e-12 * np.sum(np.abs(moment))
        # no particle inside a member or below the floor
        xf = np.asarray(state.fluid.x)[np.asarray(state.fluid.mask)]
        assert xf[:, 1].min() > -1e-9
        inside = inside_members(xf, np.asarray(fr.x), np.asarray(fr.conn)[:2], 0.02, 1e-3)
        assert not np.any(inside), (k, xf[inside])
    fr = state.frame
    assert bool(np.asarray(fr.broken)[0, 0]) and int(np.asarray(fr.conn)[0, 0]) >= 3  # a spare node
    on = np.asarray(state.walls.segment_on)
    x, seg = np.asarray(state.walls.vertices), np.asarray(state.walls.segments)
    element = np.asarray(state.coupling.segment_element)
    floor_pieces = [s for s in range(len(on)) if element[s] < 0 and np.allclose(x[seg[s], 1], 0.0)]
    assert all(on[s] for s in floor_pieces)  # the floor under the foot acts again
    # the surface follows the freed column: each member vertex at eq. (24)'s place
    node = np.asarray(state.coupling.vertex_node)
    off = np.asarray(state.coupling.vertex_offset)
    rot = np.asarray(fr.rot)
    attached = node >= 0
    c, s = np.cos(rot[node[attached]]), np.sin(rot[node[attached]])
    expected = np.asarray(fr.x)[node[attached], :2] + np.stack(
        [c * off[attached, 0] - s * off[attached, 1], s * off[attached, 0] + c * off[attached, 1]], 1)
    np.testing.assert_allclose(x[attached], expected, atol=1e-12)
    assert np.all(np.isin(node[attached], np.asarray(fr.conn)[:2].reshape(-1)))
    moved = np.abs(np.asarray(fr.x)[np.asarray(fr.conn)[0, 0], 0] - 0.22)
    assert moved > 1e-3  # the freed foot slid
    assert peak <= 0.005 * releasable, (peak, releasable)


def test_frames_that_cannot_break_trace_no_switching(monkeypatch):
    """The surfaces' switching stage is traced only for a frame with a material that breaks."""
    calls = []

    def refuse(state):
        calls.append(state)
        raise AssertionError("switching traced")

    monkeypatch.setattr(coupling_stage, "follow_joints", refuse)
    physics, model, state = jf.build(retaining_column(dx=0.04))
    assert state.coupling.switches is None and state.walls.segment_on is None
    jax.eval_shape(lambda s: step(physics, model, s), state)
    physics, model, state = jf.build(_breakable(retaining_column(dx=0.04), 1e9))
    with pytest.raises(AssertionError, match="switching traced"):
        jax.eval_shape(lambda s: step(physics, model, s), state)
