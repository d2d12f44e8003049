"""Fluid accuracy against cost: what particle spacing, CG tolerance, time step and precision buy.

Two cases, each run through ``jf.run`` with one setting changed at a time from a base:

* **hydrostatic** (``jf.scenes.hydrostatic``, still water H = W = 0.3 m): the floor load error
  |p̄_bottom / ρgH − 1| (p_bottom averaged over the last 0.2 s, or the last fifth of a shorter run) and the
  fitted-gradient error |−(∂p/∂y) / ρg − 1| (least squares over the interior particles at the end) and the RMS
  deviation of the particle pressures from ρg(y_s − y) over ρgH, y_s dx/2 above the free-surface particles (where
  the PPE holds p = 0). The floor load is fixed by equilibrium once the water is still, so it mostly measures how
  still the water is; the profile is the discriminating one;
* **dam break** (``jf.scenes.dam_break``, column L × 2L, L = 0.4 m, to T = t·sqrt(2g/L) = 3): the mean relative
  front error |Z/L − MPS| / MPS over the Koshizuka & Oka MPS points with 0 < T ≤ 3
  (``shared/reference/dam_break_front.csv`` beside the repository), and the signed error against the
  experiments for the record.

Sweeps: particles across H or L (the base and two or three more), CG tolerance (1e-4, 1e-6, 1e-8), time step as
a fraction of the CFL limit dt = f · COURANT · dx / u_expected (0.9 is the library default), float32 against
float64 state. Each run reports its compile and run times apart (``result.summary``). The observed order of
convergence is the log-log slope of the error against dx. One Pareto plot per case (error against run time,
compile excluded) goes to ``benchmarks/results/accuracy_vs_cost_<case>[_quick].png``, all numbers to
``accuracy_vs_cost[_quick].json``.

    python benchmarks/accuracy_vs_cost.py --quick    # a few minutes: 10 and 20 across, base 10, 0.5 s still water
    python benchmarks/accuracy_vs_cost.py            # 10, 20, 40 across, base 20
    python benchmarks/accuracy_vs_cost.py --full     # adds 80 across
    python benchmarks/accuracy_vs_cost.py --cases frame   # the frame part: benchmarks/accuracy_frame.py

The frame part (ASI-Gauss against conventional elements: tip and collapse-load error against elements per
member and load step, error against wall time) lives in ``accuracy_frame.py``; ``--cases frame`` runs it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import jaxfsi as jf  # noqa: E402
from jaxfsi.build import COURANT  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "peers"))
from compare_dam_break import DEFAULT_REF, front_errors, load_reference  # noqa: E402
from fluid_throughput import machine  # noqa: E402

RESULTS = HERE / "results"
RHO, G = 1000.0, 9.81
DEPTH = 0.3   # hydrostatic: water depth and tank width (m)
WIDTH = 0.4   # dam break: column width L (m)
CG_TOLS = (1e-4, 1e-6, 1e-8)
DT_FRACTIONS = (0.3, 0.6, 0.9)
BASE = dict(cg_tol=1e-8, dt_fraction=0.9, dtype="float64")


@dataclasses.dataclass(frozen=True)
class Setting:
    """One run: particles across H (hydrostatic) or L (dam break), CG tolerance, dt / dt_CFL, dtype."""

    across: int
    cg_tol: float
    dt_fraction: float
    dtype: str


def scene_for(case: str, s: Setting, t_hydrostatic: float) -> jf.Scene:
    """The library scene of ``case`` with the run's setting."""
    if case == "hydrostatic":
        dx = DEPTH / s.across
        scene = jf.scenes.hydrostatic(depth=DEPTH, width=DEPTH, dx=dx, t_end=t_hydrostatic, dtype=s.dtype)
    else:
        dx = WIDTH / s.across
        scene = jf.scenes.dam_break(width=WIDTH, dx=dx, dtype=s.dtype)
    dt = s.dt_fraction * COURANT * dx / scene.fluid.expected_speed
    return scene.replace(dt=dt, numerics=dataclasses.replace(scene.numerics, cg_tol=s.cg_tol))


def hydrostatic_errors(result, dx: float) -> dict:
    """Floor-load, fitted-gradient and pressure-profile errors of a still-water run at spacing ``dx`` (m),
    relative."""
    t, p_bottom = result.series["t"], result.series["p_bottom"]
    late = t >= t[-1] - min(0.2, 0.2 * t[-1]) - 1e-9
    fl = result.state.fluid
    x, p, interior = np.asarray(fl.x), np.asarray(fl.p), ~np.asarray(fl.surface) & np.asarray(fl.mask)
    slope = np.polyfit(x[interior, 1], p[interior], 1)[0]
    real, surface = np.asarray(fl.mask), np.asarray(fl.surface) & np.asarray(fl.mask)
    y_s = float(np.median(x[surface, 1])) + 0.5 * dx
    exact = RHO * G * np.maximum(y_s - x[real, 1], 0.0)
    return dict(p_bottom_error=abs(float(np.mean(p_bottom[late])) / (RHO * G * DEPTH) - 1.0),
                gradient_error=abs(-float(slope) / (RHO * G) - 1.0),
                profile_error=float(np.sqrt(np.mean((p[real] - exact) ** 2))) / (RHO * G * DEPTH))


