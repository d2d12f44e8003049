"""Batched sweeps against the same members run one after another: members per second.

For a fluid scene (the piston bore, 240 particles) and a frame scene (a cantilever in free
vibration) and batches of 1, 4, 16 and 64 members: the batch's run time (``jf.sweep``, compile
time apart) against the sequential runs of the same members, each built alone and run by
``simulate`` compiled beforehand, medians over repeats, side by side in one process. Each row
records the batch's re-allocations and the sequential runs' error bits: both should be 0.
Writes ``benchmarks/results/sweep_throughput.json``.

    python benchmarks/sweep_throughput.py [--batches 1 4 16 64] [--repeats 3]
"""

from __future__ import annotations

import argparse
import dataclasses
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


def _bore(peak_velocity):
    """The piston bore at dx = 0.05 m (240 particles) with neighbour rows twice as wide as the
    start needs: at the build's 1.3× the water the piston pushes together overflows them within
    0.1 s, and an overflowed run would time re-allocations and re-runs, not throughput."""
    scene = jf.scenes.piston_bore(dx=0.05, peak_velocity=peak_velocity)
    return scene.replace(numerics=dataclasses.replace(scene.numerics, neighbour_capacity_multiplier=2.0))


CASES = {
    "fluid: piston_bore, 240 particles": (_bore, "peak_velocity", (1.0, 4.0), {}, 0.1),
    "frame: cantilever free vibration": (jf.scenes.cantilever, "E", (1.0e11, 3.0e11),
                                         {"case": "free_vibration"}, None),
}


def _sequential(scene_fn, members, dt, t_end):
    """Run time (s) of the members one after another, each built alone (its own capacities) and
    run by ``simulate``, compiled beforehand for each distinct configuration; and the OR of the
    runs' error bits (an overflowed run is not a throughput)."""
    run = eqx.filter_jit(simulate)
    built = [jf.build(scene_fn(**kw).replace(dt=dt)) for kw in members]
    n_steps = max(1, int(np.ceil(t_end / dt - 1e-9)))
    for b in built:
        jax.block_until_ready(run(*b, n_steps))  # compile (once per configuration) and warm up
    errors = 0
    t0 = time.perf_counter()
    for physics, model, state in built:
        errors |= int(jax.block_until_ready(run(physics, model, state, n_steps)).errors)
    return time.perf_counter() - t0, errors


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
                seconds, errors = _sequential(scene_fn, result.params, result.timing["dt"],
                                              result.timing["t_end"])
                sequential.append(seconds)
            row = {"case": label, "members": n, "steps": result.timing["steps"],
                   "compile_s": compiles[0],  # later repeats reuse the compiled program
                   "batch_run_s": statistics.median(batched),
                   "sequential_run_s": statistics.median(sequential),
                   "batch_reallocations": result.timing["reallocations"],
                   "batch_failed": result.failed, "sequential_errors": errors}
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
