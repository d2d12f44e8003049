"""Fluid throughput: time per step of the dam break against the number of particles.

The scene is ``jf.scenes.dam_break`` (column L × 2L, L = 0.4 m, tank 5 L, dt at 0.9 of the CFL limit),
built with ``jf.build`` and stepped with ``jf.simulate``. For each size, in its own process (so that its peak
memory is its own):

* compile time: ``eqx.filter_jit(...).lower(...).compile()`` of a chunk of ``--steps`` steps, timed apart;
* run time per step: the median over ``--repeats`` timed chunks (after one untimed warm-up chunk), each chunk
  going on from the last, so the timings cover the first (1 + repeats) · steps steps after the release;
* particle-steps per second, CG iterations per step (every step of the timed chunks), peak resident memory,
  also per particle above the child's own baseline (the interpreter once jax and jaxfsi are
  imported), and bytes per particle of the state's arrays by part and of XLA's temporaries;
* a size whose neighbour or candidate list overflowed is timed again with larger capacities;

then the exponent b of the fit time per step ∝ N^b over the sizes.

    python benchmarks/fluid_throughput.py               # about 2.5k, 10k and 40k particles
    python benchmarks/fluid_throughput.py --quick       # the first two
    python benchmarks/fluid_throughput.py --sizes 1000,4000
    python benchmarks/fluid_throughput.py --dim 3       # 3D: about 10k and 40k particles
    python benchmarks/fluid_throughput.py --dim 3 --device gpu --sizes 40000,100000,200000

Writes ``benchmarks/results/fluid_throughput[_3d][_gpu].json`` and prints a markdown table with the machine.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import equinox as eqx
import jax
import numpy as np

import jaxfsi as jf
from jaxfsi.build import candidate_capacity

RESULTS = Path(__file__).resolve().parent / "results"
WIDTH = 0.4
#: Target particle counts per dimension; --quick takes the first QUICK[dim] of them.
SIZES = {2: (2500, 10000, 40000), 3: (10000, 40000)}
QUICK = {2: 2, 3: 1}
#: Error bits a larger capacity cures, and how many times the capacities may grow.
OVERFLOW = (jf.ErrorBit.NEIGHBOUR_OVERFLOW | jf.ErrorBit.CANDIDATE_OVERFLOW
            | jf.ErrorBit.WALL_ROWS_OVERFLOW | jf.ErrorBit.WALL_LINKS_OVERFLOW)
MAX_GROWTH = 3
#: Particles across L of the coarse scene that sets the particles-per-across³ scaling.
PROBE_ACROSS = 4


def machine() -> dict:
    """Platform, cores, versions, the device the runs use and the load other processes put on the
    machine (1-min average)."""
    device = jax.config.jax_default_device or jax.devices()[0]
    return dict(platform=platform.platform(), processor=platform.processor() or platform.machine(),
                cpus=os.cpu_count(), python=platform.python_version(), jax=jax.__version__,
                backend=device.platform, device=str(device), load_average_1min=os.getloadavg()[0])


def use_device(kind: str) -> None:
    """Put every array of the runs on the first device of ``kind`` ("cpu" or "gpu"): the same
    program, nothing else changed. Exits with a message where jax has no such device."""
    try:
        device = jax.devices(kind)[0]
    except RuntimeError as e:
        raise SystemExit(f"--device {kind}: jax sees no {kind} here ({e}); install jax with its "
                         "GPU plugin (e.g. pip install 'jax[cuda13]') or run with --device cpu") from None
    jax.config.update("jax_default_device", device)


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far (MiB): Linux's VmHWM, which starts afresh at
    exec, where ``ru_maxrss`` keeps the parent's resident size at the fork (the parent holds a
    built scene when it starts each size's interpreter); ``ru_maxrss`` elsewhere."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / (1024.0 if sys.platform == "darwin" else 1.0)
    return kib / 1024.0


#: Peak resident memory once jax and jaxfsi are imported (MiB): each size, in its own interpreter,
#: is measured above it.
IMPORTED_RSS_MB = peak_rss_mb()


def state_bytes(state) -> dict:
    """Bytes of the state's arrays by part (``fluid.x``, ``nbrs.idx``, ...; parts under 1 kB summed
    as ``other``)."""
    parts = {}
    for path, leaf in jax.tree_util.tree_flatten_with_path(state)[0]:
        if not hasattr(leaf, "nbytes"):
            continue
        name = ".".join(str(getattr(k, "name", getattr(k, "key", k))) for k in path[:2])
        parts[name] = parts.get(name, 0) + int(leaf.nbytes)
    small = sum(b for b in parts.values() if b < 1024)
    out = {k: b for k, b in sorted(parts.items(), key=lambda kv: -kv[1]) if b >= 1024}
    return dict(out, other=small) if small else out


def dam_break(dim: int, across: int):
    """The benchmark scene at ``across`` particles over the column width; ValueError where the scene
    does not exist in ``dim`` dimensions."""
    return jf.scenes.dam_break(dim=dim, width=WIDTH, dx=WIDTH / across)


def across_for(dim: int, target: int) -> int:
    """Particles across L that give about ``target`` particles (the count grows as across^dim)."""
    _, _, state = jf.build(dam_break(dim, PROBE_ACROSS))
    per_cell = int(np.sum(np.asarray(state.fluid.mask))) / PROBE_ACROSS**dim
    return max(PROBE_ACROSS, round((target / per_cell) ** (1.0 / dim)))


def chunk(physics, model, state, n_steps: int):
    """``n_steps`` single steps of ``jf.simulate`` in one scan, returning the final state and the CG
    iterations of every step (``simulate`` itself keeps only the last solve's count)."""
    def body(s, _):
        s = jf.simulate(physics, model, s, 1)
        return s, s.fluid.cg_iterations

    return jax.lax.scan(body, state, None, length=n_steps)


def roomier(scene, growth: int):
    """``scene`` with larger neighbour and candidate capacities and, once grown, a near-wall row
    for every particle and a link for every candidate slot (``growth`` = 0 leaves it as it is)."""
    numerics = scene.numerics
    return scene.replace(numerics=dataclasses.replace(
        numerics, neighbour_capacity_multiplier=numerics.neighbour_capacity_multiplier + 0.3 * growth,
        candidate_capacity=candidate_capacity(scene) * 2**growth,
        wall_rows=numerics.wall_rows if growth == 0 else 2**62,
        wall_links=numerics.wall_links if growth == 0 else 2**62))


def time_chunks(scene, steps: int, repeats: int) -> dict:
    """Build, compile, warm up and time ``scene`` (see the module docstring)."""
    t0 = time.perf_counter()
    physics, model, state = jf.build(scene)
    build_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    compiled = eqx.filter_jit(chunk).lower(physics, model, state, steps).compile()
    compile_s = time.perf_counter() - t0
    analysis = compiled.compiled.memory_analysis()  # the jax.stages.Compiled inside equinox's
    state, _ = jax.block_until_ready(compiled(physics, model, state, steps))
    times, cg = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        state, iterations = jax.block_until_ready(compiled(physics, model, state, steps))
        times.append(time.perf_counter() - t0)
        cg.extend(np.asarray(iterations).tolist())
    n = int(np.sum(np.asarray(state.fluid.mask)))
    s_per_step = statistics.median(times) / steps
    memory = next(iter(state.fluid.x.devices())).memory_stats() or {}
    peak_rss = peak_rss_mb()
    return dict(
        dim=scene.dim, dx=scene.fluid.dx, particles=n, dt=scene.dt, steps_per_chunk=steps, repeats=repeats,
        steps_timed=steps * repeats, t_end=float(state.t), build_s=build_s, compile_s=compile_s,
        chunk_s=times, s_per_step=s_per_step, particle_steps_per_s=n / s_per_step,
        cg_iterations_per_step=float(np.mean(cg)), cg_iterations_max=int(np.max(cg)),
        peak_rss_mb=peak_rss, baseline_rss_mb=IMPORTED_RSS_MB,
        rss_kb_per_particle=(peak_rss - IMPORTED_RSS_MB) * 1024.0 / n,
        state_bytes_per_particle={k: b / n for k, b in state_bytes(state).items()},
        xla_temp_bytes_per_particle=None if analysis is None else analysis.temp_size_in_bytes / n,
        device_peak_bytes=memory.get("peak_bytes_in_use"),
        errors=jf.ErrorBit(int(state.errors)),
    )


def measure(dim: int, across: int, steps: int, repeats: int) -> dict:
    """:func:`time_chunks` at ``across`` particles over L; a run whose neighbour or candidate list
    overflowed (pairs were dropped, so the timing is not that of the scene) is repeated with more room."""
    for growth in range(MAX_GROWTH + 1):
        row = time_chunks(roomier(dam_break(dim, across), growth), steps, repeats)
        if not row["errors"] & OVERFLOW:
            break
    return dict(row, across=across, capacity_growth=growth, errors=row["errors"].name)


def measure_in_subprocess(dim: int, across: int, steps: int, repeats: int, device: str) -> dict:
    """:func:`measure` in a fresh interpreter, so that the peak memory and the compile are this size's."""
    cmd = [sys.executable, __file__, "--one", str(across), "--dim", str(dim), "--steps", str(steps),
           "--repeats", str(repeats), "--device", device]
    done = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def fitted_exponent(rows: list[dict]) -> float | None:
    """b in s_per_step ∝ N^b, least squares in log-log over the sizes (None for fewer than two)."""
    if len(rows) < 2:
        return None
    n = np.log([r["particles"] for r in rows])
    t = np.log([r["s_per_step"] for r in rows])
    return float(np.polyfit(n, t, 1)[0])


def table(rows: list[dict]) -> str:
    """The markdown table of the sizes."""
    head = ("particles", "across L", "compile s", "ms / step", "particle-steps/s", "CG it. / step",
            "peak RSS MiB", "kB / particle", "errors")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        lines.append(f"| {r['particles']} | {r['across']} | {r['compile_s']:.1f} | {1e3 * r['s_per_step']:.1f} "
                     f"| {r['particle_steps_per_s']:.3g} | {r['cg_iterations_per_step']:.0f} "
                     f"| {r['peak_rss_mb']:.0f} | {r['rss_kb_per_particle']:.0f} | {r['errors']} |")
    return "\n".join(lines)


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dim", type=int, choices=(2, 3), default=2)
    p.add_argument("--quick", action="store_true", help="only the smaller sizes (2D: about 2.5k and 10k)")
    p.add_argument("--sizes", default=None, help="comma-separated target particle counts, e.g. 2500,10000")
    p.add_argument("--steps", type=int, default=20, help="steps per timed chunk")
    p.add_argument("--repeats", type=int, default=3, help="timed chunks per size (median taken)")
    p.add_argument("--device", choices=("cpu", "gpu"), default="cpu",
                   help="where the runs go: the same program on the first CPU or GPU device")
    p.add_argument("--one", type=int, default=None, help=argparse.SUPPRESS)  # child: one size, JSON out
    return p.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    use_device(args.device)
    if args.one is not None:
        print(json.dumps(measure(args.dim, args.one, args.steps, args.repeats)))
        return
    if args.dim == 3:
        # 3D path: runs as soon as jf.scenes.dam_break(dim=3) exists.
        try:
            dam_break(3, PROBE_ACROSS)
        except ValueError as e:
            raise SystemExit(f"--dim 3: jf.scenes.dam_break(dim=3) is not available yet ({e}); "
                             "the 3D throughput sizes run once it is.") from None
    targets = ([int(s) for s in args.sizes.split(",")] if args.sizes
               else SIZES[args.dim][:QUICK[args.dim]] if args.quick else SIZES[args.dim])
    info = machine()
    rows = []
    for target in targets:
        across = across_for(args.dim, target)
        load = os.getloadavg()[0]
        print(f"[fluid_throughput] dim={args.dim} target {target} particles: {across} across L "
              f"(load average before: {load:.1f})", flush=True)
        row = measure_in_subprocess(args.dim, across, args.steps, args.repeats, args.device)
        row["load_average_before"] = load
        rows.append(row)
        print(f"  {row['particles']} particles: compile {row['compile_s']:.1f} s, "
              f"{1e3 * row['s_per_step']:.1f} ms/step, CG {row['cg_iterations_per_step']:.0f}/step", flush=True)
    exponent = fitted_exponent(rows)
    shared = max(r["load_average_before"] for r in rows) > 0.5
    md = table(rows)
    fit = "—" if exponent is None else f"{exponent:.2f}"
    machine_line = (f"{info['platform']}, {info['cpus']} CPUs, jax {info['jax']} ({info['backend']})"
                    + ("; shared machine: other jobs were running (load average before each size in the JSON)"
                       if shared else ""))
    print(f"\n2D dam break, {args.steps} steps x {args.repeats} chunks per size (median), after "
          f"{args.steps} warm-up steps from the release\n" if args.dim == 2 else "\n3D dam break\n")
    print(md)
    print(f"\ntime per step ~ N^b, b = {fit}\nmachine: {machine_line}")
    RESULTS.mkdir(parents=True, exist_ok=True)
    out = RESULTS / ("fluid_throughput" + ("_3d" if args.dim == 3 else "")
                     + ("_gpu" if args.device == "gpu" else "") + ".json")
    out.write_text(json.dumps({
        "command": "python benchmarks/fluid_throughput.py " + " ".join(sys.argv[1:] if argv is None else argv),
        "scene": f"jf.scenes.dam_break(dim={args.dim}, width={WIDTH}, dx=width/across)",
        "machine": info, "shared_machine": shared, "fitted_exponent": exponent,
        "table_markdown": md, "sizes": rows}, indent=1))
    print(f"wrote {out.relative_to(RESULTS.parents[1])}")


if __name__ == "__main__":
    main()
