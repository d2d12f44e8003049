"""Batched sweeps against the same members run one after another: members per second.

For a fluid scene (the piston bore, 240 particles) and a frame scene (a cantilever in free
vibration) and batches of 1, 4, 16 and 64 members: the batch's run time (``jf.sweep``, compile
time apart) against the sequential runs of the same members through one compiled ``simulate``
(compiled once: the members share every static field), medians over repeats, side by side in one
process. Writes ``benchmarks/results/sweep_throughput.json``.

    python benchmarks/sweep_throughput.py [--batches 1 4 16 64] [--repeats 3]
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
import numpy as np

import jaxfsi as jf
from jaxfsi.simulate import simulate

CASES = {
    "fluid: piston_bore, 240 particles": (jf.scenes.piston_bore, "peak_velocity", (1.0, 4.0),
                                          {"dx": 0.05}, 0.1),
    "frame: cantilever free vibration": (jf.scenes.cantilever, "E", (1.0e11, 3.0e11),
                                         {"case": "free_vibration"}, None),
}


def _sequential(scene_fn, members, dt, t_end):
    """Run time (s) of the members one after another, one compiled simulate for all."""
    run = eqx.filter_jit(simulate)
    built = [jf.build(scene_fn(**kw).replace(dt=dt)) for kw in members]
    n_steps = max(1, int(np.ceil(t_end / dt - 1e-9)))
    jax.block_until_ready(run(*built[0], n_steps))  # compile
    t0 = time.perf_counter()
    for physics, model, state in built:
        jax.block_until_ready(run(physics, model, state, n_steps))
    return time.perf_counter() - t0


def measure(batches, repeats):
    rows = []
    for label, (scene_fn, name, (lo, hi), fixed, t_end) in CASES.items():
        for n in batches:
            grid = {name: list(np.linspace(lo, hi, n)), **{k: [v] for k, v in fixed.items()}}
            batched, sequential, compiles = [], [], []
            for _ in range(repeats):
                result = jf.sweep(scene_fn, grid, t_end=t_end, save_dt=t_end, progress=False)
                batched.append(result.timing["run_s"])
                compiles.append(result.timing["compile_s"])
                sequential.append(_sequential(scene_fn, result.params, result.timing["dt"],
                                              result.timing["t_end"]))
            row = {"case": label, "members": n, "steps": result.timing["steps"],
                   "compile_s": compiles[0],  # later repeats reuse the compiled program
                   "batch_run_s": statistics.median(batched),
                   "sequential_run_s": statistics.median(sequential)}
            row["members_per_s_batch"] = n / row["batch_run_s"]
            row["members_per_s_sequential"] = n / row["sequential_run_s"]
            row["speedup"] = row["sequential_run_s"] / row["batch_run_s"]
            print(json.dumps(row))
            rows.append(row)
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 4, 16, 64])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    rows = measure(args.batches, args.repeats)
    out = Path(__file__).parent / "results" / "sweep_throughput.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps({"machine": {"platform": platform.platform(),
                                           "cpus": os.cpu_count(),
                                           "backend": jax.default_backend()},
                               "rows": rows}, indent=2))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
