"""Probes: scalar quantities recorded at every saved frame into ``Result.series``.

A probe is a small ``equinox.Module`` whose configuration (which wall, which node, …) is static and
whose ``__call__(physics, model, state)`` returns a traced scalar, so probes evaluate inside ``jit``
and under ``vmap``. Each subsystem defines the probes that read its state; scenes pick them.
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax.numpy as jnp


class Probe(eqx.Module):
    """Base class: ``name`` is the key in ``Result.series``."""

    name: str = eqx.field(static=True)

    @abc.abstractmethod
    def __call__(self, physics, model, state):
        """The probe's value on ``state`` (a traced scalar)."""


def evaluate(probes, physics, model, state) -> dict:
    """All probes of a scene on one state, as a dict of traced scalars."""
    out = {"t": state.t}
    for probe in probes:
        out[probe.name] = jnp.asarray(probe(physics, model, state))
    return out


# The public probes (``jaxfsi.probes``): the classes each subsystem defines, and constructors
# that find a wall point's or a named body's features in a scene's walls. The subsystems' probe
# modules import ``Probe`` from this one, so their classes are looked up on first use (PEP 562)
# rather than imported here.
_EXPORTED = {
    "EnergyExcess": "coupling.probes", "InterfaceForce": "coupling.probes",
    **{k: "sph.probes" for k in ("BodyLoad", "CGIterations", "KineticEnergy", "PeakSpeed",
                                 "PointPressure", "PointVelocity", "SurfaceElevation",
                                 "SurgeFront", "WallPressure")},
}


def __getattr__(attr):
    if attr in _EXPORTED:
        import importlib

        return getattr(importlib.import_module(f"jaxfsi.{_EXPORTED[attr]}"), attr)
    raise AttributeError(f"module 'jaxfsi.probes' has no attribute {attr!r}")


def wall_pressure(point, *, name: str, method: str = "kernel", walls=None,
                  patch: float | None = None) -> Probe:
    """A pressure sensor (Pa) at ``point`` on a wall, read one of two ways:

    * ``"kernel"`` (the default): the kernel-weighted linear fit of the particles' pressure
      within the support, at the point (:class:`PointPressure`); exact for a hydrostatic field
      even where the wall cuts the support, so it reads the pressure on the wall in still or
      slowly moving water. In an impact it reads low: it sees the particles' pressure only,
      while part of the wall's load is carried by the mirrored pairs' pressure head (the
      Neumann condition that stops a particle's approach within a step) and by the
      impermeability guard (in Buchner's dam break at 0.2 H, a fifth of the plateau).
    * ``"reaction"``: the wall's reaction on the patch of length ``patch`` (m) centred on the
      point, along the wall's normal, over that length (:class:`WallPressure`): what a
      pressure transducer of that diameter integrates, all of the load included. 2D; the wall
      must have vertices at the patch's ends (``jaxfsi.walls.builders.with_sensor_patches``),
      given in ``walls``.
    """
    from .sph.probes import PointPressure, WallPressure
    from .walls.bodies import patch_segments

    if method == "kernel":
        return PointPressure(name=name, point=tuple(float(c) for c in point))
    if method != "reaction":
        raise ValueError(f"wall_pressure(method={method!r}): give 'kernel' or 'reaction'")
    if walls is None or patch is None:
        raise ValueError("wall_pressure(method='reaction') needs walls= (the scene's WallSpec) "
                         "and patch= (the sensor's length, m)")
    features, normal = patch_segments(walls, point, patch)
    return WallPressure(name=name, features=features, direction=tuple(-c for c in normal),
                        length=float(patch))


def body_force(walls, body: str, *, name: str, component: str = "fx", about=(0.0, 0.0, 0.0)) -> Probe:
    """The fluid's force ("fx", "fy", "fz"; N, N/m in 2D) or moment about ``about`` ("mx",
    "my", "mz"; N·m) on the body named ``body`` of ``walls`` (a named Polyline or Mesh, or a
    named part of one): all its polygons and corners, and the part along its own normal of the
    corners it shares with the rest of the wall (:class:`BodyLoad`)."""
    if component not in ("fx", "fy", "fz", "mx", "my", "mz"):
        raise ValueError(f"body_force(component={component!r}): give fx, fy, fz, mx, my or mz")
    from .sph.probes import BodyLoad
    from .walls.bodies import body_features

    feats = body_features(walls, body)
    return BodyLoad(name=name, whole=feats.whole, shared=feats.shared, component=component,
                    about=tuple(float(c) for c in about))


def surface_elevation(gauge, *, name: str, bed: float = 0.0) -> Probe:
    """Free-surface elevation (m) at a gauge at horizontal position ``gauge`` over a bed at
    ``bed`` (:class:`SurfaceElevation`)."""
    from .sph.probes import SurfaceElevation

    gauge = (gauge,) if isinstance(gauge, (int, float)) else tuple(gauge)
    return SurfaceElevation(name=name, gauge=tuple(float(c) for c in gauge), bed=float(bed))


def point_velocity(point, *, name: str, axis: int = 0) -> Probe:
    """Velocity component ``axis`` (m/s) at ``point`` (:class:`PointVelocity`)."""
    from .sph.probes import PointVelocity

    return PointVelocity(name=name, point=tuple(float(c) for c in point), axis=int(axis))


__all__ = [
    "BodyLoad", "CGIterations", "EnergyExcess", "InterfaceForce", "KineticEnergy", "PeakSpeed",
    "PointPressure", "PointVelocity", "Probe", "SurfaceElevation", "SurgeFront", "WallPressure",
    "body_force", "evaluate", "point_velocity", "surface_elevation", "wall_pressure",
]