def dam_break_errors(result, reference) -> dict:
    """Mean |front error| against the MPS curve and signed errors against every curve (relative)."""
    T = result.series["t"] * np.sqrt(2.0 * G / WIDTH)
    errors = front_errors(T, result.series["front"] / WIDTH, reference, T_max=3.0)
    out = {"front_error": errors["koshizuka_oka_mps"]["abs_pct"] / 100.0}
    for source, e in errors.items():
        out[f"front_signed_vs_{source}"] = e["signed_pct"] / 100.0
    return out


def run_one(case: str, s: Setting, t_hydrostatic: float, reference) -> dict:
    """Run one setting; a run that stops on an error is recorded as failed, not raised."""
    scene = scene_for(case, s, t_hydrostatic)
    row = dict(case=case, **dataclasses.asdict(s), dx=scene.fluid.dx, dt=scene.dt)
    t0 = time.perf_counter()
    try:
        result = jf.run(scene, save_dt=scene.t_end / 50, progress=False)
    except jf.SimulationError as e:
        return dict(row, failed=str(e), wall_s=time.perf_counter() - t0)
    row["wall_s"] = time.perf_counter() - t0
    s_ = result.summary
    row.update(particles=s_["particles"], steps=s_["steps"], compile_s=s_["compile_s"], run_s=s_["run_s"],
               cg_iterations_max=s_["cg_iterations_max"], errors=s_["errors"])
    row.update(hydrostatic_errors(result, scene.fluid.dx) if case == "hydrostatic" else dam_break_errors(result, reference))
    return row


def sweeps(spacings: tuple[int, ...], base_across: int) -> dict[str, list[Setting]]:
    """The one-at-a-time settings of each sweep (the base appears in every sweep, run once)."""
    base = Setting(across=base_across, **BASE)
    return {
        "spacing": [dataclasses.replace(base, across=n) for n in spacings],
        "cg_tol": [dataclasses.replace(base, cg_tol=t) for t in CG_TOLS],
        "dt": [dataclasses.replace(base, dt_fraction=f) for f in DT_FRACTIONS],
        "dtype": [dataclasses.replace(base, dtype=d) for d in ("float32", "float64")],
    }


def convergence_order(rows: list[dict], metric: str) -> float | None:
    """Log-log slope of ``metric`` against dx over the spacing sweep (None if under two usable runs)."""
    ok = [r for r in rows if "failed" not in r and r[metric] > 0]
    if len(ok) < 2:
        return None
    return float(np.polyfit(np.log([r["dx"] for r in ok]), np.log([r[metric] for r in ok]), 1)[0])


