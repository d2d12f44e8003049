"""Frame solver throughput: time per Newmark step and per Newton iteration against the number of
elements, dense LU against the matrix-free Krylov solve, compile time apart from run time, and a
vmapped batch of 64 frames against 64 sequential runs.

The frames are 3D building grids: nx × ny bays of 4 m, nz stories of 3.5 m, square steel sections
0.3 m, fixed bases, two elements per member, under gravity and a sudden lateral roof load (dynamic,
Newmark-β with γ = 5/6, β = 4/9, Δt = 5 ms). Every timing is the median of ``--repeats`` runs of an
AOT-compiled function (``jax.jit(...).lower(...).compile()``), the compile timed separately.

    python benchmarks/frame_throughput.py            # --quick: 16 to 960 elements, a few minutes
    python benchmarks/frame_throughput.py --full     # up to 9620 elements

Writes ``benchmarks/results/frame_throughput.json`` and prints a table.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import jaxfsi  # noqa: F401  (x64 on)
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxfsi import frame as fr

DT = 5e-3
GRAVITY = (0.0, 0.0, -9.81)
RESULTS = Path(__file__).resolve().parent / "results"
QUICK_GRIDS = ((1, 1, 1), (2, 2, 2), (3, 3, 4), (5, 5, 5))
FULL_GRIDS = QUICK_GRIDS + ((8, 8, 8), (12, 12, 10))


def grid_frame(nx: int, ny: int, nz: int, *, bay=4.0, story=3.5, side=0.3, lateral=2e4,
               linear_solver="auto") -> fr.FrameSpec:
    """A 3D moment frame of nx × ny bays and nz stories: columns along z, beams along x and y, all
    bases fixed, a lateral force (``lateral`` N along x, 0.3 of it along y) at every roof node."""
    index = {}
    nodes = []
    for k in range(nz + 1):
        for j in range(ny + 1):
            for i in range(nx + 1):
                index[i, j, k] = len(nodes)
                nodes.append((i * bay, j * bay, k * story))
    columns = [fr.Member(index[i, j, k], index[i, j, k + 1])
               for k in range(nz) for j in range(ny + 1) for i in range(nx + 1)]
    beams_x = [fr.Member(index[i, j, k], index[i + 1, j, k])
               for k in range(1, nz + 1) for j in range(ny + 1) for i in range(nx)]
    beams_y = [fr.Member(index[i, j, k], index[i, j + 1, k])
               for k in range(1, nz + 1) for j in range(ny) for i in range(nx + 1)]
    base = [index[i, j, 0] for j in range(ny + 1) for i in range(nx + 1)]
    roof = [index[i, j, nz] for j in range(ny + 1) for i in range(nx + 1)]
    return fr.FrameSpec(
        nodes=tuple(nodes), members=tuple(columns + beams_x + beams_y), sections=(fr.Rectangle(b=side, d=side),),
        materials=(fr.Material(E=2.05e11, nu=0.3, sigma_y=2.35e8, rho=7850.0),),
        supports=tuple(fr.fixed(n, dim=3) for n in base),
        loads=tuple(fr.NodalLoad(n, (lateral, 0.3 * lateral, 0.0, 0.0, 0.0, 0.0)) for n in roof),
        analysis="dynamic", linear_solver=linear_solver)


def machine() -> dict:
    """Platform, cores and versions, for the record."""
    return dict(platform=platform.platform(), processor=platform.processor() or platform.machine(),
                cores=os.cpu_count(), python=platform.python_version(), jax=jax.__version__,
                backend=jax.default_backend(), device=str(jax.devices()[0]))


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _compiled(ph, n_steps):
    """AOT compile of ``n_steps`` steps: (model, state) ↦ (Newton and Krylov iterations per step, errors)."""

    def run(mo, st):
        _, hist, err = fr.run_frame(ph, mo, st, n_steps, dt=DT, gravity=GRAVITY)
        return hist.newton_iterations, hist.linear_iterations, err

    return jax.jit(run)


def time_size(grid, solver: str, n_steps: int, repeats: int) -> dict:
    """Compile and run times of one frame size with one linear solver."""
    spec = grid_frame(*grid, linear_solver=solver)
    t0 = time.perf_counter()
    ph, mo, st = fr.build_frame(spec, dim=3, dtype="float64", dt=DT, gravity=GRAVITY)
    build_s = time.perf_counter() - t0
    fn = _compiled(ph, n_steps)
    t0 = time.perf_counter()
    exe = fn.lower(mo, st).compile()
    compile_s = time.perf_counter() - t0
    newton, krylov, err = exe(mo, st)
    run_s = _median_time(lambda: exe(mo, st), repeats)
    n_newton = int(np.sum(np.asarray(newton)))
    return dict(grid=list(grid), elements=ph.n_elements, dofs=ph.n_nodes * ph.ndof, solver=solver,
                steps=n_steps, build_s=build_s, compile_s=compile_s, run_s=run_s,
                step_ms=1e3 * run_s / n_steps, newton_iterations=n_newton,
                newton_ms=1e3 * run_s / max(n_newton, 1), krylov_per_step=float(np.mean(np.asarray(krylov))),
                errors=int(err))


def time_batch(grid, batch: int, n_steps: int, repeats: int) -> dict:
    """A vmapped batch of ``batch`` frames (lateral loads spread ±20 %) against ``batch``
    sequential calls of the single frame's compiled function."""
    spec = grid_frame(*grid, linear_solver="dense")
    ph, mo, st = fr.build_frame(spec, dim=3, dtype="float64", dt=DT, gravity=GRAVITY)
    scales = jnp.linspace(0.8, 1.2, batch)
    models = jax.vmap(lambda s: eqx.tree_at(lambda m: m.load_values, mo, mo.load_values * s))(scales)
    single = _compiled(ph, n_steps).lower(mo, st).compile()
    t0 = time.perf_counter()
    batched = jax.jit(jax.vmap(_compiled(ph, n_steps), in_axes=(0, None))).lower(models, st).compile()
    compile_s = time.perf_counter() - t0
    pick = [jax.tree.map(lambda a, k=k: a[k], models) for k in range(batch)]
    seq_s = _median_time(lambda: [single(m, st) for m in pick], repeats)
    vmap_s = _median_time(lambda: batched(models, st), repeats)
    return dict(grid=list(grid), elements=ph.n_elements, batch=batch, steps=n_steps, vmap_compile_s=compile_s,
                sequential_s=seq_s, vmap_s=vmap_s, speedup=seq_s / vmap_s,
                frames_steps_per_s_sequential=batch * n_steps / seq_s, frames_steps_per_s_vmap=batch * n_steps / vmap_s)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_true", help="16 to 960 elements (default)")
    mode.add_argument("--full", action="store_true", help="up to 9620 elements")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--steps", type=int, default=5)
    p.add_argument("--dense-limit", type=int, default=None,
                   help="largest element count timed with the dense solve (default 320 quick, 960 full)")
    p.add_argument("--out", default=str(RESULTS / "frame_throughput.json"))
    args = p.parse_args()
    grids = FULL_GRIDS if args.full else QUICK_GRIDS
    dense_limit = args.dense_limit or (960 if args.full else 320)
    rows = []
    for grid in grids:
        for solver in ("dense", "matrix_free"):
            n_el = len(grid_frame(*grid).members) * 2
            if solver == "dense" and n_el > dense_limit:
                continue
            row = time_size(grid, solver, args.steps, args.repeats)
            rows.append(row)
            print(f"{row['elements']:6d} el {row['dofs']:6d} dof {solver:11s} compile {row['compile_s']:6.1f} s  "
                  f"step {row['step_ms']:9.2f} ms  Newton it {row['newton_ms']:9.2f} ms  "
                  f"Krylov/step {row['krylov_per_step']:6.0f}  errors {row['errors']}", flush=True)
    batches = [time_batch(g, 64, args.steps, args.repeats) for g in grids[:2]]
    for b in batches:
        print(f"batch of {b['batch']} × {b['elements']} el: sequential {b['sequential_s']:.3f} s, vmap "
              f"{b['vmap_s']:.3f} s, speed-up {b['speedup']:.1f}×", flush=True)
    record = dict(machine=machine(), mode="full" if args.full else "quick", dt=DT, sizes=rows, batch=batches,
                  command="python benchmarks/frame_throughput.py" + (" --full" if args.full else ""))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(record, indent=1))
    print_table(record)


def print_table(record):
    """Markdown tables of a record (as in docs/frame.md)."""
    m = record["machine"]
    print(f"\n{record['command']} — {m['processor']}, {m['cores']} cores, {m['backend']}, jax {m['jax']}\n")
    print("| elements | DOFs | solve | compile (s) | step (ms) | Newton iteration (ms) | Krylov iterations / step |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for r in record["sizes"]:
        kry = f"{r['krylov_per_step']:.0f}" if r["solver"] == "matrix_free" else "—"
        print(f"| {r['elements']} | {r['dofs']} | {r['solver']} | {r['compile_s']:.1f} | {r['step_ms']:.2f} | "
              f"{r['newton_ms']:.2f} | {kry} |")
    print("\n| elements | batch | sequential (s) | vmap (s) | speed-up |")
    print("| --- | --- | --- | --- | --- |")
    for b in record["batch"]:
        print(f"| {b['elements']} | {b['batch']} | {b['sequential_s']:.3f} | {b['vmap_s']:.3f} | {b['speedup']:.1f}× |")


if __name__ == "__main__":
    main()
