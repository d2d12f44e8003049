"""The paper's tsunami (§5), one run per command: JSON report and snapshots.

    python benchmarks/tsunami.py --case 2 --dim 2 --dx 0.1 [--t-end 2.0] [--out benchmarks/results]

    python benchmarks/tsunami.py --case 2 --dim 2 --dx 0.1 --t-end 3.0 --dtype float32

Writes ``tsunami_case<C>_<dim>d_dx<D>[_float32].json`` (wall time per simulated second, of it the
compile and the stepping, particles, steps, fracture events with building and member, peak base
shear per building, peak memory, machine) and a ``..._t<T>.png`` snapshot of the end state
(particles coloured by pressure, members by yield function, broken ends marked; in 3D the side view). Run with
``--t-end`` at the times a snapshot is wanted; ``--dtype float32`` for state and operators in
float32 (the PPE is solved in float64).
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import time
from pathlib import Path

import jax
import numpy as np

import jaxfsi as jf
from jaxfsi.scenes.tsunami import fracture_sequence, tsunami_frames


def snapshot(state, scene, path, t):
    """Particles by pressure, element axes by yield function, broken ends as crosses; in 3D the
    side view (x against height), every particle across the channel drawn."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fl, fr = state.fluid, state.frame
    x, p = np.asarray(fl.x)[np.asarray(fl.mask)], np.asarray(fl.p)[np.asarray(fl.mask)]
    fig, ax = plt.subplots(figsize=(12, 3.5))
    up = x.shape[1] - 1  # the vertical axis
    sc = ax.scatter(x[:, 0], x[:, up], c=p, s=2, cmap="viridis")
    fig.colorbar(sc, ax=ax, label="p (Pa)")
    xn, conn = np.asarray(fr.x), np.asarray(fr.conn)
    yv = np.asarray(fr.yield_value)
    cmap = plt.get_cmap("inferno")
    for e in range(len(scene.frame.members) * scene.frame.elements_per_member):
        a, b = conn[e]
        ax.plot(xn[[a, b], 0], xn[[a, b], up], color=cmap(min(float(yv[e]), 1.0)), lw=3)
        for k in np.nonzero(np.asarray(fr.broken)[e])[0]:
            ax.plot(xn[conn[e, k], 0], xn[conn[e, k], up], "rx", ms=8)
    ax.set_aspect("equal")
    ax.set_xlim(0, scene.params["length"])
    ax.set_ylim(0, 5)
    ax.set_title(f"t = {t:.2f} s")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", type=int, default=2)
    ap.add_argument("--dim", type=int, default=2)
    ap.add_argument("--dx", type=float, default=0.1)
    ap.add_argument("--t-end", type=float, default=2.0)
    ap.add_argument("--save-dt", type=float, default=0.05)
    ap.add_argument("--dtype", default="float64")
    ap.add_argument("--iterations", type=int, default=3, help="fluid passes per step")
    ap.add_argument("--h-over-dx", type=float, default=None,
                    help="kernel support over dx (default: the project's, 2.4 in 2D and 2.6 in 3D; "
                         "in 3D at dx = 0.1 m the 0.24 m members need 2.4, the paper's)")
    ap.add_argument("--out", default="benchmarks/results")
    args = ap.parse_args()

    scene = tsunami_frames(case=args.case, dim=args.dim, dx=args.dx, t_end=args.t_end, dtype=args.dtype,
                           iterations=args.iterations, h_over_dx=args.h_over_dx)
    stem = (f"tsunami_case{args.case}_{args.dim}d_dx{args.dx:g}"
            + ("" if args.h_over_dx is None else f"_h{args.h_over_dx:g}")
            + ("" if args.dtype == "float64" else f"_{args.dtype}"))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.time()
    result = jf.run(scene, save_dt=args.save_dt, progress=True)
    wall = time.time() - start
    series = result.series
    physics, _, _ = jf.build(scene)
    report = dict(
        case=args.case, dim=args.dim, dx=args.dx, h_over_dx=args.h_over_dx, dtype=args.dtype,
        iterations=args.iterations,
        t_end=float(result.state.t),
        particles=int(physics.fluid.n_particles), steps=int(result.summary.get("steps", 0)),
        wall_s=wall, wall_s_per_simulated_s=wall / max(float(result.state.t), 1e-12),
        compile_s=result.summary.get("compile_s"), run_s=result.summary.get("run_s"),
        errors=result.summary.get("errors"),
        fractures=fracture_sequence(scene, result.summary.get("fractures", [])),
        peak_base_shear={k[len("base_shear_"):]: float(np.max(np.abs(v))) for k, v in series.items()
                         if k.startswith("base_shear_")},
        peak_bore={k[len("bore_"):]: float(np.max(v)) for k, v in series.items() if k.startswith("bore_")},
        energy_excess_max=float(np.max(series["energy_excess"])) if "energy_excess" in series else None,
        piston_work=float(result.state.energy.wall_work),
        fluid_past_last_max=int(np.max(series["fluid_past_last"])),
        peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        machine=dict(platform=platform.platform(), processor=platform.processor(),
                     devices=[str(d) for d in jax.devices()]),
    )
    (out / f"{stem}.json").write_text(json.dumps(report, indent=2))
    t = float(result.state.t)
    snapshot(result.state, scene, out / f"{stem}_t{t:.2f}.png", t)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
