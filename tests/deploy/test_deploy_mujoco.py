"""The exported library in a C++ loop on MuJoCo's C API reproduces adaptrack's Python MuJoCo run.

examples/mujoco_1khz/mujoco_loop.cpp (the example a robotics engineer adapts) runs the closed loop
of the library on the very MuJoCo models of the scenario's plant (saved per payload phase); the
Python run is the ``mujoco`` engine's loop of :class:`StepController.step`. Same plant library,
controller to rounding: the logged states and commands agree to 1e-9 (measured ~1e-14).
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest
from deploy_helpers import compiler_or_skip, export_to, prepared

pytest.importorskip("mujoco")
EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "mujoco_1khz" / "mujoco_loop.cpp"
MUJOCO = ("plant.engine=mujoco", "simulation.mode=sampled", "simulation.control_rate=1000")
PHASES = (
    "payloads.0.attach=0.2",
    "payloads.0.detach=0.4",
    "payloads.1.attach=0.4",
    "compare=[fixed_model, {type: computed_torque, name: ct_true, model: true}]",
)


@pytest.fixture(scope="module")
def tools(tmp_path_factory):
    compiler_or_skip()
    from adaptrack.deploy import build
    from adaptrack.deploy.mujoco_loop import build_loop

    root = tmp_path_factory.mktemp("deploy_mujoco")
    folder = export_to(prepared("panda_payload", "simulation.duration=0.2", *MUJOCO), root / "first")
    library = build(folder)
    return {"library": library, "loop": build_loop(EXAMPLE, folder, root / "mujoco_loop", library=library)}


@pytest.mark.parametrize(
    "scenario, overrides", [("panda_payload", ()), ("panda_payload_swap", PHASES), ("two_link", ())]
)
def test_c_loop_on_mujoco_reproduces_the_python_mujoco_run(tools, tmp_path, scenario, overrides):
    from adaptrack.deploy.mujoco_loop import write_plant

    prep = prepared(scenario, "simulation.duration=0.6", *MUJOCO, *overrides)
    folder = export_to(prep, tmp_path / "pkg")
    (folder / "build").mkdir()
    (folder / "build" / "libadaptrack_controller.so").symlink_to(tools["library"])
    for sim in prep.simulations:
        name = sim.controller.name
        plant = write_plant(sim, tmp_path / f"plant_{name}")
        done = subprocess.run(
            [str(tools["loop"]), str(plant), str(folder), name, "--out", str(tmp_path / name)],
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert done.returncode == 0, done.stderr + done.stdout
        result = sim.run()
        nv = prep.robot.nv
        states = np.fromfile(tmp_path / f"{name}_states.bin").reshape(-1, 2 * nv)
        commands = np.fromfile(tmp_path / f"{name}_commands.bin").reshape(-1, nv)
        q, dq, tau = (np.asarray(a) for a in (result.q, result.dq, result.tau_command))
        assert states.shape == (len(result.time), 2 * nv)
        assert np.allclose(states[:, :nv], q, rtol=0, atol=1e-9), name
        assert np.allclose(states[:, nv:], dq, rtol=0, atol=1e-9 * max(1.0, np.abs(dq).max())), name
        assert np.allclose(commands, tau, rtol=0, atol=1e-9 * np.abs(tau).max()), name


def test_realtime_loop_reports_misses_and_jitter(tools, tmp_path):
    from adaptrack.deploy.mujoco_loop import write_plant

    prep = prepared("panda_payload", "simulation.duration=0.6", *MUJOCO)
    folder = export_to(prep, tmp_path / "pkg")
    (folder / "build").mkdir()
    (folder / "build" / "libadaptrack_controller.so").symlink_to(tools["library"])
    plant = write_plant(prep.simulations[0], tmp_path / "plant")
    done = subprocess.run(
        [str(tools["loop"]), str(plant), str(folder), "--realtime", "--seconds", "0.5"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    assert "samples 501 errors 0" in done.stdout
    assert "deadline misses" in done.stdout and "wake-up jitter [us]: median" in done.stdout
