"""Parameter update laws: the adaptive controller's estimator dynamics."""

from .base import AdaptationLaw
from .gradient import Gradient

__all__ = ["AdaptationLaw", "Gradient"]
