"""Checks shared by the coupled fluid–frame tests (2D)."""

from __future__ import annotations

import numpy as np


def inside_members(x, nodes, conn, half, margin):
    """Which of the points ``x`` (n, 2; m) lie inside a member: for any element (a, b) of
    ``conn`` on the node positions ``nodes`` (m), projected onto its axis, strictly between its
    end nodes along it and nearer its axis than ``half`` − ``margin`` across it (``half``: half
    the section depth, m; ``margin``: how far inside the faces counts, m). Returns a bool (n,)."""
    x = np.asarray(x)
    inside = np.zeros(len(x), bool)
    for a, b in conn:
        axis = nodes[b, :2] - nodes[a, :2]
        length = np.linalg.norm(axis)
        t = axis / length
        rel = x - nodes[a, :2]
        along, across = rel @ t, rel @ np.array([-t[1], t[0]])
        inside |= (along > 0) & (along < length) & (np.abs(across) < half - margin)
    return inside
