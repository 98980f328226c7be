"""Controllers sharing one interface: Slotine–Li, its fixed-model variant, computed torque, PD (+ gravity)."""

from .base import Controller, TrackingErrors
from .computed_torque import ComputedTorque, PDGains, default_gains
from .fixed_model import FixedModel
from .pd_gravity import PD, PDGravity, default_pd_gains
from .slotine_li import SlotineLi
from .step import SampledController, StepController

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
