"""2D dam break in jaxfsi through its public API, writing the same JSON record as the peer scripts.

Water column of width L and height 2L at the left wall of jaxfsi's dam-break tank, dry bed.
Usage (in the project's environment): python jaxfsi_dam_break.py --n 50 --out run.json

The front is taken both ways: with the peers' shared definition (``_front.surge_front``) on the particle positions
of every saved frame (written to HDF5 and read back), which is what the comparison uses, and from jaxfsi's own
``front`` probe (``Z_over_L_probe``). Compile and run times are those ``result.summary`` reports: ``compile_s`` (the ahead-of-time compile of the time
step, cold unless JAX's persistent cache is on) and ``run_s`` (the chunks of steps, compile excluded).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import math
import os
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _front import rates, surge_front, write_record  # noqa: E402

G = 9.81


def _shared_front(frame: dict, dx: float) -> float:
    """The peers' front definition on one saved frame (m from the back wall at x = 0, bed at y = 0)."""
    x = frame["fluid/x"]
    return surge_front(x[:, 0], x[:, 1], x_wall=0.0, y_bed=0.0, dx=dx)


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=int, default=50, help="particles across the column width L (dx = L/n)")
    p.add_argument("--width", type=float, default=1.0, help="column width L in m (the peers use L = 1 m)")
    p.add_argument("--T-end", type=float, default=3.0, help="end of the run in T = t*sqrt(2g/L)")
    p.add_argument("--save-dT", type=float, default=0.05, help="output interval in T")
    p.add_argument("--out", default="jaxfsi_dam_break.json")
    return p.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    import numpy as np

    import jaxfsi as jf
    from jaxfsi.io.hdf5 import read_frame

    L = args.width
    dx = L / args.n
    Tfac = math.sqrt(2.0 * G / L)
    t_end, save_dt = args.T_end / Tfac, args.save_dT / Tfac
    scene = jf.scenes.dam_break(dim=2, width=L, dx=dx)

    # Other jobs on a shared machine slow the wall clock; the load before and the CPU time used say how much.
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as out:
        t0, cpu0 = time.perf_counter(), time.process_time()
        result = jf.run(scene, t_end=t_end, save_dt=save_dt, out=out)
        total_s, cpu_s = time.perf_counter() - t0, time.process_time() - cpu0
        shared = [_shared_front(read_frame(result.out / "output.h5", i), dx)
                  for i in range(len(result.series["t"]))]
    summary = dict(result.summary)
    compile_s, wall_s, steps, n_fluid = (summary[k] for k in ("compile_s", "run_s", "steps", "particles"))
    t = np.asarray(result.series["t"], dtype=float)
    probe = np.asarray(result.series["front"], dtype=float)
    t_sim = float(t[-1])
    rec = {
        "code": f"jaxfsi {importlib.metadata.version('jaxfsi')}", "scheme": "stabilized ISPH + IERP walls",
        "n_across_L": args.n, "dx_over_L": 1.0 / args.n, "width_m": L, "n_fluid": n_fluid, "n_total": n_fluid,
        "steps": steps, "t_end": t_sim, "T_end": t_sim * Tfac, "compile_s": compile_s,
        "compile_note": "result.summary['compile_s']: ahead-of-time compile of the chunk of steps",
        "wall_s": wall_s, "total_s": total_s, "cpu_s_total": cpu_s, "load_average_1min_before": load,
        **rates(n_fluid, steps, wall_s, t_sim),
        "front_definition": "shared (_front.surge_front) on the saved frames; Z_over_L_probe: jaxfsi's 'front' probe",
        "T": (t * Tfac).tolist(), "Z_over_L": (np.asarray(shared) / L).tolist(),
        "Z_over_L_probe": (probe / L).tolist(), "summary": summary,
    }
    write_record(args.out, rec)
    print(f"jaxfsi: N_fluid={n_fluid} dx=L/{args.n} steps={steps} compile={compile_s:.1f}s run={wall_s:.1f}s "
          f"({rec['wall_per_sim_s']:.1f} s per simulated s) front(T_end)={rec['Z_over_L'][-1]:.3f} L")


if __name__ == "__main__":
    main()
