"""Fluid–structure coupling (paper §4): beam members as moving IERP walls (eq. (24)) and the
fluid's reaction on them as nodal loads (eqs. (25)–(27)), stepped by the CSS staggered scheme.

The fluid knows no beams and the frame knows no fluid: this package maps one onto the other.
"""
