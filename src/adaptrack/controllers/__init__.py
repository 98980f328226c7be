"""Controllers sharing one interface: Slotine–Li, computed torque, PD plus gravity."""

from .base import Controller, TrackingErrors
from .computed_torque import ComputedTorque
from .pd_gravity import PDGravity
from .slotine_li import SlotineLi
from .step import SampledController, StepController

__all__ = ["ComputedTorque", "Controller", "PDGravity", "SampledController", "SlotineLi", "StepController", "TrackingErrors"]