def pareto(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The (cost, error) points no other point beats on both, in order of cost."""
    best, front = np.inf, []
    for cost, err in sorted(points):
        if err < best:
            front.append((cost, err))
            best = err
    return front


def label(sweep: str, s: dict) -> str:
    """A short label of the setting a sweep changes."""
    return {"spacing": f"{s['across']} across", "cg_tol": f"tol {s['cg_tol']:.0e}",
            "dt": f"dt {s['dt_fraction']:g} CFL", "dtype": s["dtype"]}[sweep]


def plot(table: dict[str, list[dict]], base: Setting, metrics: dict[str, str], path: Path, title: str) -> None:
    """Error against run time, one panel per metric: the base once, each sweep's other settings with their own
    marker, and the Pareto front as a line."""
    fig, axes = plt.subplots(1, len(metrics), figsize=(5.5 * len(metrics), 4.2), squeeze=False)
    for ax, (metric, name) in zip(axes[0], metrics.items()):
        points = {}
        for k, (sweep, rows) in enumerate(table.items()):
            legend = sweep
            for r in rows:
                if "failed" in r:
                    continue
                setting = Setting(r["across"], r["cg_tol"], r["dt_fraction"], r["dtype"])
                points[setting] = (r["run_s"], r[metric])
                if setting == base:
                    continue
                ax.loglog(r["run_s"], r[metric], "osD^"[k], color=f"C{k}", mfc="none", label=legend)
                legend = None
                ax.annotate(label(sweep, r), (r["run_s"], r[metric]), fontsize=7, xytext=(3, 3),
                            textcoords="offset points")
        if base in points:
            ax.loglog(*points[base], "*", color="k", ms=9, label=f"base: {base.across} across, tol "
                      f"{base.cg_tol:.0e}, dt {base.dt_fraction:g} CFL, {base.dtype}")
        if points:
            ax.loglog(*zip(*pareto(list(points.values()))), "-", color="k", lw=0.8, alpha=0.6,
                      label="Pareto front")
        # Plain numbers with a subset of minor labels: the ranges here span one or two decades.
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_formatter(matplotlib.ticker.LogFormatter(labelOnlyBase=False))
            axis.set_minor_formatter(matplotlib.ticker.LogFormatter(labelOnlyBase=False, minor_thresholds=(2, 0.5)))
        ax.set(xlabel="run time (s, compile excluded)", ylabel=name)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def markdown(table: dict[str, list[dict]], metrics: dict[str, str]) -> str:
    """One markdown table of a case's runs (a row per distinct setting)."""
    head = ["sweep", "setting", "particles", "steps", "compile s", "run s", *metrics.values()]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for sweep, rows in table.items():
        for r in rows:
            if "failed" in r:
                lines.append(f"| {sweep} | {label(sweep, r)} | failed: {r['failed'][:80]} |"
                             + " |" * (len(head) - 3))
                continue
            values = [f"{100 * r[m]:.2g} %" for m in metrics]
            lines.append(f"| {sweep} | {label(sweep, r)} | {r['particles']} | {r['steps']} | "
                         f"{r['compile_s']:.1f} | {r['run_s']:.1f} | " + " | ".join(values) + " |")
    return "\n".join(lines)


METRICS = {
    "hydrostatic": {"p_bottom_error": "|p_bottom / ρgH − 1|", "gradient_error": "|∂p/∂y / ρg − 1|",
                    "profile_error": "RMS(p − ρg(y_s − y)) / ρgH"},
    "dam_break": {"front_error": "mean |Z/L − MPS| / MPS, T ≤ 3"},
}


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    size = p.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="10 and 20 across, base 10, 0.5 s of still water")
    size.add_argument("--full", action="store_true", help="add 80 across to the spacing sweep")
    p.add_argument("--cases", default="hydrostatic,dam_break",
                   help="comma-separated subset of hydrostatic, dam_break, frame")
    p.add_argument("--reference", default=str(DEFAULT_REF), help="reference CSV (source,T,Z_over_L)")
    return p.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    spacings, base_across, t_hydrostatic = (
        ((10, 20), 10, 0.5) if args.quick else ((10, 20, 40, 80), 20, 1.0) if args.full else ((10, 20, 40), 20, 1.0))
    reference = load_reference(args.reference)
    suffix = "_quick" if args.quick else "_full" if args.full else ""
    command = "python benchmarks/accuracy_vs_cost.py " + " ".join(sys.argv[1:] if argv is None else argv)
    info = machine()
    report = {"command": command, "machine": info, "cases": {}}
    RESULTS.mkdir(parents=True, exist_ok=True)
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    if "frame" in cases:
        import accuracy_frame

        accuracy_frame.main()  # writes its own accuracy_frame.json and .png
        cases.remove("frame")
        if not cases:
            return
    for case in cases:
        done: dict[Setting, dict] = {}
        table = {}
        for sweep, settings in sweeps(spacings, base_across).items():
            for s in settings:
                if s not in done:
                    print(f"[accuracy_vs_cost] {case}: {s}", flush=True)
                    done[s] = run_one(case, s, t_hydrostatic, reference)
                    print("   ", {k: v for k, v in done[s].items() if k.endswith(("_s", "error", "failed"))},
                          flush=True)
            table[sweep] = [done[s] for s in settings]
        orders = {m: convergence_order(table["spacing"], m) for m in METRICS[case]}
        md = markdown(table, METRICS[case])
        print(f"\n{case}:\n{md}\nobserved order in dx: "
              + ", ".join(f"{m} {'—' if o is None else f'{o:.2f}'}" for m, o in orders.items()) + "\n")
        png = RESULTS / f"accuracy_vs_cost_{case}{suffix}.png"
        plot(table, Setting(across=base_across, **BASE), METRICS[case], png,
             f"{case}: error against run time ({info['cpus']} CPUs, jax {info['jax']} {info['backend']})")
        report["cases"][case] = {"sweeps": table, "convergence_order": orders, "table_markdown": md,
                                 "plot": png.name}
    out = RESULTS / f"accuracy_vs_cost{suffix}.json"
    out.write_text(json.dumps(report, indent=1))
    print(f"machine: {info['platform']}, {info['cpus']} CPUs, jax {info['jax']} ({info['backend']}), "
          f"load average at the start {info['load_average_1min']:.1f}\nwrote {out.relative_to(HERE.parent)}")


if __name__ == "__main__":
    main()
