"""Cost of the fluid–structure coupling: one coupled step against the fluid alone plus the frame
alone, and each pass of the iterated coupling.

The scene is ``retaining_column`` (2D, still water against a timber column). "Fluid alone" is the
same fluid with the column's outline as a fixed wall (the same walls, features and anchors), and
"frame alone" the same frame without fluid. Every timing is the median over ``--repeats`` runs of
a compiled chunk of ``--steps`` steps (``jf.simulate`` under ``eqx.filter_jit``), the compile
timed apart from the runs.

    python benchmarks/coupling_cost.py            # dx = 0.005 (1,600 particles), a few minutes

Writes ``benchmarks/results/coupling_cost.json`` and prints a table.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import equinox as eqx
import jax

import jaxfsi as jf
from jaxfsi.build import H_OVER_DX
from jaxfsi.coupling.build import coupled_walls

RESULTS = Path(__file__).resolve().parent / "results"


def _timed(scene, steps: int, repeats: int) -> dict:
    """Compile and run ``steps`` steps ``repeats`` times; ms per step (median) and compile s."""
    physics, model, state = jf.build(scene)
    run = eqx.filter_jit(jf.simulate)
    t0 = time.perf_counter()
    jax.block_until_ready(run(physics, model, state, steps))
    first = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(run(physics, model, state, steps))
        times.append(time.perf_counter() - t0)
    if int(out.errors):
        raise RuntimeError(f"{scene.name}: error bits {jf.ErrorBit(int(out.errors))!r}")
    ms = 1e3 * statistics.median(times) / steps
    return {"ms_per_step": ms, "compile_s": first - statistics.median(times),
            "runs_ms_per_step": [1e3 * t / steps for t in times]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=0.005)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()

    coupled = jf.scenes.retaining_column(dx=args.dx, E=1.0e10)
    walls, _ = coupled_walls(coupled, H_OVER_DX[2] * args.dx)
    fluid_alone = coupled.replace(frame=None, walls=walls, probes=())
    frame_alone = coupled.replace(fluid=None, walls=None, probes=())
    rows = {
        "fluid_alone": _timed(fluid_alone, args.steps, args.repeats),
        "frame_alone": _timed(frame_alone, args.steps, args.repeats),
        "coupled_css": _timed(coupled, args.steps, args.repeats),
    }
    for k in (2, 4):
        rows[f"coupled_{k}_passes"] = _timed(coupled.replace(coupling=jf.CouplingSpec(iterations=k)),
                                            args.steps, args.repeats)
    alone = rows["fluid_alone"]["ms_per_step"] + rows["frame_alone"]["ms_per_step"]
    for name, row in rows.items():
        row["over_fluid_plus_frame"] = row["ms_per_step"] / alone
    physics, _, _ = jf.build(coupled)
    record = {
        "scene": "retaining_column", "dx": args.dx, "particles": physics.fluid.n_particles,
        "frame_elements": physics.frame.n_elements, "steps": args.steps, "repeats": args.repeats,
        "machine": {"cpus": os.cpu_count(), "processor": platform.processor() or platform.machine(),
                    "jax": jax.__version__, "backend": jax.default_backend()},
        "rows": rows,
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "coupling_cost.json").write_text(json.dumps(record, indent=2))
    print(f"{'case':<20} {'ms/step':>9} {'× (fluid + frame)':>18} {'compile s':>10}")
    for name, row in rows.items():
        print(f"{name:<20} {row['ms_per_step']:9.2f} {row['over_fluid_plus_frame']:18.2f} "
              f"{row['compile_s']:10.1f}")


if __name__ == "__main__":
    main()
