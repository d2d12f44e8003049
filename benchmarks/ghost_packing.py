"""What packing each link's ghosts saves in 3D: the time per step with the mirrored pairs packed
to the neighbours whose image lies inside the support (``jaxfsi.sph.pairs.mirror_slots``, the
default in 3D) against every neighbour slot, on the same built scene.

Both programs are compiled first, then their chunks of ``--steps`` steps run alternately, packed,
full, packed, … ``--repeats`` times from the same state, so both see the same load; the figures
are medians of the process's CPU time per step (all threads) and of the wall time. The packing
leaves out only triples whose kernel weight is exactly zero: the pressure and positions after one
step from the same state are compared too (round-off).

    python benchmarks/ghost_packing.py          # about 5 minutes on 2 cores

Writes ``benchmarks/results/ghost_packing.json`` and prints a table.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import jax
import numpy as np

import jaxfsi as jf
from jaxfsi.sph import pairs, stage
from jaxfsi.step import step

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fluid_throughput import machine  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"


def scenes():
    """(name, scene): a channel's faces, a coupled column's convex edges, and a tank's corners."""
    return [
        ("piston_bore 3D, 0.1 m channel", jf.scenes.piston_bore(dim=3, breadth=0.1, dx=0.02, depth=0.1,
                                                                  water_length=0.6, length=1.5, hold_until=0.3,
                                                                  stop_at=0.4)),
        ("retaining_column 3D (coupled)", jf.scenes.retaining_column(dim=3)),
        ("dam_break 3D", jf.scenes.dam_break(dim=3, width=0.2, dx=0.0125)),
    ]


def _compiled(physics, model, state, packed: bool):
    """The step compiled with the ghosts packed or on every neighbour slot (the stage reads
    ``mirror_slots`` when it is traced)."""
    stage.mirror_slots = pairs.mirror_slots if packed else (lambda dim, ppe_slots: None)
    try:
        t0 = time.perf_counter()
        compiled = jax.jit(lambda s: step(physics, model, s)).lower(state).compile()
        return compiled, time.perf_counter() - t0
    finally:
        stage.mirror_slots = pairs.mirror_slots


def _chunk(f, state, n):
    t_cpu, t_wall = time.process_time(), time.perf_counter()
    for _ in range(n):
        state = f(state)
    jax.block_until_ready(state)
    return (time.process_time() - t_cpu) / n, (time.perf_counter() - t_wall) / n


def measure(name, scene, steps: int, repeats: int, warm: int):
    physics, model, state = jf.build(scene)
    runs = {k: _compiled(physics, model, state, k == "packed") for k in ("packed", "full")}
    for _ in range(warm):
        state = runs["full"][0](state)
    cpu = {k: [] for k in runs}
    wall = {k: [] for k in runs}
    for _ in range(repeats):
        for k, (f, _) in runs.items():
            c, w = _chunk(f, state, steps)
            cpu[k].append(c)
            wall[k].append(w)
    a, b = runs["packed"][0](state), runs["full"][0](state)
    p_scale = float(np.max(np.abs(np.asarray(b.fluid.p))))
    row = {
        "scene": name, "particles": int(physics.fluid.n_particles),
        "wall_links": int(physics.fluid.wall_links), "ppe_slots": int(physics.fluid.ppe_slots),
        "ghost_slots": pairs.mirror_slots(3, physics.fluid.ppe_slots),
        "errors": int(a.errors) | int(b.errors),
        "ms_per_step_cpu": {k: 1e3 * statistics.median(v) for k, v in cpu.items()},
        "ms_per_step_wall": {k: 1e3 * statistics.median(v) for k, v in wall.items()},
        "compile_s": {k: c for k, (_, c) in runs.items()},
        "max_dp_rel": float(np.max(np.abs(np.asarray(a.fluid.p - b.fluid.p)))) / max(p_scale, 1e-300),
        "max_dx_m": float(np.max(np.abs(np.asarray(a.fluid.x - b.fluid.x)))),
    }
    row["full_over_packed_cpu"] = row["ms_per_step_cpu"]["full"] / row["ms_per_step_cpu"]["packed"]
    return row


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=10, help="steps per timed chunk")
    p.add_argument("--repeats", type=int, default=5, help="alternating chunks per variant (median)")
    p.add_argument("--warm", type=int, default=40, help="steps run before timing (the flow starts)")
    args = p.parse_args(argv)
    rows = []
    for name, scene in scenes():
        row = measure(name, scene, args.steps, args.repeats, args.warm)
        rows.append(row)
        print(f"{name:34s} {row['particles']:6d} particles  packed {row['ms_per_step_cpu']['packed']:7.1f}  "
              f"full {row['ms_per_step_cpu']['full']:7.1f} ms CPU/step  ({row['full_over_packed_cpu']:.2f}x)  "
              f"|dp|/max p {row['max_dp_rel']:.1e}  errors {row['errors']}", flush=True)
    out = {"machine": machine(), "steps": args.steps, "repeats": args.repeats, "rows": rows}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "ghost_packing.json").write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
