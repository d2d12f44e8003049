"""Cost of a whole-run gradient against the forward run: time and peak memory against the number of
steps, with and without checkpointing.

Scene: still water, 2D, 2,500 particles (``hydrostatic(depth=0.5, width=0.5, dx=0.01)``); loss: the
floor load after n steps; gradient w.r.t. gravity and density. Each measurement runs in a fresh
process (peak RSS is a process's high-water mark): an ahead-of-time compile, then ``--repeats`` timed
runs (median reported, every run kept: the 2 shared cores of the machine this was written on vary
by up to 30 % between identical runs).
Storing every step (``store_all``) took 8.5 GB at 200 steps, so it runs only up to ``--store-all-max``
steps (default 200): at 2,000 it would need about 80 GB.

    python benchmarks/grad_cost.py            # all, writes benchmarks/results/grad_cost.json
    python benchmarks/grad_cost.py --steps 2000 200 --modes forward checkpoint store_all
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results" / "grad_cost.json"
MODES = ("forward", "checkpoint", "store_all")


def measure(mode: str, n_steps: int, repeats: int) -> dict:
    """One measurement in this process: seconds to compile, the median seconds of ``repeats``
    runs, peak RSS (MB)."""
    import jax

    import jaxfsi as jf

    scene = jf.scenes.hydrostatic(dim=2, depth=0.5, width=0.5, dx=0.01)
    physics, model, state = jf.build(scene)
    floor = {p.name: p for p in scene.probes}["p_bottom"]

    def loss(m, s):
        return floor(physics, m, s)

    if mode == "forward":
        def fn(m, s):
            final = jf.simulate(physics, m, s, n_steps)
            return loss(m, final), final.errors, ()
    else:
        def fn(m, s):  # the gradient is returned: unused, the compiler would drop the backward pass
            value, grads, final = jf.value_and_grad_run((physics, m, s), n_steps, loss,
                                                        wrt=lambda m: (m.gravity, m.fluid.density),
                                                        checkpoint=mode == "checkpoint")
            return value, final.errors, grads

    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(model, state).compile()
    compile_s = time.perf_counter() - t0
    runs = []
    for _ in range(repeats):
        t1 = time.perf_counter()
        value, errors, grads = jax.block_until_ready(compiled(model, state))
        runs.append(time.perf_counter() - t1)
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return dict(mode=mode, steps=n_steps, particles=int(state.fluid.mask.sum()), compile_s=compile_s,
                run_s=statistics.median(runs), runs_s=runs, peak_rss_mb=rss_mb, errors=int(errors),
                loss=float(value),
                grad=[float(x) for g in grads for x in jax.numpy.ravel(g)])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, nargs="+", default=[200, 2000])
    parser.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES)
    parser.add_argument("--store-all-max", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per measurement (median)")
    parser.add_argument("--one", nargs=2, metavar=("MODE", "STEPS"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.one:
        print(json.dumps(measure(args.one[0], int(args.one[1]), args.repeats)))
        return
    rows = []
    for n in args.steps:
        for mode in args.modes:
            if mode == "store_all" and n > args.store_all_max:
                continue
            proc = subprocess.run([sys.executable, __file__, "--one", mode, str(n), "--repeats", str(args.repeats)],
                                  capture_output=True, text=True)
            if proc.returncode != 0:
                rows.append(dict(mode=mode, steps=n, failed=proc.stderr.strip().splitlines()[-1:]))
            else:
                rows.append(json.loads(proc.stdout.strip().splitlines()[-1]))
            print(rows[-1], flush=True)
            _write(rows)  # after every row: a long run interrupted keeps what it measured
    print(json.dumps(_summary(rows), indent=2))


def _write(rows):
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(dict(machine=platform.machine(), cpus=os.cpu_count(),
                                       python=platform.python_version(), load_average=os.getloadavg(),
                                       rows=rows, summary=_summary(rows)), indent=2) + "\n")


def _summary(rows):
    """Gradient / forward time and the gradient's memory above the forward run's, per step count,
    and that memory's growth from the shortest to the longest run."""
    by = {(r["mode"], r["steps"]): r for r in rows if "failed" not in r}
    out = {}
    steps = sorted({r["steps"] for r in rows})
    for mode in ("checkpoint", "store_all"):
        per = {}
        for n in steps:
            f, g = by.get(("forward", n)), by.get((mode, n))
            if f and g:
                per[n] = dict(time_ratio=g["run_s"] / f["run_s"], extra_rss_mb=g["peak_rss_mb"] - f["peak_rss_mb"])
        if len(per) >= 2:
            lo, hi = per[min(per)], per[max(per)]
            out[mode] = dict(per_steps=per, extra_rss_growth=hi["extra_rss_mb"] / max(lo["extra_rss_mb"], 1e-9))
        elif per:
            out[mode] = dict(per_steps=per)
    return out


if __name__ == "__main__":
    main()
