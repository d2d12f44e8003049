"""Reference data shipped with jaxfsi, for validation and plots.

``dam_break_front()`` gives the surge-front curves of the 2D dam break (a column L wide and 2L high):
the experiments of Martin & Moyce (1952) and of Koshizuka & Oka (1996), and Koshizuka & Oka's
instant-release MPS solution, digitised (sources in the CSV's header).
"""

from __future__ import annotations

import csv
from importlib import resources

import numpy as np


def dam_break_front() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{source: (T, Z/L)} with T = t·sqrt(2g/L) and Z the front's distance from the back wall;
    sources ``martin_moyce``, ``koshizuka_oka`` (experiments) and ``koshizuka_oka_mps``."""
    text = (resources.files("jaxfsi") / "data" / "dam_break_front.csv").read_text()
    rows = [r for r in csv.reader(text.splitlines()) if r and not r[0].startswith("#")]
    out: dict[str, list[tuple[float, float]]] = {}
    for source, t, z in rows[1:]:  # rows[0] is the column header
        out.setdefault(source, []).append((float(t), float(z)))
    return {k: tuple(np.array(v).T) for k, v in out.items()}
