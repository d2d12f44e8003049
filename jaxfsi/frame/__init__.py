"""Beam frames: linear Timoshenko elements with ASI-Gauss elasto-plasticity, corotational large
displacements, Newmark-β dynamics and a static stepper (paper §3(1))."""

from .build import build_frame
from .drive import run_frame
from .spec import (
    Circle,
    Contact,
    DisplacementControl,
    Fracture,
    FrameSpec,
    GeneralSection,
    HalfPlane,
    Material,
    Member,
    NodalLoad,
    Rectangle,
    Support,
    fixed,
    pinned,
    roller,
)
from .step import frame_step
from .types import FrameModel, FramePhysics, FrameState

__all__ = [
    "Circle", "Contact", "DisplacementControl", "Fracture", "FrameModel", "FramePhysics", "FrameSpec", "FrameState",
    "GeneralSection", "HalfPlane", "Material", "Member", "NodalLoad", "Rectangle", "Support", "build_frame",
    "fixed", "frame_step", "pinned", "roller", "run_frame",
]
