"""Dam break through an elastic gate (Antoci, Gallati & Sibilla 2007; 2D) at several resolutions.

    python benchmarks/elastic_gate.py                       # dx = 10, 5, 2.5 mm to 0.4 s
    python benchmarks/elastic_gate.py --dx 0.01 --t-end 0.2

Runs ``jf.scenes.elastic_gate`` (E = 10 MPa, ν = 0.4, the plane-strain modulus E/(1 − ν²), three
fluid passes a step) once per resolution, and writes ``benchmarks/results/elastic_gate.json``
(per run: the tip's horizontal and vertical peaks and their times, the tip at 0.4 s, particles,
steps, compile and stepping time, errors, machine) and ``elastic_gate.png`` (the tip's
displacements against time with the published band). The reference is a band, not a curve
(``shared/reference/elastic_gate.md``): peak horizontal tip displacement 40–45 mm, peak rise
15–20 mm; one peer's regression record reads 45.1 mm at its peak and about 31 mm at 0.4 s.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import jax
import numpy as np

import jaxfsi as jf

RESULTS = Path(__file__).resolve().parent / "results"
#: The published band of the tip's peak displacements (m): horizontal, vertical.
BAND_DX, BAND_DY = (0.040, 0.045), (0.015, 0.020)


def one_run(dx: float, t_end: float, iterations: int) -> tuple[dict, dict]:
    """Run the gate at spacing ``dx`` (m) to ``t_end`` (s); the report and the tip's histories
    (None, and the report says why, where the run stopped on an error)."""
    scene = jf.scenes.elastic_gate(dx=dx, t_end=t_end, iterations=iterations)
    start = time.perf_counter()
    try:
        result = jf.run(scene, save_dt=0.005, progress=True)
    except jf.SimulationError as failure:  # a resolution that fails is a result too
        return dict(dx=dx, iterations=iterations, failed=str(failure),
                    wall_s=time.perf_counter() - start), None
    wall = time.perf_counter() - start
    t = np.asarray(result.series["t"])
    tip_dx, tip_dy = np.asarray(result.series["tip_dx"]), np.asarray(result.series["tip_dy"])
    k, m = int(np.argmax(tip_dx)), int(np.argmax(tip_dy))
    report = dict(
        dx=dx, iterations=iterations, t_end=float(result.state.t),
        particles=int(result.summary["particles"]), steps=int(result.summary["steps"]),
        peak_tip_dx=float(tip_dx[k]), peak_tip_dx_time=float(t[k]),
        peak_tip_dy=float(tip_dy[m]), peak_tip_dy_time=float(t[m]),
        tip_dx_end=float(tip_dx[-1]),
        in_band=bool(BAND_DX[0] <= tip_dx[k] <= BAND_DX[1]),
        wall_s=wall, compile_s=result.summary["compile_s"], run_s=result.summary["run_s"],
        errors=result.summary["errors"],
    )
    return report, dict(t=t.tolist(), tip_dx=tip_dx.tolist(), tip_dy=tip_dy.tolist())


def figure(histories: dict, path: Path):
    """The tip's displacements (mm) against time, one line per resolution, the band shaded."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_x, ax_y) = plt.subplots(1, 2, figsize=(10, 3.6), sharex=True)
    for label, h in histories.items():
        ax_x.plot(h["t"], 1e3 * np.asarray(h["tip_dx"]), label=label)
        ax_y.plot(h["t"], 1e3 * np.asarray(h["tip_dy"]), label=label)
    for ax, band, name in ((ax_x, BAND_DX, "horizontal"), (ax_y, BAND_DY, "vertical")):
        ax.axhspan(1e3 * band[0], 1e3 * band[1], color="0.85", label="published peak band")
        ax.set_xlabel("t (s)")
        ax.set_ylabel(f"tip {name} displacement (mm)")
    ax_x.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, nargs="+", default=[0.01, 0.005, 0.0025])
    ap.add_argument("--t-end", type=float, default=0.4)
    ap.add_argument("--iterations", type=int, default=3, help="fluid passes per step")
    ap.add_argument("--out", default=str(RESULTS))
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs, histories = [], {}
    for dx in args.dx:
        report, history = one_run(dx, args.t_end, args.iterations)
        runs.append(report)
        if history is not None:
            histories[f"dx = {1e3 * dx:g} mm"] = history
        print(json.dumps(report, indent=2), flush=True)
    machine = dict(platform=platform.platform(), processor=platform.processor(),
                   devices=[str(d) for d in jax.devices()], jax=jax.__version__)
    (out / "elastic_gate.json").write_text(json.dumps(
        dict(band_tip_dx=BAND_DX, band_tip_dy=BAND_DY, runs=runs, histories=histories,
             machine=machine), indent=2))
    figure(histories, out / "elastic_gate.png")


if __name__ == "__main__":
    main()
