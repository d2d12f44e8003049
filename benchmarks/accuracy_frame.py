"""What accuracy costs, frame part: ASI-Gauss against conventional (centre-integration) linear
Timoshenko elements, error against mesh, load step and wall time.

* Cantilever, L = 2 m, 0.05 × 0.05 m steel, tip load 1 kN, linear theory: tip deflection against
  P L³/(3EI) + P L/(κGA) with 2, 4, 8, 16 elements along the beam (1, 2, 4, 8 element pairs).
* Fixed-base portal, h = span = 2 m, 0.1 × 0.1 m, σy = 235 MPa, pushover to h/25: the plateau
  and the peak load against the sway mechanism's 4 Mp/h, and the elastic sway stiffness, with 2,
  4, 8 elements per member at 100 pushover steps, and with 2 elements per member at 25 to 400
  steps (the peak overshoots the plateau by up to one load increment: hinges are event-driven).

Each wall time is the median of 3 runs of an AOT-compiled solve (compile excluded).

    python benchmarks/accuracy_frame.py

Writes ``benchmarks/results/accuracy_frame.json`` and ``accuracy_frame.png`` and prints tables.
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from pathlib import Path

import jaxfsi  # noqa: F401
import jax
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from jaxfsi.frame import build_frame, run_frame  # noqa: E402
from jaxfsi.scenes.frames import cantilever, portal_frame  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from frame_throughput import machine  # noqa: E402
from peers.opensees_frame import MP, PORTAL_H, cantilever_exact  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
INTEGRATIONS = ("asi_gauss", "conventional")


def _solve(scene, repeats=3):
    """(history, model, median wall time s) of a scene's full run."""
    ph, mo, st = build_frame(scene.frame, dim=scene.dim, dtype="float64", dt=scene.dt, gravity=scene.gravity)
    n = int(round(scene.t_end / scene.dt))
    exe = jax.jit(lambda m, s: run_frame(ph, m, s, n, dt=scene.dt, gravity=scene.gravity)).lower(mo, st).compile()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        _, hist, err = jax.block_until_ready(exe(mo, st))
        times.append(time.perf_counter() - t0)
    assert int(err) == 0, int(err)
    return hist, mo, statistics.median(times)


def tip_study():
    rows = []
    for integration in INTEGRATIONS:
        for members in (1, 2, 4, 8):
            scene = cantilever(members=members, steps=1, geometric_nonlinearity=False, integration=integration)
            hist, mo, wall = _solve(scene)
            tip = -float(hist.x[-1, members, 1] - mo.X0[members, 1])
            rows.append(dict(case="cantilever_tip", integration=integration, elements=2 * members,
                             error=tip / cantilever_exact() - 1, wall_s=wall))
    return rows


def collapse_study():
    rows = []
    collapse = 4.0 * MP / PORTAL_H
    for integration in INTEGRATIONS:
        for per_member, steps in ((2, 100), (4, 100), (8, 100), (2, 25), (2, 50), (2, 200), (2, 400)):
            scene = portal_frame(elements_per_member=per_member, steps=steps)
            spec = scene.frame.__class__(**{**scene.frame.__dict__, "integration": integration})
            hist, mo, wall = _solve(scene.replace(frame=spec))
            lam = np.asarray(hist.load_factor)
            # elastic sway stiffness from the first step; ASI-Gauss is exact for the members'
            # linear moments, so its value at any mesh is the reference
            stiffness = lam[0] / float(hist.x[0, 1, 0] - mo.X0[1, 0])
            rows.append(dict(case="portal_collapse", integration=integration, elements_per_member=per_member,
                             steps=steps, error=float(lam[-1]) / collapse - 1, peak_error=float(lam.max()) / collapse - 1,
                             stiffness=stiffness, wall_s=wall))
    reference = next(r["stiffness"] for r in rows if r["integration"] == "asi_gauss")
    for r in rows:
        r["stiffness_error"] = r["stiffness"] / reference - 1
    return rows


def plot(rows, path):
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, case, key, title in ((axes[0], "cantilever_tip", "error", "cantilever tip deflection"),
                                 (axes[1], "portal_collapse", "peak_error", "portal peak load vs 4 Mp/h")):
        for integration, marker in zip(INTEGRATIONS, "os"):
            sel = [r for r in rows if r["case"] == case and r["integration"] == integration]
            err = np.maximum(np.abs([r[key] for r in sel]), 1e-16)
            ax.loglog([r["wall_s"] for r in sel], err, marker, label=integration.replace("_", "-"))
        ax.set_xlabel("wall time per solve (s)")
        ax.set_ylabel("|relative error|")
        ax.set_title(title)
        ax.legend()
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main():
    rows = tip_study() + collapse_study()
    RESULTS.mkdir(parents=True, exist_ok=True)
    record = dict(machine=machine(), command="python benchmarks/accuracy_frame.py", rows=rows)
    (RESULTS / "accuracy_frame.json").write_text(json.dumps(record, indent=1))
    plot(rows, RESULTS / "accuracy_frame.png")
    m = record["machine"]
    print(f"\n{record['command']} — {m['processor']}, {m['cores']} cores, jax {m['jax']}\n")
    print("| cantilever tip | elements | error | wall (ms) |\n| --- | --- | --- | --- |")
    for r in rows:
        if r["case"] == "cantilever_tip":
            print(f"| {r['integration']} | {r['elements']} | {r['error']:+.2e} | {1e3 * r['wall_s']:.2f} |")
    print("\n| portal | elements / member | pushover steps | plateau / (4 Mp/h) − 1 | peak / (4 Mp/h) − 1 | "
          "elastic stiffness error | wall (ms) |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        if r["case"] == "portal_collapse":
            print(f"| {r['integration']} | {r['elements_per_member']} | {r['steps']} | {r['error']:+.2e} | "
                  f"{r['peak_error']:+.2e} | {r['stiffness_error']:+.2e} | {1e3 * r['wall_s']:.1f} |")


if __name__ == "__main__":
    main()
