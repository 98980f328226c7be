"""The ``native`` engine: the compiled kernels in one Numba loop calling Pinocchio's C++ directly.

The loops of :mod:`adaptrack._native_kernels`, through the C++ bridge of :mod:`adaptrack.native`
(built on request: ``adaptrack native --build``). No Python per step; the same kernels in the
same order as the ``numba`` engine, results identical to the last bit.
"""

from __future__ import annotations

from .base import Engine, LoopOutcome, Plan, Problem
from .compiled_runs import (
    compiled_refusal,
    compiled_unavailable,
    guarded,
    plan_name,
    run_compiled_continuous,
    run_compiled_sampled,
)

__all__ = ["NativeEngine"]


class NativeEngine(Engine):
    """The native loop (needs the built bridge)."""

    name = "native"
    description = "one Numba loop calling Pinocchio's C++ through the bridge (adaptrack native --build)"

    def unavailable(self) -> str | None:
        from .. import native

        return compiled_unavailable() or native.unavailable()

    def plan(self, problem: Problem) -> Plan | str:
        reason = compiled_refusal(problem)
        if reason is not None:
            return reason
        return Plan(self.name, plan_name(problem), rank=20, note="one compiled loop, Pinocchio's C++ called directly")

    def run(self, problem: Problem, plan: Plan, progress=None) -> LoopOutcome:
        from .. import native

        bridge = native.bridge(wait=False)
        if problem.sampled:
            return guarded(run_compiled_sampled, problem, bridge, progress)
        return guarded(run_compiled_continuous, problem, bridge, progress)
