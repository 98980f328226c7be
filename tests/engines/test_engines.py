"""The engine registry: names, availability with reasons, the choice under "auto", plugging one in."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from adaptrack.control import PDGravity, SlotineLi
from adaptrack.control.gains import Gains
from adaptrack.control.laws import Gradient
from adaptrack.control.trajectories import sines
from adaptrack.engines import Engine, Plan, available_engines, choose, engine_names, register
from adaptrack.engines.reference import continuous_loop
from adaptrack.errors import InvalidParameter
from adaptrack.model.parameters import Parameterization, ParameterSpace
from adaptrack.model.robots import load_robot
from adaptrack.sim.simulation import Simulation

ROOT = Path(__file__).resolve().parents[2]
TRAJ = sines([-0.6, 0.8], [[(0.7, 1.1, 0.0)], [(0.8, 1.7, 1.0)]])


def _adaptive():
    robot = load_robot("two_link_planar")
    space = ParameterSpace.for_robot(robot)
    param = Parameterization.full(space)
    gains = Gains.from_values(2, [6.0, 6.0], [12.0, 4.0])
    ctrl = SlotineLi(robot.model, param, Gradient(0.5, param.size), gains, param.from_full(space.theta_of(robot.model)))
    return robot, ctrl, gains


def test_registry_lists_every_engine_with_a_reason_when_not_usable():
    names = engine_names()
    assert {"reference", "native", "mujoco"} <= set(names) and "numba" not in names
    for status in available_engines():
        assert status.usable == (status.reason is None)
        assert status.description
    assert next(s for s in available_engines() if s.name == "reference").usable


def test_unknown_engine_names_the_known_ones():
    robot, ctrl, _ = _adaptive()
    with pytest.raises(InvalidParameter, match=r"engine 'fast' is not known; allowed values: auto, reference, native"):
        Simulation(robot, ctrl, TRAJ, dt=1e-3, duration=0.01, engine="fast")


def test_auto_takes_the_lowest_rank_and_a_fixed_controller_without_plan_runs_on_the_reference():
    robot, ctrl, gains = _adaptive()
    sim = Simulation(robot, ctrl, TRAJ, dt=1e-3, duration=0.01)
    engine, plan = choose(sim.problem())
    assert plan.engine == "native"
    pd = Simulation(robot, PDGravity(robot.model, gains), TRAJ, dt=1e-3, duration=0.01)
    assert pd.plan.engine == "reference" and pd.plan.name == "continuous"


def test_an_engine_plugged_in_is_chosen_by_name_and_by_rank():
    class Probe(Engine):
        name = "probe"
        description = "the reference loop, counting its runs"
        runs = 0

        def plan(self, problem):
            return Plan(self.name, "probe", rank=-1) if problem.nv == 2 else "two joints only"

        def run(self, problem, plan, progress=None):
            Probe.runs += 1
            return continuous_loop(problem, progress)

    register(Probe())
    try:
        robot, ctrl, _ = _adaptive()
        sim = Simulation(robot, ctrl, TRAJ, dt=1e-3, duration=0.05)
        assert sim.plan.engine == "probe"  # rank -1 beats every built-in plan under auto
        a = sim.run()
        sim.engine = "reference"
        b = sim.run()
        assert Probe.runs == 1 and np.array_equal(a.q, b.q) and np.array_equal(a.theta_hat, b.theta_hat)
    finally:
        from adaptrack.engines import registry

        registry.unregister("probe")
    assert "probe" not in engine_names()


def test_engines_command():
    done = subprocess.run(
        [sys.executable, "-m", "adaptrack", "engines"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, "ADAPTRACK_NATIVE": "off"},
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert any(line.startswith("reference") and "usable" in line for line in lines)
    assert any(line.startswith("native") and "not usable: ADAPTRACK_NATIVE=off" in line for line in lines)
