"""The ``numba`` engine: the compiled kernels of :mod:`adaptrack.engines.compiled` in a Python loop.

Per RK4 stage: Pinocchio's Python bindings (two regressors, or two RNEAs and the body
regressors, then ABA) and two dispatches into Numba kernels that do everything between them.
For one joint it has a cheaper plan still, the closed form of :mod:`adaptrack.engines.scalar`.
Accepts the declarations :func:`~adaptrack.engines.compiled_runs.compiled_refusal` accepts on
the plain loops, and those :func:`~adaptrack.engines.compiled_runs.general_refusal` accepts on
the general loop of :mod:`adaptrack.engines.compiled_laws` (the modified laws, the realistic plant).
"""

from __future__ import annotations

from adaptrack.engines.base import Engine, LoopOutcome, Plan, Problem
from adaptrack.engines.compiled_runs import (
    compiled_refusal,
    compiled_unavailable,
    general_refusal,
    guarded,
    plan_name,
    run_compiled_continuous,
    run_compiled_general,
    run_compiled_general_sampled,
    run_compiled_sampled,
)
from adaptrack.engines.numba_cache import announce_compile
from adaptrack.engines.registry import register
from adaptrack.engines.scalar import scalar_model

__all__ = ["NumbaEngine"]


class NumbaEngine(Engine):
    """Numba kernels between Pinocchio's Python calls (and the 1-DOF closed form)."""

    name = "numba"
    order = 10
    description = (
        "Numba kernels between Pinocchio's Python calls; the 1-DOF closed form; a general loop for "
        "the composite, physically consistent and robust laws and the realistic plant"
    )

    def unavailable(self) -> str | None:
        return compiled_unavailable()

    def plan(self, problem: Problem) -> Plan | str:
        if compiled_refusal(problem) is not None:
            reason = general_refusal(problem)
            if reason is not None:
                return reason
            return Plan(
                self.name,
                plan_name(problem),
                rank=30,
                note="Numba kernels between Pinocchio's Python calls (general loop: modified law, realistic plant)",
            )
        if problem.nv == 1 and scalar_model(problem) is not None:
            return Plan(self.name, "scalar", rank=10, note="1-DOF closed form, no Pinocchio call per step")
        return Plan(self.name, plan_name(problem), rank=30, note="Numba kernels between Pinocchio's Python calls")

    def run(self, problem: Problem, plan: Plan, progress=None) -> LoopOutcome:
        if plan.name == "scalar":
            scalar = scalar_model(problem)
            assert scalar is not None  # the plan says it applies
            announce_compile("scalar")
            return guarded(scalar.run, problem, progress)
        general = compiled_refusal(problem) is not None
        announce_compile("general" if general else "gradient")
        if general:
            return guarded(run_compiled_general_sampled if problem.sampled else run_compiled_general, problem, progress)
        if problem.sampled:
            return guarded(run_compiled_sampled, problem, None, progress)
        return guarded(run_compiled_continuous, problem, None, progress)


register(NumbaEngine())
