"""The scenario's controller on a real arm: an allocation-free C++ library behind a C interface.

* :func:`export` (``adaptrack export SCENARIO --out DIR``) writes the package: C interface, C++
  class, the per-sample update shared with the native engine (``adaptrack/controller.hpp``),
  the data file, the URDF, a CMake project and a Makefile (:mod:`adaptrack.deploy.export`);
* :func:`build` compiles it against the installed Pinocchio (:mod:`adaptrack.deploy.build`);
* :func:`load` loads the library back into Python with :class:`StepController`'s ``step()``
  (:mod:`adaptrack.deploy.library`).

docs/deploy.md: the interface, the data file, the real-time rules, the adapters, the figures.
"""

from adaptrack.deploy.build import build
from adaptrack.deploy.export import export, export_prepared
from adaptrack.deploy.library import STATUS, DeployedController, load, status_names

__all__ = ["STATUS", "DeployedController", "build", "export", "export_prepared", "load", "status_names"]
