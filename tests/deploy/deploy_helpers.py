"""Shared by tests/test_deploy_*.py: export a bundled scenario, build its library once, replay a run."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from adaptrack.bundled import resolve_scenario
from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import prepare


def compiler_or_skip() -> None:
    """Skip (with the reason) where no C++ compiler or no Pinocchio headers are found."""
    from adaptrack.engines.native import toolchain
    from adaptrack.engines.native_bridge import NativeUnavailable

    try:
        toolchain()
    except NativeUnavailable as exc:
        pytest.skip(f"cannot compile the exported library here: {exc}")


def prepared(name: str, *overrides: str):
    """A bundled scenario prepared (short runs: give simulation.duration)."""
    file = load_scenario(resolve_scenario(name), list(overrides))
    return prepare(file, None)


def export_to(prep, folder: Path) -> Path:
    from adaptrack.deploy import export_prepared

    return export_prepared(prep, folder)


def replay(prep, folder: Path, library: Path, simulation_index: int = 0):
    """Every controller of ``prep`` on the logged states of simulation ``simulation_index``.

    Returns ``{name: (worst torque relative error, worst estimate relative error, samples)}``
    of the library against :class:`~adaptrack.control.step.StepController` fed the same
    measured states at the same instants (the controller's payload phase entered as the
    engines enter it).
    """
    from adaptrack.deploy import DeployedController

    sim = prep.simulations[simulation_index]
    result = sim.run()
    m = sim.control_steps if sim.mode == "sampled" else 1
    rate = sim.control_rate if sim.mode == "sampled" else 1.0 / sim.dt
    phase_steps = list(sim.plant.phase_steps) or [0]
    out = {}
    for controller in prep.controllers:
        lib = DeployedController(folder, controller.name, library=library)
        py = controller.stepper(prep.trajectory, rate, timing=False)
        worst_tau = worst_est = 0.0
        samples = 0
        for k in range(0, len(result.time), m):
            controller.enter_phase(int(np.searchsorted(phase_steps, k, side="right") - 1))
            t = k * sim.dt
            a = py.step(t, result.q[k], result.dq[k])
            b = lib.step(t, result.q[k], result.dq[k])
            assert not lib.error, (controller.name, k, lib.status)
            worst_tau = max(worst_tau, float(np.linalg.norm(a - b) / max(np.linalg.norm(a), 1e-300)))
            if controller.n_states:
                ea, eb = py.estimates, lib.estimates
                worst_est = max(worst_est, float(np.linalg.norm(ea - eb) / max(np.linalg.norm(ea), 1e-300)))
            samples += 1
        controller.enter_phase(0)
        out[controller.name] = (worst_tau, worst_est, samples)
    return out


def states_file(prep, path: Path, rows: int = 2000) -> Path:
    """The first ``rows`` logged states [q, dq] of the controller under test's run, as raw doubles."""
    result = prep.simulations[0].run()
    states = np.hstack([np.asarray(result.q[:rows]), np.asarray(result.dq[:rows])])
    np.ascontiguousarray(states, dtype=np.float64).tofile(path)
    return path


def copy_package(folder: Path, target: Path) -> Path:
    """A copy of an exported package (sources and data only, no build)."""
    shutil.copytree(folder, target, ignore=shutil.ignore_patterns("build"))
    return target
