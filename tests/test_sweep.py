"""Batched sweeps (``jf.sweep``): one compiled program for many members, equal to the members run
one by one, refusing what cannot be batched, reporting failures per member, sharded over devices
and spread over processes."""

import json
import os
import socket
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest

import jaxfsi as jf
from jaxfsi.probes import evaluate
from jaxfsi.run import _run_chunk


def _one_by_one(scene_fn, result, members):
    """``members`` of a sweep each run alone as ``jf.run`` runs a scene: its own build (its own
    capacities) at the sweep's step, chunks of ``steps_per_frame`` by ``jaxfsi.run._run_chunk``,
    which re-allocates overflowed neighbour lists and capacities and re-runs the chunk, the last
    chunk shorter. One compile serves all: the members share every static field, and their
    states are given the first member's tree structure (each build's neighbour list carries its
    own, equivalent update function, which would otherwise make every member compile anew)."""
    steps, per_frame = result.timing["steps"], result.timing["steps_per_frame"]
    compiled, out, structure = {}, {}, None
    for i in members:
        scene = scene_fn(**result.params[i]).replace(dt=result.timing["dt"])
        physics, model, state = jf.build(scene)
        structure = structure or jax.tree_util.tree_structure(state)
        state = jax.tree_util.tree_unflatten(structure, jax.tree_util.tree_leaves(state))
        rows, done = [evaluate(scene.probes, physics, model, state)], 0
        while done < steps:
            n = min(per_frame, steps - done)
            state, _, _, physics = _run_chunk(physics, model, state, per_frame, compiled, 5, n)
            done += n
            rows.append(evaluate(scene.probes, physics, model, state))
        assert len(rows) == len(result.series["t"])
        out[i] = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
    return out


def test_sweep_refuses_what_changes_shapes_or_switches():
    """dx changes the particle count (a static size); plasticity switches code paths: both are
    refused with a sentence naming the member, and nothing runs."""
    with pytest.raises(ValueError, match=r"dx.*n_particles: 225 != 900.*cannot be batched"):
        jf.sweep(jf.scenes.hydrostatic, {"dx": [0.02, 0.01]}, progress=False)
    with pytest.raises(ValueError, match=r"plasticity.*static configuration.*physics\.frame\.plasticity"):
        jf.sweep(jf.scenes.cantilever, {"plasticity": [False, True]}, progress=False)
    with pytest.raises(ValueError, match=r"grid\['E'\] has no values"):
        jf.sweep(jf.scenes.cantilever, {"E": []}, progress=False)
    with pytest.raises(ValueError, match="differ in length"):
        jf.sweep(jf.scenes.cantilever, {"E": [1e11, 2e11], "rho": [7850.0]}, product=False,
                 progress=False)


def _tilted_tank(g, tilt):
    """Water in a small tank under the swept gravity ``(tilt, g)``: a tilt sets it sloshing, so
    the members' particles move apart (a scene built by the user, wrapped)."""
    scene = jf.scenes.hydrostatic(depth=0.1, width=0.1, dx=0.02)
    return scene.replace(gravity=(tilt, g), dt=1.0e-3)


def test_a_sweep_of_16_equals_its_members_alone_and_a_failing_member_spoils_none():
    """17 members over 50 steps: 16 sloshing tanks (4 gravities × 4 tilts) and one whose gravity
    (−1e7 m/s²) throws its particles through the floor within a step. That member reports the
    error; each of the 16 others equals its run alone to 1e-10 (vmap may reorder the sums of a
    member's neighbours, nothing more: the members share no reduction)."""
    healthy = [(g, tilt) for g in (-9.81, -7.0, -5.0, -3.0) for tilt in (0.0, 0.5, 1.0, 2.0)]
    grid = {"g": [g for g, _ in healthy] + [-1.0e7], "tilt": [t for _, t in healthy] + [0.0]}
    result = jf.sweep(_tilted_tank, grid, product=False, t_end=0.05, save_dt=0.025, progress=False)
    assert result.failed == [16]
    assert result.summary[16]["errors"]
    assert not any(s["rerun_alone"] for s in result.summary[:16])  # the batch's own series
    singles = _one_by_one(_tilted_tank, result, range(16))
    assert np.ptp([singles[i]["peak_speed"][-1] for i in range(16)]) > 0.01  # the members differ
    for i in range(16):
        for name in ("p_bottom", "peak_speed", "kinetic_energy"):
            np.testing.assert_allclose(result.series[name][i], singles[i][name], rtol=1e-10,
                                       atol=1e-12, err_msg=f"member {i} {result.params[i]}: {name}")


