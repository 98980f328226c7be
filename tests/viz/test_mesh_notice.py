"""A mesh load that takes a second or more says so first (issue 24, item 3: no silent waits).

The line's estimate comes from the files the URDF names (``package://`` resolved as Pinocchio
resolves them), so it is checked against the geometry Pinocchio loaded: the same files.
"""

from __future__ import annotations

import io
from pathlib import Path

import pytest

from adaptrack.model.robots import load_robot
from adaptrack.viz.meshes import MESH_LOAD_BYTES_PER_S, MESH_LOAD_FIXED_S, announce_mesh_load, mesh_files


@pytest.mark.parametrize("name", ["panda", "ur5", "xarm7"])
def test_the_files_are_those_pinocchio_loads(name):
    robot = load_robot(name)
    loaded = {
        Path(g.meshPath).resolve()
        for model in (robot.visual_model, robot.collision_model)
        for g in model.geometryObjects
        if g.meshPath and Path(g.meshPath).is_file()  # (primitives name their shape: "BOX")
    }
    assert {f.resolve() for f in mesh_files(robot)} == loaded


def test_a_long_load_is_announced_once_with_its_estimate():
    robot = load_robot("panda")
    out = io.StringIO()
    estimate = announce_mesh_load(robot, out)
    size = sum(f.stat().st_size for f in mesh_files(robot))
    assert estimate == pytest.approx(MESH_LOAD_FIXED_S + size / MESH_LOAD_BYTES_PER_S)
    assert estimate >= 1.0
    (line,) = out.getvalue().splitlines()
    assert line.startswith("adaptrack: loading panda's meshes for the viewer (")
    assert f"{len(mesh_files(robot))} files, {size / 1e6:.1f} MB; about {estimate:.0f} s) ..." in line


@pytest.mark.parametrize("name", ["lesson_link", "two_link_planar"])
def test_arms_without_mesh_files_say_nothing(name):
    out = io.StringIO()
    assert announce_mesh_load(load_robot(name), out) == 0.0
    assert out.getvalue() == ""


def test_a_short_load_says_nothing():
    out = io.StringIO()
    estimate = announce_mesh_load(load_robot("xarm7"), out)
    assert 0.0 < estimate < 1.0 and out.getvalue() == ""
