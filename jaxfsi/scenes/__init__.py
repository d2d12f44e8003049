"""The scene library: each entry a function of keyword parameters returning a :class:`Scene`."""

from .coupled import bore_on_frame, falling_beam, floating_beam, retaining_column
from .fluid import dam_break, hydrostatic, piston_bore
from .frames import (
    beam_collision, beam_drop, beam_pile, beam_slide, cantilever, cantilever_break, portal_frame, simple_beam,
    two_story_frame,
)

__all__ = [
    "beam_collision", "beam_drop", "bore_on_frame", "beam_pile", "beam_slide", "cantilever", "cantilever_break", "dam_break",
    "falling_beam", "floating_beam", "hydrostatic", "piston_bore", "portal_frame", "retaining_column", "simple_beam",
    "two_story_frame",
]
