r"""Parameter update laws: the adaptive controller's estimator dynamics.

* :class:`Gradient` — Slotine & Li (1987), :math:`\dot{\hat\phi} = -\Gamma Y^Ts`;
* :class:`Composite` — Slotine & Li (1989), tracking plus filtered-torque prediction error with a
  least-squares gain and bounded-gain forgetting;
* :class:`PhysicallyConsistent` — natural gradient in the log-det geometry of each body's
  pseudo-inertia (estimates stay realizable rigid bodies);
* :class:`Robust` — dead-zone, σ-modification and projection, usable with each law.
"""

from adaptrack.control.laws.base import AdaptationLaw, LawContext
from adaptrack.control.laws.composite import Composite
from adaptrack.control.laws.gradient import Gradient
from adaptrack.control.laws.physically_consistent import PhysicallyConsistent, body_groups
from adaptrack.control.laws.robust import Robust

__all__ = [
    "AdaptationLaw",
    "Composite",
    "Gradient",
    "LawContext",
    "PhysicallyConsistent",
    "Robust",
    "body_groups",
]
