"""Where a fluid step's time goes, by stage, in 2D and 3D: the dam break of
``benchmarks/fluid_throughput.py`` at about the same particle count in both.

Each stage function of the fluid step (``jaxfsi.sph.stage.fluid_step``) is wrapped in a
``jax.named_scope`` for this process only, which changes the compiled program's metadata and
nothing it computes. The step is compiled, warmed up, and ``--steps`` steps run under
``jax.profiler``; every executed XLA operation's time is then booked to the stage whose scope
its metadata names (``other``: the step's own bookkeeping, outside every stage).

    python benchmarks/step_profile.py                    # about 4 minutes on 2 cores
    python benchmarks/step_profile.py --size 40000

Writes ``benchmarks/results/step_profile.json`` and prints the table.
"""

from __future__ import annotations

import argparse
import collections
import functools
import glob
import gzip
import json
import re
import sys
import tempfile
import time
from pathlib import Path

import jax

import jaxfsi as jf
from jaxfsi.sph import isph, stage
from jaxfsi.step import step
from jaxfsi.walls import ierp

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fluid_throughput import across_for, dam_break, machine  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"

#: stage name → the (module, function) pairs it covers, in the order of the step.
STAGES = {
    "neighbours (jax-md cell list)": [],  # the step's own "neighbours" scope
    "support packing": [(stage, "support_neighbours")],
    "wall features": [(ierp, "features")],
    "wall rows, candidates, links": [(stage, "near_wall_links")],
    "fluid pairs": [(stage, "fluid_pairs")],
    "mirrored pairs": [(stage, "wall_pairs")],
    "predictor, PPE source and matrix": [(isph, "laplacian_vector"), (isph, "divergence"),
                                         (isph, "relaxation_source"), (isph, "neumann_source"),
                                         (isph, "ppe_coefficients")],
    "PPE solve (CG)": [(isph, "solve_pressure")],
    "projection": [(isph, "pressure_acceleration")],
    "impermeability guard": [(isph, "impermeability")],
    "wall loads": [(isph, "wall_loads"), (isph, "moments")],
}
SCOPE = {"neighbours (jax-md cell list)": "neighbours"}


def _scoped(name, f):
    @functools.wraps(f)
    def wrapped(*args, **kwargs):
        with jax.named_scope(name):
            return f(*args, **kwargs)
    return wrapped


def _tag(stage_name: str) -> str:
    return SCOPE.get(stage_name) or "stage_" + re.sub(r"\W+", "_", stage_name).strip("_")


def _install_scopes():
    for name, targets in STAGES.items():
        for module, attr in targets:
            setattr(module, attr, _scoped(_tag(name), getattr(module, attr)))


def _op_stage(hlo_text: str) -> dict:
    """Each HLO instruction's name → the stage its metadata's scope path names."""
    tags = {_tag(name): name for name in STAGES}
    out = {}
    for line in hlo_text.splitlines():
        m = re.match(r"\s*(?:ROOT )?%?([\w.\-]+) = .*op_name=\"([^\"]*)\"", line)
        if not m:
            continue
        parts = m.group(2).split("/")
        hit = [tags[p] for p in parts if p in tags]
        out[m.group(1)] = hit[-1] if hit else "other"
    return out


def profile(dim: int, size: int, steps: int, warm: int) -> dict:
    across = across_for(dim, size)
    physics, model, state = jf.build(dam_break(dim, across))
    run = jax.jit(lambda s: step(physics, model, s))
    t0 = time.perf_counter()
    compiled = run.lower(state).compile()
    compile_s = time.perf_counter() - t0
    stage_of = _op_stage(compiled.as_text())
    for _ in range(warm):
        state = compiled(state)
    jax.block_until_ready(state)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        with jax.profiler.trace(tmp, create_perfetto_trace=True):
            for _ in range(steps):
                state = compiled(state)
            jax.block_until_ready(state)
        wall_ms = 1e3 * (time.perf_counter() - t0) / steps
        trace = json.load(gzip.open(glob.glob(f"{tmp}/**/*.trace.json.gz", recursive=True)[0]))
    events = trace["traceEvents"] if isinstance(trace, dict) else trace
    by_stage = collections.Counter()
    for e in events:
        if e.get("ph") == "X" and e.get("name") in stage_of:
            by_stage[stage_of[e["name"]]] += e.get("dur", 0) / 1e3 / steps
    total = sum(by_stage.values())
    return {"dim": dim, "particles": int(physics.fluid.n_particles), "across": across,
            "compile_s": compile_s, "wall_ms_per_step_profiled": wall_ms, "op_ms_per_step": total,
            "errors": int(state.errors), "cg_iterations_last": int(state.fluid.cg_iterations),
            "stages_ms": {name: by_stage.get(name, 0.0) for name in (*STAGES, "other")}}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", type=int, default=10000, help="target particle count in each dimension")
    p.add_argument("--steps", type=int, default=20,
                   help="profiled steps (enough to average the neighbour list's rebuilds)")
    p.add_argument("--warm", type=int, default=20, help="steps before profiling (the column starts to fall)")
    args = p.parse_args(argv)
    _install_scopes()
    rows = [profile(dim, args.size, args.steps, args.warm) for dim in (2, 3)]
    names = (*STAGES, "other")
    heads = [f"{r['dim']}D {r['particles']}" for r in rows]
    print(f"{'stage':36s}" + "".join(f"{h:>22s}" for h in heads))
    for name in names:
        cells = "".join(f"{r['stages_ms'][name]:12.2f} ms {100 * r['stages_ms'][name] / r['op_ms_per_step']:4.0f} %"
                        for r in rows)
        print(f"{name:36s}{cells}")
    print(f"{'operations in all':36s}" + "".join(f"{r['op_ms_per_step']:12.2f} ms      " for r in rows))
    out = {"machine": machine(), "steps": args.steps, "warm": args.warm, "rows": rows}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "step_profile.json").write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
