"""The exported library equals Python's step API on replayed runs of every bundled arm.

For each case a bundled scenario (shortened) is exported and run in Python; the library and
:class:`~adaptrack.control.step.StepController` are then fed the same logged states at the
same instants, each controller of the package in turn (the controller under test and its
baselines: fixed model, computed torque, PD + gravity, PD; the gradient and the physically
consistent law; payload-only, full, base and lumped parameterizations; continuous and sampled
runs; payload phases, with a baseline on the true model that follows them). Torques and
estimates must agree to 1e-12 relative, every sample.

One library serves every case: its binary does not depend on the scenario (the data file does).
"""

from __future__ import annotations

import pytest
from deploy_helpers import compiler_or_skip, export_to, prepared, replay

SHORT = "simulation.duration=0.6"
PHASES = (
    "payloads.0.attach=0.2",
    "payloads.0.detach=0.4",
    "payloads.1.attach=0.4",
    "compare=[fixed_model, {type: computed_torque, name: ct_true, model: true}]",
)
SAMPLED = ("simulation.mode=sampled", "simulation.control_rate=500")

CASES = {  # name: (scenario, overrides); every bundled arm, continuous and sampled
    "panda_payload": ("panda_payload", ()),
    "two_link_sampled": ("two_link_sampled", ()),
    "lesson": ("lesson", ()),
    "lesson_sampled": ("lesson", SAMPLED),
    "two_link": ("two_link", ()),
    "slotine_li_two_link": ("slotine_li_two_link", ()),
    "slotine_li_two_link_sampled": ("slotine_li_two_link", SAMPLED),
    "panda_payload_sampled": ("panda_payload", SAMPLED),
    "panda_full": ("panda_full", ()),
    "panda_base_parameters": ("panda_base_parameters", ()),
    "panda_physically_consistent": ("panda_physically_consistent", ()),
    "panda_payload_swap_phases": ("panda_payload_swap", PHASES),
    "panda_payload_swap_phases_sampled": ("panda_payload_swap", PHASES + SAMPLED),
    "ur5_payload": ("ur5_payload", ()),
    "ur5_realistic_sampled": ("ur5_realistic", ()),
    "xarm7_payload": ("xarm7_payload", ()),
    "xarm7_payload_sampled": ("xarm7_payload", SAMPLED),
    "lesson_excitation_fourier": ("lesson_excitation", ("trajectory.optimize.iterations=5",)),
    "two_link_setpoint": ("two_link", ("trajectory={type: setpoint, position: [0.3, -0.4]}",)),
}
FAST = {"panda_payload", "two_link_sampled", "two_link_setpoint"}


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    compiler_or_skip()
    from adaptrack.deploy import build

    root = tmp_path_factory.mktemp("deploy_replay")
    folder = export_to(prepared("two_link", SHORT), root / "first")
    return build(folder)


@pytest.mark.parametrize("case", [pytest.param(c, marks=() if c in FAST else pytest.mark.slow) for c in CASES])
def test_library_equals_step_controller_on_a_replayed_run(library, tmp_path, case):
    scenario, overrides = CASES[case]
    prep = prepared(scenario, SHORT, *overrides)
    folder = export_to(prep, tmp_path / case)
    errors = replay(prep, folder, library)
    assert set(errors) == {c.name for c in prep.controllers}
    for name, (tau, estimates, samples) in errors.items():
        assert samples >= 150, (name, samples)
        assert tau <= 1e-12 and estimates <= 1e-12, (case, name, tau, estimates)


def test_the_physically_consistent_replay_saturates(library, tmp_path):
    """The saturation-aware freeze is exercised: the controller under test hits its limits."""
    import numpy as np

    prep = prepared("panda_physically_consistent", SHORT)
    result = prep.simulations[0].run()
    limits = prep.controllers[0].torque_limits
    assert np.any(np.abs(np.asarray(result.tau_command)) >= limits)


def test_an_external_trajectory_takes_the_desired_state_from_the_driver(library, tmp_path):
    """A quintic trajectory is exported as ``external``: ``step`` refuses, ``update`` equals Python's."""
    import numpy as np

    from adaptrack.deploy import STATUS, DeployedController

    prep = prepared(
        "two_link", SHORT, "trajectory={type: quintic, times: [0.0, 1.0], waypoints: [[0.0, 0.0], [0.3, -0.2]]}"
    )
    folder = export_to(prep, tmp_path / "pkg")
    assert "trajectory external" in (folder / "controller.dat").read_text()
    result = prep.simulations[0].run()
    for controller in prep.controllers:
        lib = DeployedController(folder, controller.name, library=library)
        tau = lib.step(0.0, result.q[0], result.dq[0])
        assert lib.status & STATUS["no_trajectory"] and np.array_equal(tau, np.zeros(2))
        py = controller.stepper(prep.trajectory, 1000.0, timing=False)
        for k in range(0, 600, 7):
            q_d, dq_d, ddq_d = prep.trajectory.evaluate(k * 1e-3)
            a = py.update(result.q[k], result.dq[k], q_d, dq_d, ddq_d).copy()
            b = lib.update(result.q[k], result.dq[k], q_d, dq_d, ddq_d, k * 1e-3)
            assert not lib.error and np.linalg.norm(a - b) <= 1e-12 * np.linalg.norm(a)
