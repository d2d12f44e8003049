"""Memory of a 3D fluid step: peak resident memory above the empty interpreter, and the arrays that
make it up.

For each case, in its own process (so that its peak memory is its own):

* the baseline: peak RSS after importing jaxfsi and starting the backend;
* the peak RSS after ``jf.build`` and after compiling and running ``--steps`` steps, both above
  the baseline, and per particle;
* XLA's own account of the compiled step (``memory_analysis``: its temporary buffers, arguments
  and outputs);
* the largest arrays of one traced step, each with its bytes per particle and the named scope it
  belongs to (``jaxfsi.sph.stage``: neighbours, wall candidates, pairs, PPE, CG, projection), and
  the state's arrays by field.

    python benchmarks/memory_3d.py                          # 3D dam break, 34 across L (39k particles)
    python benchmarks/memory_3d.py --across 22,34
    python benchmarks/memory_3d.py --tsunami 0.1 --steps 0  # the 3D tsunami channel: build only

Writes ``benchmarks/results/memory_3d.json`` (``--out`` to change) and prints a summary.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
#: Scopes of the fluid step (``jaxfsi.sph.stage``) the arrays are grouped by.
SCOPES = ("neighbours", "support_neighbours", "wall_candidates", "fluid_pairs", "wall_pairs",
          "predictor", "ppe_assembly", "cg", "projection")


def peak_rss_mib() -> float:
    """Peak resident memory of this process so far (MiB; Linux reports ru_maxrss in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def scene_for(case: str, value: float):
    import jaxfsi as jf

    if case == "dam":
        return jf.scenes.dam_break(dim=3, width=0.4, dx=0.4 / int(value))
    return jf.scenes.tsunami_frames(case=2, dim=3, dx=value)


def _scope(name_stack: str) -> str:
    for part in reversed(name_stack.split("/")):
        if part in SCOPES:
            return part
    return "other"


def _walk(jaxpr, prefix=""):
    """(bytes, shape, dtype, primitive, name stack) of every value an equation of ``jaxpr`` (and
    of the jaxprs inside it) produces."""
    import jax

    for eqn in jaxpr.eqns:
        stack = f"{prefix}/{eqn.source_info.name_stack}"
        for v in eqn.outvars:
            aval = v.aval
            if hasattr(aval, "shape") and hasattr(aval, "dtype"):
                size = int(aval.dtype.itemsize)
                for s in aval.shape:
                    size *= int(s)
                yield size, tuple(aval.shape), str(aval.dtype), eqn.primitive.name, stack
        for param in eqn.params.values():
            inner = param if isinstance(param, (list, tuple)) else [param]
            for p in inner:
                if isinstance(p, jax.extend.core.ClosedJaxpr):
                    yield from _walk(p.jaxpr, stack)
                elif isinstance(p, jax.extend.core.Jaxpr):
                    yield from _walk(p, stack)


def largest_arrays(physics, model, state, n: int, top: int):
    """The ``top`` largest distinct arrays of one traced step and the bytes per particle of the
    largest array of each scope."""
    import jax

    import jaxfsi as jf

    closed = jax.make_jaxpr(lambda s: jf.simulate(physics, model, s, 1))(state)
    seen, rows, by_scope = set(), [], defaultdict(float)
    for size, shape, dtype, prim, stack in _walk(closed.jaxpr):
        scope = _scope(stack)
        by_scope[scope] = max(by_scope[scope], size / n)
        key = (shape, dtype, prim, scope)
        if key not in seen:
            seen.add(key)
            rows.append(dict(bytes_per_particle=size / n, shape=list(shape), dtype=dtype,
                             primitive=prim, scope=scope))
    rows.sort(key=lambda r: -r["bytes_per_particle"])
    return rows[:top], dict(sorted(by_scope.items(), key=lambda kv: -kv[1]))


def state_bytes(state, n: int) -> dict:
    """Bytes per particle of each top-level field of the state (the neighbour list's width and
    cell capacity with it)."""
    import jax

    out = {}
    for field in ("fluid", "nbrs", "walls", "energy"):
        leaves = jax.tree_util.tree_leaves(getattr(state, field, None))
        out[field] = sum(int(x.size) * x.dtype.itemsize for x in leaves if hasattr(x, "dtype")) / n
    return out


def measure(case: str, value: float, steps: int, top: int) -> dict:
    """One case in this process (see the module docstring)."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    import jaxfsi as jf

    jnp.zeros(1).block_until_ready()
    base = peak_rss_mib()
    scene = scene_for(case, value)
    t0 = time.perf_counter()
    physics, model, state = jf.build(scene)
    build_s = time.perf_counter() - t0
    built = peak_rss_mib()
    n = int(np.sum(np.asarray(state.fluid.mask)))
    nb, fp = state.nbrs, physics.fluid
    row = dict(case=case, value=value, particles=n, listed_points=int(nb.idx.shape[0]),
               list_width=int(nb.idx.shape[1]), cell_capacity=int(nb.cell_list_capacity),
               cells=int(np.prod(nb.grid.cells)), ppe_slots=fp.ppe_slots, wall_rows=fp.wall_rows,
               wall_links=fp.wall_links, build_s=build_s, baseline_mib=base,
               build_peak_above_mib=built - base, build_kb_per_particle=(built - base) * 2**20 / n / 1e3,
               state_bytes_per_particle=state_bytes(state, n))
    if steps > 0:
        arrays, by_scope = largest_arrays(physics, model, state, n, top)
        compiled = jax.jit(lambda s: jf.simulate(physics, model, s, steps)).lower(state).compile()
        xla = compiled.memory_analysis()
        out = jax.block_until_ready(compiled(state))
        stepped = peak_rss_mib()
        row.update(step_peak_above_mib=stepped - base,
                   step_kb_per_particle=(stepped - base) * 2**20 / n / 1e3,
                   xla_temp_kb_per_particle=xla.temp_size_in_bytes / n / 1e3,
                   xla_argument_kb_per_particle=xla.argument_size_in_bytes / n / 1e3,
                   errors=jf.ErrorBit(int(out.errors)).name, largest_arrays=arrays,
                   largest_array_by_scope=by_scope)
    return row


def in_subprocess(case: str, value: float, steps: int, top: int) -> dict:
    cmd = [sys.executable, __file__, "--one", case, str(value), "--steps", str(steps), "--top", str(top)]
    done = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--across", default="34", help="3D dam breaks: particles across L, comma-separated")
    p.add_argument("--tsunami", type=float, default=None, help="the 3D tsunami channel at this dx (m) instead")
    p.add_argument("--steps", type=int, default=2, help="steps compiled and run (0: build only)")
    p.add_argument("--top", type=int, default=12, help="largest arrays listed")
    p.add_argument("--out", default=str(RESULTS / "memory_3d.json"))
    p.add_argument("--one", nargs=2, default=None, help=argparse.SUPPRESS)  # child: one case, JSON out
    args = p.parse_args(argv)
    if args.one is not None:
        print(json.dumps(measure(args.one[0], float(args.one[1]), args.steps, args.top)))
        return
    cases = ([("tsunami", args.tsunami)] if args.tsunami is not None
             else [("dam", int(a)) for a in args.across.split(",")])
    rows = []
    for case, value in cases:
        r = in_subprocess(case, value, args.steps, args.top)
        rows.append(r)
        line = (f"{case} {value}: {r['particles']} particles, build peak +{r['build_peak_above_mib']:.0f} MiB "
                f"({r['build_kb_per_particle']:.1f} kB/particle)")
        if "step_peak_above_mib" in r:
            line += (f", step peak +{r['step_peak_above_mib']:.0f} MiB ({r['step_kb_per_particle']:.1f} kB/particle;"
                     f" XLA temporaries {r['xla_temp_kb_per_particle']:.1f} kB/particle)")
        print(line, flush=True)
        for a in r.get("largest_arrays", []):
            print(f"  {a['bytes_per_particle'] / 1e3:7.2f} kB/particle  {a['scope']:18s} {a['primitive']:14s} "
                  f"{a['dtype']}{a['shape']}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"command": "python benchmarks/memory_3d.py " + " ".join(sys.argv[1:] if argv is None else argv),
                               "cases": rows}, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
