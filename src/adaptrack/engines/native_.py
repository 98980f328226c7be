"""The ``native`` engine, the default: the whole step loop in C++, calling Pinocchio's C++ directly.

The loops of the bridge (``_native.cpp``, built on first use; loaded by
:mod:`adaptrack.engines.native`) on the workspace of :class:`~adaptrack.engines.compiled.CompiledGradient`:
the continuous RK4 loop, the sampled loop (ZOH, noise, saturation), every Pinocchio plan
(``known``, ``body``, ``columns``, ``basis``), the 1-DOF closed form of
:mod:`adaptrack.engines.scalar`, and the general loop (``adaptrack/general_loop.hpp``: the
composite and physically consistent laws, the robust modifications, saturation awareness, the
continuous realistic plant; continuous and sampled). No Python per step; the reference engine's
results to rounding (``tests/engines/test_native.py``, ``tests/engines/test_native_laws.py``).
"""

from __future__ import annotations

from adaptrack.engines.base import Engine, LoopOutcome, Plan, Problem
from adaptrack.engines.compiled_runs import (
    compiled_refusal,
    general_refusal,
    plan_name,
    run_compiled_continuous,
    run_compiled_general,
    run_compiled_general_sampled,
    run_compiled_sampled,
)
from adaptrack.engines.registry import register
from adaptrack.engines.scalar import scalar_model

__all__ = ["NativeEngine"]


class NativeEngine(Engine):
    """The C++ loops of the bridge (built on first use)."""

    name = "native"
    order = 20
    description = "the step loop in C++, calling Pinocchio's C++ (built on first use: adaptrack native)"
    releases_gil = True  # (ctypes releases it for each call of the C++ loop)

    def unavailable(self) -> str | None:
        from adaptrack.engines import native

        return native.unavailable()

    def listed_reason(self) -> str | None:
        from adaptrack.engines import native

        return native.pending()

    def plan(self, problem: Problem) -> Plan | str:
        general = compiled_refusal(problem) is not None
        if general:  # the general loop (adaptrack/general_loop.hpp): modified laws, realistic plant
            reason = general_refusal(problem)
            if reason is not None:
                return reason
        if any(dyn.model.nq != dyn.model.nv for dyn in problem.plant.dynamics):
            return "joints whose configuration is not their velocity's size (nq != nv)"
        if general:
            return Plan(
                self.name,
                plan_name(problem),
                rank=20,
                note="one C++ loop, Pinocchio's C++ called directly (general loop: modified law, realistic plant)",
            )
        if problem.nv == 1 and scalar_model(problem) is not None:
            return Plan(self.name, "scalar", rank=9, note="1-DOF closed form in C++, no Pinocchio call per step")
        return Plan(self.name, plan_name(problem), rank=20, note="one C++ loop, Pinocchio's C++ called directly")

    def run(self, problem: Problem, plan: Plan, progress=None) -> LoopOutcome:
        from adaptrack.engines import native

        bridge = native.bridge()
        assert bridge is not None  # (run only after unavailable() said None: it is loaded)
        if plan.name == "scalar":
            scalar = scalar_model(problem)
            assert scalar is not None  # the plan says it applies
            return scalar.run(problem, bridge, progress)
        if compiled_refusal(problem) is not None:
            run = run_compiled_general_sampled if problem.sampled else run_compiled_general
            return run(problem, bridge, progress)
        if problem.sampled:
            return run_compiled_sampled(problem, bridge, progress)
        return run_compiled_continuous(problem, bridge, progress)


register(NativeEngine())
