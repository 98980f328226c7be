"""Engines: the closed loop, written once per engine, chosen by name or ``"auto"``.

Layering (``docs/architecture.md``): engines import control, model and the floor; they sit
above the control layer (controllers and
laws declare what they are, :attr:`~adaptrack.control.Controller.declaration`) and below
the runs (:class:`~adaptrack.sim.simulation.Simulation` builds a :class:`Problem`, picks an engine
with :func:`choose`, and turns the :class:`LoopOutcome` into a Result).

* ``reference``: the NumPy loops (continuous RK4, sampled ZOH); every controller, the readable
  specification every compiled loop is tested against;
* ``native`` (the default where it applies): the step loop in C++ calling Pinocchio's C++
  through the bridge (built on first use): the plain loops, the 1-DOF closed form, and a general
  loop for the composite, physically consistent and robust laws and the realistic plant;
* ``mujoco``: MuJoCo integrates the plant, the controller sampled: MuJoCo's step and the
  controller's native sample in one C++ loop where the native engine holds the controller,
  else the controller's step API.
"""

from adaptrack.engines.base import Divergence, Engine, LoopOutcome, Plan, Problem
from adaptrack.engines.plant import Plant, ScheduledPayload
from adaptrack.engines.reference import apply_torque, measure
from adaptrack.engines.registry import EngineStatus, available_engines, choose, engine, engine_names, register

__all__ = [
    "Divergence",
    "Engine",
    "EngineStatus",
    "LoopOutcome",
    "Plan",
    "Plant",
    "Problem",
    "ScheduledPayload",
    "apply_torque",
    "available_engines",
    "choose",
    "engine",
    "engine_names",
    "measure",
    "register",
]
