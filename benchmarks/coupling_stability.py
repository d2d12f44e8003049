"""Stability of the staggered coupling against the added-mass ratio and the structure's stiffness.

``retaining_column`` (2D, still water of depth H = 0.2 m against a cantilever of thickness
d = 0.04 m, 20 particles over H) with the column's density ρ_s and Young's modulus E swept. The
nominal added-mass ratio is ρ_f H / (ρ_s d) (the water a wall of height H pushes against per unit
of its own mass); ω₁Δt is the dry first mode's frequency times the step. Each case runs ``--t-end``
seconds with one fluid pass per step (CSS) and with ``--passes`` fixed-point passes, and records
whether it finished, the step it failed at, the largest tip deflection over the static one and the
fluid's largest kinetic energy.

    python benchmarks/coupling_stability.py                 # the default grid, tens of minutes
    python benchmarks/coupling_stability.py --E 1e10 1e8 --rho 1000

Writes ``benchmarks/results/coupling_stability.json`` and prints a table.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path

import jax
import numpy as np

import jaxfsi as jf

RESULTS = Path(__file__).resolve().parent / "results"
DEPTH, THICKNESS, RHO_F, G = 0.2, 0.04, 1000.0, 9.81


def static_tip(E: float, length: float) -> float:
    """Tip deflection (m) of the cantilever under the hydrostatic triangle (Timoshenko)."""
    ei, kga = E * THICKNESS**3 / 12, 5 / 6 * E / 2.6 * THICKNESS
    w0 = RHO_F * G * DEPTH
    return (w0 * DEPTH**4 / (30 * ei) + w0 * DEPTH**3 / (24 * ei) * (length - DEPTH)
            + w0 * DEPTH**2 / (6 * kga))


def case(E: float, rho: float, passes: int, t_end: float) -> dict:
    scene = jf.scenes.retaining_column(depth=DEPTH, dx=DEPTH / 20, thickness=THICKNESS, E=E,
                                       rho=rho, t_end=t_end)
    scene = scene.replace(coupling=jf.CouplingSpec(iterations=passes))
    length = scene.params["height"]
    omega = 1.875**2 * math.sqrt(E * THICKNESS**2 / 12 / (rho * length**4))
    row = {"E": E, "rho_s": rho, "passes": passes,
           "added_mass_ratio": RHO_F * DEPTH / (rho * THICKNESS), "omega1_dt": omega * scene.dt}
    t0 = time.perf_counter()
    try:
        result = jf.run(scene, save_dt=0.005, progress=False)
        row.update(stable=True, failed_at=None,
                   tip_over_static=float(np.max(np.abs(result.series["tip_dx"]))
                                         / static_tip(E, length)),
                   peak_kinetic=float(np.max(result.series["kinetic_energy"])))
    except jf.SimulationError as error:
        row.update(stable=False, failed_at=str(error).split(":")[1].strip(), tip_over_static=None,
                   peak_kinetic=None)
    row["wall_s"] = time.perf_counter() - t0
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--E", type=float, nargs="+", default=[1e10, 1e9, 1e8, 3.2e7])
    ap.add_argument("--rho", type=float, nargs="+", default=[10000.0, 1000.0, 357.0])
    ap.add_argument("--passes", type=int, default=4)
    ap.add_argument("--t-end", type=float, default=0.3)
    args = ap.parse_args()
    rows = [case(E, rho, passes, args.t_end) for E in args.E for rho in args.rho
            for passes in (1, args.passes)]
    record = {"scene": "retaining_column", "depth": DEPTH, "thickness": THICKNESS, "dx": DEPTH / 20,
              "t_end": args.t_end,
              "machine": {"cpus": os.cpu_count(), "processor": platform.processor() or platform.machine(),
                          "jax": jax.__version__},
              "rows": rows}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "coupling_stability.json").write_text(json.dumps(record, indent=2))
    print(f"{'E (Pa)':>9} {'ρ_s':>7} {'m_a/m_s':>8} {'ω₁Δt':>6} {'passes':>6}  result")
    for r in rows:
        what = (f"stable, tip ≤ {r['tip_over_static']:.2f}× static" if r["stable"]
                else f"failed {r['failed_at']}")
        print(f"{r['E']:9.2g} {r['rho_s']:7.0f} {r['added_mass_ratio']:8.2f} {r['omega1_dt']:6.2f} "
              f"{r['passes']:6d}  {what}")


if __name__ == "__main__":
    main()
