"""Bad input gets a clear ValueError naming the field and the fix."""

import dataclasses

import pytest

import jaxfsi as jf
from jaxfsi.build import COURANT
from jaxfsi.cli import make_scene


def _scene(**fluid_changes):
    scene = jf.scenes.hydrostatic(depth=0.1, width=0.1, dx=0.01)
    return scene.replace(fluid=dataclasses.replace(scene.fluid, **fluid_changes))


def test_non_positive_dx():
    with pytest.raises(ValueError, match="fluid.dx"):
        jf.build(_scene(dx=0.0))


def test_fluid_outside_domain():
    scene = _scene(blocks=(jf.FluidBlock((0.0, 0.0), (0.1, 0.5)),))
    with pytest.raises(ValueError, match="outside the domain"):
        jf.build(scene)


def test_fluid_overlapping_wall():
    scene = _scene(blocks=(jf.FluidBlock((-0.003, 0.0), (0.097, 0.1)),))
    with pytest.raises(ValueError, match="overlaps a wall"):
        jf.build(scene)


def test_dt_above_cfl_says_by_how_much():
    scene = jf.scenes.hydrostatic(depth=0.1, width=0.1, dx=0.01)
    with pytest.raises(ValueError, match=r"CFL limit .* by 2\.0"):
        jf.build(scene.replace(dt=2 * COURANT * 0.01 / scene.fluid.expected_speed))


def test_dt_above_viscous_limit():
    scene = _scene(viscosity=1.0)
    with pytest.raises(ValueError, match="viscous limit"):
        jf.build(scene)


def test_leaking_tank():
    scene = jf.scenes.hydrostatic(depth=0.1, width=0.1, dx=0.01)
    floor_only = jf.WallSpec(polygons=(jf.Polyline(vertices=((0.0, 0.0), (0.1, 0.0))),))
    with pytest.raises(ValueError, match="leaks"):
        jf.build(scene.replace(walls=floor_only))


def test_unknown_scene_parameter():
    with pytest.raises(ValueError, match="no parameter 'depht'"):
        make_scene("hydrostatic", {"depht": 0.2})
