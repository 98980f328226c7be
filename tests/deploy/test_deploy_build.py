"""``adaptrack export``: the command line, the package's files, and its builds from a clean folder.

The package builds with its own Makefile and its CMake project from a copy in a fresh folder,
against the installed Pinocchio only (no adaptrack, no Python on the compile line); the build
stays within the targets (≤ 60 s of CPU and ≤ 1 GB peak memory, measured with getrusage of
the compiler); the library loads back into Python with StepController's ``step()``.
"""

from __future__ import annotations

import json
import resource
import shutil
import subprocess
import sys

import numpy as np
import pytest
from deploy_helpers import compiler_or_skip, copy_package, export_to, prepared


def _adaptrack(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "adaptrack", *args], capture_output=True, text=True, cwd=cwd)


def test_export_command_writes_the_package(tmp_path):
    done = _adaptrack("export", "two_link", "--out", str(tmp_path / "pkg"))
    assert done.returncode == 0, done.stderr
    assert "controllers: slotine_li, computed_torque, pd_gravity" in done.stdout
    files = {p.relative_to(tmp_path / "pkg").as_posix() for p in (tmp_path / "pkg").rglob("*") if p.is_file()}
    assert files == {
        "CMakeLists.txt",
        "Makefile",
        "controller.dat",
        "manifest.json",
        "robot.urdf",
        "include/adaptrack_controller.h",
        "include/adaptrack_controller.hpp",
        "include/adaptrack/controller.hpp",
        "include/adaptrack/pinocchio_calls.hpp",
        "src/adaptrack_controller.cpp",
    }
    manifest = json.loads((tmp_path / "pkg" / "manifest.json").read_text())
    assert [c["form"] for c in manifest["controllers"]] == ["slotine_li", "computed_torque", "pd_gravity"]
    # The shared header is the native engine's own source, not a copy that could drift.
    from adaptrack.engines.native import INCLUDE

    for name in ("controller.hpp", "pinocchio_calls.hpp"):
        assert (tmp_path / "pkg" / "include" / "adaptrack" / name).read_bytes() == (
            INCLUDE / "adaptrack" / name
        ).read_bytes()


@pytest.mark.parametrize(
    "args, field",
    [
        (["two_link_composite"], "controller.adaptation.law"),
        (["two_link_robust"], "controller.adaptation.robust"),
        (["two_link_sampled", "--set", "simulation.adaptation_integrator=rk4"], "simulation.adaptation_integrator"),
    ],
)
def test_refusals_are_one_line_exit_2_naming_the_field(tmp_path, args, field):
    done = _adaptrack("export", *args, "--out", str(tmp_path / "pkg"))
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and field in done.stderr
    assert not (tmp_path / "pkg").exists()  # never a partial package


def test_a_folder_that_is_not_an_export_is_refused(tmp_path):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep")
    done = _adaptrack("export", "two_link", "--out", str(tmp_path / "mine"))
    assert done.returncode == 2 and "not an adaptrack export" in done.stderr
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep"


def _pinocchio_prefix():
    from adaptrack.engines.native import toolchain

    return str(__import__("pathlib").Path(toolchain().libdir).parent)


def _children_usage():
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime, usage.ru_maxrss


@pytest.mark.slow
@pytest.mark.parametrize("tool", ["make", "cmake"])
def test_a_clean_folder_builds_with_its_own_project(tmp_path, tool):
    compiler_or_skip()
    if shutil.which(tool) is None:
        pytest.skip(f"{tool} is not installed")
    folder = export_to(prepared("panda_payload", "simulation.duration=0.2"), tmp_path / "export")
    clean = copy_package(folder, tmp_path / "elsewhere" / "pkg")
    shutil.rmtree(folder)
    prefix = _pinocchio_prefix()
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}  # no Python environment, no adaptrack
    if tool == "make":
        done = subprocess.run(
            ["make", "-C", str(clean), f"PINOCCHIO_PREFIX={prefix}"], capture_output=True, text=True, env=env
        )
        library = clean / "build" / "libadaptrack_controller.so"
    else:
        done = subprocess.run(
            ["cmake", "-S", str(clean), "-B", str(clean / "build"), f"-DPINOCCHIO_PREFIX={prefix}"],
            capture_output=True,
            text=True,
            env=env,
        )
        assert done.returncode == 0, done.stdout + done.stderr
        done = subprocess.run(["cmake", "--build", str(clean / "build")], capture_output=True, text=True, env=env)
        library = clean / "build" / "libadaptrack_controller.so"
    assert done.returncode == 0, done.stdout + done.stderr
    from adaptrack.deploy import load

    ctrl = load(clean)
    prep = prepared("panda_payload", "simulation.duration=0.2")
    py = prep.controllers[0].stepper(prep.trajectory, 1000.0, timing=False)
    q, dq = np.asarray(prep.simulations[0].q0), np.zeros(7)
    assert library.is_file()
    assert np.allclose(ctrl.step(0.0, q, dq), py.step(0.0, q, dq), rtol=1e-12, atol=0)


def test_build_cost_within_the_targets(tmp_path):
    compiler_or_skip()
    from adaptrack.deploy import build

    folder = export_to(prepared("two_link", "simulation.duration=0.2"), tmp_path / "pkg")
    cpu0, _ = _children_usage()
    build(folder)
    cpu1, peak = _children_usage()
    assert cpu1 - cpu0 <= 60.0, f"{cpu1 - cpu0:.1f} s of CPU"
    assert peak * 1024 <= 1e9, f"peak {peak / 1e3:.0f} MB"


def test_load_has_the_step_api_of_step_controller(tmp_path):
    compiler_or_skip()
    from adaptrack.deploy import DeployedController, build, load

    prep = prepared("two_link_sampled", "simulation.duration=0.2")
    folder = export_to(prep, tmp_path / "pkg")
    build(folder)
    lib, py = load(folder), prep.controllers[0].stepper(prep.trajectory, 1000.0, timing=False)
    assert isinstance(lib, DeployedController) and lib.parameter_names == py.parameter_names
    q, dq = np.asarray(prep.simulations[0].q0) + 0.05, np.array([0.1, -0.2])
    for k in range(5):
        a, b = py.step(k * 1e-3, q, dq), lib.step(k * 1e-3, q, dq)
        assert type(a) is type(b) and a.shape == b.shape and np.allclose(a, b, rtol=1e-12, atol=0)
    assert np.allclose(lib.estimates, py.estimates, rtol=1e-12, atol=0)
    q_d, dq_d, ddq_d = prep.trajectory.evaluate(0.01)
    assert np.allclose(lib.update(q, dq, q_d, dq_d, ddq_d), py.update(q, dq, q_d, dq_d, ddq_d), rtol=1e-12, atol=0)
    lib.reset(), py.reset()
    assert np.array_equal(lib.estimates, py.estimates)
