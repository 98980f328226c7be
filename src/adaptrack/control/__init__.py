"""Control: the controllers, their adaptation laws, gains, desired trajectories and the step API.

Controllers share one interface (Slotine–Li, its fixed-model variant, computed torque, PD (+ gravity));
each registers the entry a scenario names it by (:mod:`adaptrack.control.registry`);
their adaptation laws (:mod:`adaptrack.control.laws`), gains, desired trajectories and the step API.

Imports only model and the floor, and no accelerator: the code reads like the equations.
"""

from adaptrack.control.base import Controller, TrackingErrors
from adaptrack.control.computed_torque import ComputedTorque, PDGains, default_gains
from adaptrack.control.fixed_model import FixedModel
from adaptrack.control.pd_gravity import PD, PDGravity, default_pd_gains
from adaptrack.control.slotine_li import SlotineLi
from adaptrack.control.step import SampledController, StepController

__all__ = [
    "PD",
    "ComputedTorque",
    "Controller",
    "FixedModel",
    "PDGains",
    "PDGravity",
    "SampledController",
    "SlotineLi",
    "StepController",
    "TrackingErrors",
    "default_gains",
    "default_pd_gains",
]
