"""The scenario's controller on a real arm: an allocation-free C++ library behind a C interface.

* :func:`export` (``adaptrack export SCENARIO --out DIR``) writes the package: C interface, C++
  class, the per-sample update shared with the native engine (``adaptrack/controller.hpp``),
  the data file, the URDF, a CMake project and a Makefile (:mod:`adaptrack.deploy.package`);
* :func:`build` compiles it against the installed Pinocchio (:mod:`adaptrack.deploy.compiler`);
* :func:`load` loads the library back into Python with :class:`StepController`'s ``step()``
  (:mod:`adaptrack.deploy.library`).

docs/deploy.md: the interface, the data file, the real-time rules, the adapters, the figures.
"""

from adaptrack.deploy.compiler import build
from adaptrack.deploy.library import STATUS, DeployedController, load, status_names
from adaptrack.deploy.package import export, export_prepared

__all__ = ["STATUS", "DeployedController", "build", "export", "export_prepared", "load", "status_names"]
