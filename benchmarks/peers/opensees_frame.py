"""Frames side by side: jaxfsi (ASI-Gauss) and OpenSees (openseespy, fibre force-based elements).

Two problems, both 2D, small-displacement theory (OpenSees: Linear transformation; jaxfsi:
``geometric_nonlinearity=False``, the scenes' default for these):

* cantilever, L = 2 m, 0.05 × 0.05 m steel, tip load 1 kN: tip deflection against
  P L³/(3EI) + P L/(κGA), κ = 5/6 (OpenSees' elements have no shear deformation, which is
  4.9e-4 of the total here);
* fixed-base portal, h = span = 2 m, 0.1 × 0.1 m, σy = 235 MPa, pushed at its top-left corner by
  displacement control to h/25 in 400 steps: peak and final (plateau) lateral load against the sway
  mechanism's 4 Mp/h, wall time per pushover and per step.

jaxfsi: two elements per member (ASI-Gauss), the library scenes; OpenSees: one forceBeamColumn per
member, 5 Gauss–Lobatto points, a fibre section of 40 layers over the depth (elastic–perfectly
plastic), Newton, NormDispIncr 1e-10, BandGeneral. A vmapped batch of 64 jaxfsi portals (σy spread
±20 %) is timed against 64 sequential jaxfsi runs and against 64 OpenSees runs.

    python benchmarks/peers/opensees_frame.py        # with the project's venv; runs OpenSees in
                                                     # .venvs/opensees (setup_opensees.sh)

Writes ``benchmarks/results/opensees_frame.json`` and prints a table. ``--engine opensees`` (used
internally, in the OpenSees venv) prints the OpenSees half as JSON.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE.parents[0] / "results"
OPENSEES_PYTHON = HERE / ".venvs" / "opensees" / "bin" / "python"

E, NU, SIGMA_Y = 2.05e11, 0.3, 2.35e8
CANT_L, CANT_SIDE, CANT_P = 2.0, 0.05, 1e3
PORTAL_H, PORTAL_SPAN, PORTAL_SIDE, PORTAL_STEPS = 2.0, 2.0, 0.1, 400
BATCH = 64
MP = SIGMA_Y * PORTAL_SIDE**3 / 4.0


def cantilever_exact() -> float:
    """P L³/(3EI) + P L/(κGA), κ = 5/6 (m)."""
    i, a, g = CANT_SIDE**4 / 12.0, CANT_SIDE**2, E / (2.0 * (1.0 + NU))
    return CANT_P * CANT_L**3 / (3.0 * E * i) + CANT_P * CANT_L / (5.0 / 6.0 * g * a)


def _median(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


# --------------------------------------------------------------------------------------------- OpenSees
def _opensees_section(ops, side, fibres):
    ops.uniaxialMaterial("ElasticPP", 1, E, SIGMA_Y / E)
    ops.section("Fiber", 1)
    ops.patch("rect", 1, fibres, 1, -side / 2, -side / 2, side / 2, side / 2)
    ops.beamIntegration("Lobatto", 1, 1, 5)


def _opensees_common(ops):
    ops.system("BandGeneral")
    ops.numberer("RCM")
    ops.constraints("Plain")
    ops.test("NormDispIncr", 1e-10, 50)
    ops.algorithm("Newton")


def opensees_cantilever(fibres):
    import openseespy.opensees as ops

    ops.wipe()
    ops.model("basic", "-ndm", 2, "-ndf", 3)
    ops.node(1, 0.0, 0.0)
    ops.node(2, CANT_L, 0.0)
    ops.fix(1, 1, 1, 1)
    ops.geomTransf("Linear", 1)
    _opensees_section(ops, CANT_SIDE, fibres)
    ops.element("forceBeamColumn", 1, 1, 2, 1, 1)
    ops.timeSeries("Linear", 1)
    ops.pattern("Plain", 1, 1)
    ops.load(2, 0.0, -CANT_P, 0.0)
    _opensees_common(ops)
    ops.integrator("LoadControl", 1.0)
    ops.analysis("Static")
    assert ops.analyze(1) == 0
    return -ops.nodeDisp(2, 2)


def opensees_portal(fibres):
    """Pushover; returns (lateral loads, drifts) per step."""
    import openseespy.opensees as ops

    ops.wipe()
    ops.model("basic", "-ndm", 2, "-ndf", 3)
    xy = ((0.0, 0.0), (0.0, PORTAL_H), (PORTAL_SPAN / 2, PORTAL_H), (PORTAL_SPAN, PORTAL_H), (PORTAL_SPAN, 0.0))
    for k, (x, y) in enumerate(xy):
        ops.node(k + 1, x, y)
    ops.fix(1, 1, 1, 1)
    ops.fix(5, 1, 1, 1)
    ops.geomTransf("Linear", 1)
    _opensees_section(ops, PORTAL_SIDE, fibres)
    for k in range(4):  # the same four members as jaxfsi's portal (the beam meets at midspan)
        ops.element("forceBeamColumn", k + 1, k + 1, k + 2, 1, 1)
    ops.timeSeries("Linear", 1)
    ops.pattern("Plain", 1, 1)
    ops.load(2, 1.0, 0.0, 0.0)
    _opensees_common(ops)
    ops.integrator("DisplacementControl", 2, 1, PORTAL_H / 25.0 / PORTAL_STEPS)
    ops.analysis("Static")
    loads, drifts = [], []
    for _ in range(PORTAL_STEPS):
        assert ops.analyze(1) == 0
        loads.append(ops.getLoadFactor(1))
        drifts.append(ops.nodeDisp(2, 1))
    return loads, drifts


def opensees_half(repeats, fibres):
    import openseespy.opensees as ops

    tip = opensees_cantilever(fibres)
    portal_s, (loads, _) = _median(lambda: opensees_portal(fibres), repeats)
    seq_s, _ = _median(lambda: [opensees_portal(fibres) for _ in range(BATCH)], 1)
    return dict(version=ops.version(), fibres=fibres, cantilever_tip=tip, portal_peak=max(loads),
                portal_final=loads[-1], portal_s=portal_s, portal_step_ms=1e3 * portal_s / PORTAL_STEPS,
                sequential_64_s=seq_s)


# --------------------------------------------------------------------------------------------- jaxfsi
def jaxfsi_half(repeats):
    import jaxfsi  # noqa: F401
    import equinox as eqx
    import jax
    import jax.numpy as jnp
    import numpy as np

    from jaxfsi.frame import build_frame, run_frame
    from jaxfsi.scenes.frames import cantilever, portal_frame

    scene = cantilever(load=CANT_P, steps=1, geometric_nonlinearity=False)
    ph, mo, st = build_frame(scene.frame, dim=2, dtype="float64", dt=scene.dt, gravity=scene.gravity)
    final, _, err = run_frame(ph, mo, st, 1, dt=scene.dt, gravity=scene.gravity, keep_history=False)
    tip = -float(final.x[1, 1] - mo.X0[1, 1])

    scene = portal_frame(steps=PORTAL_STEPS)
    ph, mo, st = build_frame(scene.frame, dim=2, dtype="float64", dt=scene.dt, gravity=scene.gravity)

    def pushover(model, state):
        _, hist, errors = run_frame(ph, model, state, PORTAL_STEPS, dt=scene.dt, gravity=scene.gravity)
        return hist.load_factor, errors

    t0 = time.perf_counter()
    single = jax.jit(pushover).lower(mo, st).compile()
    compile_s = time.perf_counter() - t0
    loads, errors = single(mo, st)
    portal_s, _ = _median(lambda: jax.block_until_ready(single(mo, st)), repeats)

    models = jax.vmap(lambda s: eqx.tree_at(lambda m: m.sigma_y, mo, mo.sigma_y * s))(jnp.linspace(0.8, 1.2, BATCH))
    t0 = time.perf_counter()
    batched = jax.jit(jax.vmap(pushover, in_axes=(0, None))).lower(models, st).compile()
    vmap_compile_s = time.perf_counter() - t0
    pick = [jax.tree.map(lambda a, k=k: a[k], models) for k in range(BATCH)]
    seq_s, _ = _median(lambda: jax.block_until_ready([single(m, st) for m in pick]), 1)
    vmap_s, (batch_loads, batch_err) = _median(lambda: jax.block_until_ready(batched(models, st)), repeats)
    loads = np.asarray(loads)
    return dict(version=importlib.metadata.version("jaxfsi"), jax=jax.__version__, cantilever_tip=tip, cantilever_errors=int(err),
                portal_peak=float(loads.max()), portal_final=float(loads[-1]), portal_errors=int(errors),
                compile_s=compile_s, portal_s=portal_s, portal_step_ms=1e3 * portal_s / PORTAL_STEPS,
                sequential_64_s=seq_s, vmap_compile_s=vmap_compile_s, vmap_64_s=vmap_s,
                batch_errors=int(np.bitwise_or.reduce(np.asarray(batch_err))))


# --------------------------------------------------------------------------------------------- report
def compare(js, os_, machine):
    exact, collapse = cantilever_exact(), 4.0 * MP / PORTAL_H
    rows = dict(
        cantilever_tip_error=dict(jaxfsi=js["cantilever_tip"] / exact - 1, opensees=os_["cantilever_tip"] / exact - 1),
        portal_peak_over_4Mp_h=dict(jaxfsi=js["portal_peak"] / collapse, opensees=os_["portal_peak"] / collapse),
        portal_final_over_4Mp_h=dict(jaxfsi=js["portal_final"] / collapse, opensees=os_["portal_final"] / collapse),
        pushover_s=dict(jaxfsi=js["portal_s"], opensees=os_["portal_s"]),
        step_ms=dict(jaxfsi=js["portal_step_ms"], opensees=os_["portal_step_ms"]),
        batch_64_s=dict(jaxfsi_vmap=js["vmap_64_s"], jaxfsi_sequential=js["sequential_64_s"],
                        opensees_sequential=os_["sequential_64_s"]))
    acc_j = abs(js["portal_final"] / collapse - 1)
    acc_o = abs(os_["portal_final"] / collapse - 1)
    goals = dict(
        as_accurate=dict(met=acc_j <= acc_o and abs(rows["cantilever_tip_error"]["jaxfsi"])
                         <= abs(rows["cantilever_tip_error"]["opensees"]),
                         detail=f"plateau error {acc_j:.2e} vs {acc_o:.2e}; tip error "
                                f"{rows['cantilever_tip_error']['jaxfsi']:.1e} vs {rows['cantilever_tip_error']['opensees']:.1e}"),
        single_within_2x=dict(met=js["portal_step_ms"] <= 2.0 * os_["portal_step_ms"],
                              detail=f"{js['portal_step_ms']:.3f} ms vs {os_['portal_step_ms']:.3f} ms per step "
                                     f"({js['portal_step_ms'] / os_['portal_step_ms']:.1f}×)"),
        batch_10x_opensees=dict(met=os_["sequential_64_s"] / js["vmap_64_s"] >= 10.0,
                                detail=f"64 pushovers: vmap {js['vmap_64_s']:.3f} s vs OpenSees sequential "
                                       f"{os_['sequential_64_s']:.3f} s ({os_['sequential_64_s'] / js['vmap_64_s']:.1f}×); "
                                       f"vs jaxfsi sequential {js['sequential_64_s']:.3f} s "
                                       f"({js['sequential_64_s'] / js['vmap_64_s']:.1f}×)"))
    return dict(machine=machine, command="python benchmarks/peers/opensees_frame.py", exact_tip=exact,
                collapse_4Mp_h=collapse, jaxfsi=js, opensees=os_, rows=rows, goals=goals)


def print_table(rec):
    m, r = rec["machine"], rec["rows"]
    print(f"\n{rec['command']} — {m['processor']}, {m['cores']} cores, jax {rec['jaxfsi']['jax']}, "
          f"OpenSees {rec['opensees']['version']}\n")
    print("| quantity | jaxfsi ASI-Gauss (2 el./member) | OpenSees forceBeamColumn fibre (1 el./member) |")
    print("| --- | --- | --- |")
    print(f"| cantilever tip deflection, relative error | {r['cantilever_tip_error']['jaxfsi']:.1e} | "
          f"{r['cantilever_tip_error']['opensees']:.1e} |")
    print(f"| portal peak load / (4 Mp/h) | {r['portal_peak_over_4Mp_h']['jaxfsi']:.4f} | "
          f"{r['portal_peak_over_4Mp_h']['opensees']:.4f} |")
    print(f"| portal load at drift h/25 / (4 Mp/h) | {r['portal_final_over_4Mp_h']['jaxfsi']:.4f} | "
          f"{r['portal_final_over_4Mp_h']['opensees']:.4f} |")
    print(f"| pushover, 400 steps (s) | {r['pushover_s']['jaxfsi']:.3f} | {r['pushover_s']['opensees']:.3f} |")
    print(f"| time per step (ms) | {r['step_ms']['jaxfsi']:.3f} | {r['step_ms']['opensees']:.3f} |")
    print(f"| 64 pushovers (s) | vmap {r['batch_64_s']['jaxfsi_vmap']:.3f}, sequential "
          f"{r['batch_64_s']['jaxfsi_sequential']:.3f} | sequential {r['batch_64_s']['opensees_sequential']:.3f} |")
    print(f"\njaxfsi compile: single {rec['jaxfsi']['compile_s']:.1f} s, batch {rec['jaxfsi']['vmap_compile_s']:.1f} s")
    for name, g in rec["goals"].items():
        print(f"goal {name}: {'met' if g['met'] else 'NOT met'} — {g['detail']}")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--engine", choices=("both", "opensees"), default="both")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--fibres", type=int, default=40, help="fibre layers over the section depth (OpenSees)")
    p.add_argument("--out", default=str(RESULTS / "opensees_frame.json"))
    args = p.parse_args()
    if args.engine == "opensees":
        print(json.dumps(opensees_half(args.repeats, args.fibres)))
        return
    if not OPENSEES_PYTHON.exists():
        subprocess.run(["bash", str(HERE / "setup_opensees.sh")], check=True)
    out = subprocess.run([str(OPENSEES_PYTHON), __file__, "--engine", "opensees", "--repeats", str(args.repeats),
                          "--fibres", str(args.fibres)], check=True, capture_output=True, text=True).stdout
    os_ = json.loads(next(line for line in out.splitlines() if line.startswith("{")))  # OpenSees adds its own lines
    sys.path.insert(0, str(HERE.parents[0]))
    from frame_throughput import machine

    rec = compare(jaxfsi_half(args.repeats), os_, machine())
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(rec, indent=1))
    print_table(rec)


if __name__ == "__main__":
    main()