def _bore(peak_velocity):
    return jf.scenes.piston_bore(dx=0.05, peak_velocity=peak_velocity)


def test_a_batch_that_overflows_grows_its_lists_and_goes_on_together():
    """Piston bores at 1 and 4 m/s (240 particles, 83 steps to 0.1 s): the water the pistons
    push together overflows the neighbour lists sized at the start. The batch grows them for
    both members and re-runs the chunk, as ``jf.run`` does for one run, instead of finishing a
    run whose members must then each be re-run alone; both equal their runs alone to 1e-10."""
    result = jf.sweep(_bore, {"peak_velocity": [1.0, 4.0]}, t_end=0.1, save_dt=0.05, progress=False)
    assert result.timing["reallocations"] >= 1
    assert result.failed == [] and not any(s["rerun_alone"] for s in result.summary)
    singles = _one_by_one(_bore, result, (0, 1))
    for i in (0, 1):
        for name in ("kinetic_energy", "peak_speed"):
            np.testing.assert_allclose(result.series[name][i], singles[i][name], rtol=1e-10, atol=1e-12,
                                       err_msg=f"member {i}: {name}")


_SHARDED = textwrap.dedent("""
    import json, sys
    import jax, numpy as np, jaxfsi as jf
    grid = {"E": [1e11, 2e11, 3e11], "case": ["free_vibration"]}
    both = jf.sweep(jf.scenes.cantilever, grid, progress=False)
    one = jf.sweep(jf.scenes.cantilever, grid, progress=False, devices=jax.local_devices()[:1])
    print(json.dumps({"devices": both.timing["devices"], "one": one.timing["devices"],
                      "diff": float(np.max(np.abs(both.series["tip_dy"] - one.series["tip_dy"]))),
                      "scale": float(np.max(np.abs(one.series["tip_dy"])))}))
""")


def test_sweep_is_sharded_over_local_devices():
    """Two host devices (the flag must be set before jax starts, hence a subprocess): the batch
    of 3 (padded to 4) split over both gives the one-device answer. A frame's Newton solve has no
    reduction across members, so the bound is round-off of the padded layout: 1e-12."""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    out = subprocess.run([sys.executable, "-c", _SHARDED], env=env, capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["devices"] == 2 and got["one"] == 1
    assert got["diff"] <= 1e-12 * got["scale"]


_WORKER = textwrap.dedent("""
    import json, sys
    import jax
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(coordinator_address=sys.argv[1], num_processes=2,
                               process_id=int(sys.argv[2]))
    import jaxfsi as jf
    result = jf.sweep(jf.scenes.cantilever, {"E": [1e11, 2e11, 3e11], "case": ["free_vibration"]},
                      progress=False)
    print(json.dumps({"processes": result.timing["processes"],
                      "tip": result.series["tip_dy"].tolist()}))
""")


def test_sweep_spreads_over_processes():
    """Two local processes under ``jax.distributed`` (CPU collectives by gloo): each runs its
    share of the members, and both return every member, equal to one process's sweep."""
    with socket.socket() as s:
        s.bind(("localhost", 0))
        port = s.getsockname()[1]
    procs = [subprocess.Popen([sys.executable, "-c", _WORKER, f"localhost:{port}", str(rank)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for rank in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    for p, (stdout, stderr) in zip(procs, outs):
        assert p.returncode == 0, stderr[-2000:]
    got = [json.loads(stdout.strip().splitlines()[-1]) for stdout, _ in outs]
    alone = jf.sweep(jf.scenes.cantilever, {"E": [1e11, 2e11, 3e11], "case": ["free_vibration"]},
                     progress=False)
    for g in got:
        assert g["processes"] == 2
        np.testing.assert_allclose(np.asarray(g["tip"]), alone.series["tip_dy"], rtol=1e-12,
                                   atol=1e-12 * np.max(np.abs(alone.series["tip_dy"])))
