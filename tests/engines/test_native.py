"""The native engine (adaptrack.engines.native): the C++ bridge and its loops.

The bridge's C++ loops (``_native.cpp``) do the arithmetic of the numba engine's kernels
(:mod:`adaptrack.engines._kernels`) operation for operation in the same order, compiled without
contraction or fast-math, and its Pinocchio calls are the library's own instantiations, so the
two engines must agree to the last bit: every native-against-numba comparison here is exact
(``np.array_equal``). Each plan is also compared with the reference engine (NumPy, another
order of operations) at 1e-12, and a native run is checked not to import Numba at all.
"""

from __future__ import annotations

import ctypes
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import native_bridge_or_skip
from test_compiled import _sampled, _two_link

from adaptrack.engines import native
from adaptrack.errors import SimulationDiverged
from adaptrack.model.robots import BUNDLED, load_robot
from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import prepare

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"
FIELDS = ("q", "dq", "theta_hat", "tau", "tau_command", "V")


@pytest.fixture(scope="module")
def bridge():
    return native_bridge_or_skip()


def _both(sim):
    """The run on the native engine and on the numba engine (the Python loop of the same kernels)."""
    try:
        sim.engine = "native"
        a = sim.run()
        sim.engine = "numba"
        b = sim.run()
    finally:
        sim.engine = "auto"
    return a, b


def _identical(a, b, fields=FIELDS):
    for field in fields:
        x, y = getattr(a, field, None), getattr(b, field, None)
        if x is None and y is None:
            continue
        assert np.array_equal(x, y), field


def _scenario_sim(name, *overrides):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prep = prepare(load_scenario(SCENARIOS / name, ["compare=[]", *overrides]))
    return prep.simulations[0]


# -- the C functions against the Python bindings --------------------------------------------------


def _c(bridge, name, *argtypes):
    fn = getattr(bridge._lib, name)
    fn.argtypes, fn.restype = list(argtypes), None
    return fn


def _ptr(a):
    return a.ctypes.data


@pytest.mark.parametrize("name", [*BUNDLED, "panda", "ur5", "xarm7", "z1", "double_pendulum"])
def test_each_call_equals_the_binding_to_the_last_bit(bridge, name, rng, random_configuration):
    robot = load_robot(name)
    model = robot.model
    data, reference = model.createData(), model.createData()
    m, d = bridge.address(model, data)
    vp, i64 = ctypes.c_void_p, ctypes.c_int64
    aba = _c(bridge, "adaptrack_aba", vp, vp, vp, vp, vp, vp)
    rnea = _c(bridge, "adaptrack_rnea", vp, vp, vp, vp, vp, vp)
    reg = _c(bridge, "adaptrack_regressor", vp, vp, vp, vp, vp, vp)
    body = _c(bridge, "adaptrack_body_regressor", vp, vp, i64, vp)
    jac = _c(bridge, "adaptrack_joint_jacobian", vp, vp, vp, i64, vp)
    nv, joint = model.nv, model.njoints - 1
    out, y, a6, j6 = np.zeros(nv), np.zeros((nv, 10 * joint)), np.zeros((6, 10)), np.zeros((6, nv))
    for q in random_configuration(model, rng, 20):
        v, w = rng.normal(size=nv), rng.normal(size=nv)
        aba(m, d, _ptr(q), _ptr(v), _ptr(w), _ptr(out))
        assert np.array_equal(out, pin.aba(model, reference, q, v, w))
        reg(m, d, _ptr(q), _ptr(v), _ptr(w), _ptr(y))
        assert np.array_equal(y, pin.computeJointTorqueRegressor(model, reference, q, v, w).reshape(nv, -1))
        rnea(m, d, _ptr(q), _ptr(v), _ptr(w), _ptr(out))
        assert np.array_equal(out, pin.rnea(model, reference, q, v, w))
        body(m, d, joint, _ptr(a6))
        assert np.array_equal(a6, pin.jointBodyRegressor(model, reference, joint))
        jac(m, d, _ptr(q), joint, _ptr(j6))
        assert np.array_equal(j6, pin.computeJointJacobian(model, reference, q, joint).reshape(6, nv))


@pytest.mark.parametrize("name", [*BUNDLED, "panda", "ur5", "xarm7"])
def test_frame_positions_equal_the_bindings_to_the_last_bit(bridge, name, rng, random_configuration):
    """The Cartesian figure's forward kinematics in C++ (one call for all rows) against Pinocchio's Python calls."""
    robot = load_robot(name)
    model = robot.model
    frame = model.getFrameId(robot.end_effector)
    q = np.array(list(random_configuration(model, rng, 50)))
    got = bridge.frame_positions(model, model.createData(), q[:, ::1], frame)
    reference = model.createData()
    for k in range(len(q)):
        pin.forwardKinematics(model, reference, q[k])
        assert np.array_equal(got[k], pin.updateFramePlacement(model, reference, frame).translation), k
    strided = np.asfortranarray(q)  # converted, not misread
    assert np.array_equal(bridge.frame_positions(model, model.createData(), strided, frame), got)
    with pytest.raises(native.NativeUnavailable, match="out of range"):
        bridge.frame_positions(model, model.createData(), q, model.nframes)


def test_addresses_are_checked(bridge, get_robot):
    model = get_robot("two_link_planar").model
    with pytest.raises(native.NativeUnavailable, match="not a pinocchio.Model"):
        bridge.address(model, model)  # a Model where the Data goes
    m1, _ = bridge.address(model, model.createData())
    m2, _ = bridge.address(model, model.createData())
    assert m1 == m2  # the object itself, not a copy


# -- whole loops: native against the Python loop, bit for bit --------------------------------------


@pytest.mark.parametrize(
    "name",
    [
        "two_link.yaml",
        "panda_payload.yaml",
        "ur5_payload.yaml",
        "panda_full.yaml",
        "xarm7_payload.yaml",
        "panda_base_parameters.yaml",
    ],
)
def test_bundled_scenarios_native_equals_python_loop(bridge, name):
    a, b = _both(_scenario_sim(name, "simulation.duration=1.0"))
    _identical(a, b)


def test_payload_phases_on_both_plans(bridge):
    # Body plan: Panda's payload swap (first switch at 4 s); regressor plan: a scheduled box
    # on the two-link arm with Coulomb friction in the plant.
    a, b = _both(
        _scenario_sim(
            "panda_payload_swap.yaml",
            "simulation.duration=3.0",
            "payloads.0.attach=1.0",
            "payloads.0.detach=2.0",
            "payloads.1.attach=2.0",
        )
    )
    assert list(np.unique(a.phase)) == [0, 1, 2]
    _identical(a, b)
    from adaptrack.model.robots import Payload
    from adaptrack.sim.simulation import ScheduledPayload

    box = Payload.box("forearm", mass=0.8, size=(0.1, 0.1, 0.1), com=(0.2, 0.0, 0.0), name="box")
    sim = _two_link("full", coulomb=[0.4, 0.1], payloads=[ScheduledPayload(box, t_on=0.4, t_off=1.1)])(True)
    a, b = _both(sim)
    assert list(np.unique(a.phase)) == [0, 1, 2]
    _identical(a, b)


@pytest.mark.parametrize("variant", ["lumped", "full_gamma", "coulomb_armature"])
def test_parameterizations_native_equals_python_loop(bridge, variant):
    if variant == "lumped":
        make = _two_link("lumped")
    elif variant == "full_gamma":
        g = np.random.default_rng(4).normal(size=(22, 22))
        make = _two_link("full", gamma=0.05 * (g @ g.T) / 22 + 0.1 * np.eye(22))
    else:
        make = _two_link(
            "full", space_kwargs={"coulomb": True, "armature": True}, coulomb=[0.3, 0.2], armature=[0.01, 0.02]
        )
    _identical(*_both(make(True)))


def test_one_dof_regressor_plan(bridge, get_robot):
    # A full Gamma keeps the lesson link off the scalar closed form: a 1 x k regressor.
    from adaptrack.control import SlotineLi
    from adaptrack.control.gains import Gains
    from adaptrack.control.laws import Gradient
    from adaptrack.control.trajectories import sines
    from adaptrack.model.parameters import Parameterization, ParameterSpace
    from adaptrack.sim.simulation import Simulation

    robot = get_robot("lesson_link")
    space = ParameterSpace.for_robot(robot)
    param = Parameterization.full(space)
    gamma = np.eye(param.size) * 0.5 + 0.01
    ctrl = SlotineLi(
        robot.model,
        param,
        Gradient(gamma, param.size),
        Gains.from_values(1, [5.0], [10.0]),
        param.from_full(space.theta_of(robot.model)) * 0.5,
    )
    sim = Simulation(robot, ctrl, sines([0.0], [[(1.0, 1.0, 0.0)]]), dt=1e-3, duration=1.0)
    _identical(*_both(sim))
    assert sim.last_plan.name == "columns"


@pytest.mark.parametrize(
    "overrides",
    [
        ["simulation.duration=1.0"],
        ["simulation.duration=1.003", "simulation.control_rate=250"],
        [
            "simulation.duration=1.0",
            "plant.sensor_noise.q=1e-4",
            "plant.sensor_noise.dq=1e-3",
            "plant.torque_noise=0.05",
        ],
    ],
)
def test_sampled_native_equals_python_loop(bridge, overrides):
    _identical(*_both(_sampled(*overrides)))


def test_sampled_saturated_and_body_plan(bridge):
    make = _two_link(
        "full",
        mode="sampled",
        control_rate=500.0,
        saturation=True,
        torque_noise=0.03,
        sensor_noise=(1e-4, 1e-3),
        seed=7,
        q0=np.array([0.6, 0.8]),
        coulomb=[0.3, 0.1],
    )
    _identical(*_both(make(True)))
    sim = _scenario_sim(
        "panda_payload.yaml",
        "simulation.duration=1.0",
        "simulation.mode=sampled",
        "simulation.control_rate=500",
        "plant.sensor_noise.q=1e-5",
        "plant.torque_noise=0.02",
    )
    sim.engine = "native"
    assert sim.plan.name == "body"
    _identical(*_both(sim))


def test_divergence_reported_at_the_same_step(bridge):
    reports = []
    for use_native in (True, False):
        sim = _two_link("full", gamma=1e9)(True)
        sim.engine = "native" if use_native else "numba"
        with pytest.raises(SimulationDiverged) as info:
            sim.run()
        reports.append(info.value)
    for use_native in (True, False):
        sim = _sampled("simulation.control_rate=50", "simulation.duration=10.0")
        sim.engine = "native" if use_native else "numba"
        with pytest.raises(SimulationDiverged) as info:
            sim.run()
        reports.append(info.value)
    for a, b in (reports[:2], reports[2:]):
        assert (a.time, a.quantity, a.index_name) == (b.time, b.quantity, b.index_name)
        _identical(a.result, b.result, ("q", "dq", "theta_hat", "tau"))


def test_progress_is_reported_in_order(bridge):
    sim = _scenario_sim("two_link.yaml", "simulation.duration=1.0")
    sim.engine = "native"
    seen = []
    sim.run(progress=lambda done, total: seen.append((done, total)))
    total = sim.n_samples - 1
    assert len(seen) >= 10 and all(t == total for _, t in seen)
    assert [d for d, _ in seen] == sorted(d for d, _ in seen) and seen[-1] == (total, total)


def test_native_is_used_by_default_once_built(bridge):
    sim = _scenario_sim("two_link.yaml", "simulation.duration=0.2")
    assert sim.plan.engine == "native" and native.bridge() is bridge


# -- modes, failures, the command ------------------------------------------------------------------


def _adaptrack(*args, env=None, timeout=120):
    return subprocess.run(
        [sys.executable, "-m", "adaptrack", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, **(env or {})},
        timeout=timeout,
    )


def test_bad_mode_is_one_line_exit_2(tmp_path):
    done = _adaptrack(
        "run", "scenarios/two_link.yaml", "--out", str(tmp_path / "out"), env={"ADAPTRACK_NATIVE": "fast"}
    )
    assert done.returncode == 2
    assert done.stderr.strip() == "adaptrack: error: ADAPTRACK_NATIVE='fast': allowed values are auto, build, off"
    assert not (tmp_path / "out").exists()


def _fake_compiler(folder: Path) -> str:
    """A "compiler" that answers --version and fails to compile anything."""
    script = folder / "fake-c++"
    script.write_text(
        '#!/bin/sh\nif [ "$1" = "--version" ]; then echo fake 1.0; exit 0; fi\n'
        'echo "fake-c++: error: cannot compile" >&2\nexit 1\n'
    )
    script.chmod(0o755)
    return str(script)


def _short_run(tmp_path, name, env, scenario="scenarios/two_link.yaml"):
    return _adaptrack(
        "run", scenario, "--set", "simulation.duration=0.1", "--no-plots", "--out", str(tmp_path / name), env=env
    )


def test_failed_build_is_one_line_exit_2_and_auto_falls_back(tmp_path):
    env = {"ADAPTRACK_CACHE": str(tmp_path / "cache"), "CXX": _fake_compiler(tmp_path), "ADAPTRACK_NATIVE": "build"}
    done = _short_run(tmp_path, "a", env)
    assert done.returncode == 2, done.stderr
    progress, line = done.stderr.strip().split("\n")  # the build's progress line, then the error
    assert progress.startswith("adaptrack: compiling the native loop into ")
    assert "the native bridge did not compile" in line and "build.log" in line
    assert not (tmp_path / "a").exists()
    # auto: nothing is built unasked; the run goes on on the numba engine and says nothing.
    done = _short_run(tmp_path, "b", {**env, "ADAPTRACK_NATIVE": "auto"})
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "b" / "summary.json").is_file()
    assert "native" not in done.stderr, done.stderr  # a build that failed is not hinted at again
    status = _adaptrack("native", env={**env, "ADAPTRACK_NATIVE": "auto"})
    assert status.returncode == 0 and "built: False" in status.stdout
    assert "last_failure: the native bridge did not compile" in status.stdout
    build = _adaptrack("native", "--build", env={**env, "ADAPTRACK_NATIVE": "auto"})
    assert build.returncode == 2 and build.stderr.count("\n") == 2 and "did not compile" in build.stderr


def test_broken_compiler_is_refused_before_any_build(tmp_path):
    env = {"ADAPTRACK_CACHE": str(tmp_path / "cache"), "CXX": "false"}
    status = _adaptrack("native", env=env)
    assert status.returncode == 0 and "available: False" in status.stdout
    assert "reason: the C++ compiler 'false' does not work" in status.stdout
    done = _short_run(tmp_path, "a", env)
    assert done.returncode == 0 and "hint" not in done.stderr and "native" not in done.stderr, done.stderr
    build = _adaptrack("native", "--build", env=env)
    assert build.returncode == 2
    assert build.stderr.strip() == (
        "adaptrack: error: the C++ compiler 'false' does not work (`false --version` exited 1)"
    )
    assert not list((tmp_path / "cache").glob("native-*/build.running"))


def test_hint_only_where_the_native_loop_would_serve(tmp_path):
    env = {"ADAPTRACK_CACHE": str(tmp_path / "cache")}  # an empty cache, a working compiler
    done = _short_run(tmp_path, "a", env)
    hints = [line for line in done.stderr.splitlines() if "hint" in line]
    assert done.returncode == 0 and hints == [native.HINT.format(cost=native.HINT_COST, gain=native.HINT_GAIN)]
    assert not list((tmp_path / "cache").glob("native-*/*.so"))  # nothing was built
    done = _short_run(tmp_path, "b", env, scenario="scenarios/lesson.yaml")  # the 1-DOF closed form: no gain
    assert done.returncode == 0 and "hint" not in done.stderr
    done = _short_run(tmp_path, "c", {**env, "ADAPTRACK_NATIVE": "off"})
    assert done.returncode == 0 and "hint" not in done.stderr


def test_status_shows_a_running_build(tmp_path, monkeypatch):
    monkeypatch.setenv("ADAPTRACK_CACHE", str(tmp_path / "cache"))
    folder = native.library_path().parent
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import fcntl, json, os, sys, time; from pathlib import Path\n"
            f"folder = Path({str(folder)!r}); folder.mkdir(parents=True)\n"
            "lock = open(folder / 'build.lock', 'w'); fcntl.flock(lock, fcntl.LOCK_EX)\n"
            "(folder / 'build.running').write_text(json.dumps({'pid': os.getpid(), 'started': time.time()}))\n"
            "print('ready', flush=True); time.sleep(60)",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "ready"
        status = _adaptrack("native", env={"ADAPTRACK_CACHE": str(tmp_path / "cache")})
        line = next(li for li in status.stdout.splitlines() if li.startswith("build_running:"))
        assert line.endswith(f"(pid {holder.pid})") and " since 20" in line
        done = _short_run(tmp_path, "a", {"ADAPTRACK_CACHE": str(tmp_path / "cache")})
        assert done.returncode == 0 and "hint" not in done.stderr  # a build is on its way
    finally:
        holder.kill()
        holder.wait()
    status = _adaptrack("native", env={"ADAPTRACK_CACHE": str(tmp_path / "cache")})
    assert "build_running" not in status.stdout  # the marker of a dead builder is stale


def test_missing_compiler_is_named(tmp_path):
    env = {"ADAPTRACK_CACHE": str(tmp_path), "CXX": "/nonexistent/c++"}
    done = _adaptrack("native", "--build", env=env)
    assert done.returncode == 2
    assert done.stderr.strip().startswith("adaptrack: error: the C++ compiler '/nonexistent/c++' did not start")


def test_build_says_it_loaded_the_one_already_built(bridge):
    done = _adaptrack("native", "--build")
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == f"already built: loaded {bridge.path} (sha256 verified)"


def test_off_mode_and_status(bridge):
    done = _adaptrack("native", env={"ADAPTRACK_NATIVE": "off"})
    assert done.returncode == 0 and "mode: off" in done.stdout
    done = _adaptrack("native")
    assert done.returncode == 0 and "built: True" in done.stdout and str(bridge.path) in done.stdout
    code = (
        "from adaptrack.engines import native; from adaptrack.scenario.runner import prepare; "
        "from adaptrack.scenario.files import load_scenario; "
        "s = prepare(load_scenario('scenarios/two_link.yaml', "
        "['compare=[]', 'simulation.duration=0.1'])).simulations[0]; "
        "s.run(); print(native.bridge() is None, s.last_plan.engine)"
    )
    done = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, "ADAPTRACK_NATIVE": "off"},
        timeout=120,
    )
    assert done.returncode == 0 and done.stdout.split() == ["True", "numba"], done.stderr


def test_fixed_model_native_equals_python_loop(bridge):
    from adaptrack.control import FixedModel

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prep = prepare(
            load_scenario(
                SCENARIOS / "panda_payload_swap.yaml",
                ["simulation.duration=3.0", "payloads.0.attach=1.0", "payloads.0.detach=2.0", "payloads.1.attach=2.0"],
            )
        )
    sim = next(s for s in prep.simulations if isinstance(s.controller, FixedModel))
    a, b = _both(sim)
    assert list(np.unique(a.phase)) == [0, 1, 2]
    _identical(a, b, ("q", "dq", "tau"))


# -- the C++ loops: the 1-DOF closed form, the reference engine, no Numba in the process -----------


def test_lesson_closed_form_native_equals_numba(bridge):
    sim = _scenario_sim("lesson.yaml", "simulation.duration=3.0")
    assert sim.plan.engine == "native" and sim.plan.name == "scalar"  # auto: the C++ closed form
    a, b = _both(sim)
    assert sim.last_plan.name == "scalar"
    _identical(a, b)


def test_chunked_native_run_equals_numba(bridge):
    # With a progress callback the C++ loop runs in ~50 calls, the last ABA result carried across.
    sim = _scenario_sim(
        "panda_payload_swap.yaml",
        "simulation.duration=1.0",
        "payloads.0.attach=0.3",
        "payloads.0.detach=0.6",
        "payloads.1.attach=0.6",
    )
    sim.engine = "native"
    a = sim.run(progress=lambda done, total: None)
    sim.engine = "numba"
    b = sim.run()
    sim.engine = "auto"
    assert list(np.unique(a.phase)) == [0, 1, 2]
    _identical(a, b)


def _plan_cases():
    from adaptrack.control import FixedModel

    def fixed():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            prep = prepare(load_scenario(SCENARIOS / "panda_payload.yaml", ["simulation.duration=0.5"]))
        return next(s for s in prep.simulations if isinstance(s.controller, FixedModel))

    return {
        "columns": lambda: _scenario_sim("two_link.yaml", "simulation.duration=1.0"),
        "body": lambda: _scenario_sim("panda_payload.yaml", "simulation.duration=0.5"),
        "basis": lambda: _two_link("lumped")(True),
        "known": fixed,
        "scalar": lambda: _scenario_sim("lesson.yaml", "simulation.duration=2.0"),
        "sampled columns": lambda: _sampled(
            "simulation.duration=1.0", "plant.sensor_noise.q=1e-4", "plant.torque_noise=0.05"
        ),
        "sampled body": lambda: _scenario_sim(
            "panda_payload.yaml",
            "simulation.duration=0.5",
            "simulation.mode=sampled",
            "simulation.control_rate=500",
            "plant.torque_noise=0.02",
        ),
    }


@pytest.mark.parametrize("case", list(_plan_cases()))
def test_every_native_plan_against_the_reference_engine(bridge, case):
    sim = _plan_cases()[case]()
    sim.engine = "native"
    a = sim.run()
    assert sim.last_plan.name == case.split()[-1]
    sim.engine = "reference"
    b = sim.run()
    for field in ("q", "dq", "theta_hat", "tau", "tau_command"):
        x, y = getattr(a, field, None), getattr(b, field, None)
        if x is None or y is None:
            continue
        assert np.isfinite(x).all() and np.isfinite(y).all(), field
        assert float(np.max(np.abs(x - y))) <= 1e-12 * max(1.0, float(np.max(np.abs(y)))), field


@pytest.mark.parametrize("scenario", ["panda_payload", "lesson", "two_link_sampled"])
def test_a_native_run_imports_neither_numba_nor_scipy(bridge, scenario, tmp_path):
    code = (
        "import sys, runpy\n"
        f"sys.argv = ['adaptrack', 'run', {scenario!r}, '--set', 'simulation.duration=0.05', '--set', 'compare=[]', "
        f"'--no-plots', '--no-report', '--quiet', '--out', {str(tmp_path / 'out')!r}]\n"
        "try:\n    runpy.run_module('adaptrack', run_name='__main__')\nexcept SystemExit as exc:\n    code = exc.code\n"
        "else:\n    code = 0\n"
        "import json\n"
        "loaded = sorted(m for m in ('numba', 'llvmlite', 'scipy') if m in sys.modules)\n"
        "from adaptrack.scenario.runner import prepare\nfrom adaptrack.scenario.files import load_scenario\n"
        f"sim = prepare(load_scenario({str(SCENARIOS / (scenario + '.yaml'))!r}, ['compare=[]'])).simulations[0]\n"
        "print(json.dumps({'code': code, 'engine': sim.plan.engine, 'loaded': loaded}))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr
    import json

    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report["code"] == 0 and report["engine"] == "native"
    assert report["loaded"] == [], report


def test_a_bridge_reading_another_workspace_layout_is_refused(bridge, monkeypatch):
    from adaptrack.engines import compiled_layout, native_bridge

    assert native_bridge._layout()[-5:] == (compiled_layout.HEADER, 0, 1, 2, 3)  # noqa: SLF001 (test)
    native_bridge.Bridge(bridge.path)  # the built one reads this layout
    swapped = list(native_bridge._layout())  # noqa: SLF001 (test)
    swapped[compiled_layout.H_DT], swapped[compiled_layout.H_PERIOD] = (
        swapped[compiled_layout.H_PERIOD],
        swapped[compiled_layout.H_DT],
    )
    monkeypatch.setattr(native_bridge, "_layout", lambda: tuple(swapped))
    with pytest.raises(native.NativeUnavailable, match="another workspace layout"):
        native_bridge.Bridge(bridge.path)


def test_the_loops_refuse_arrays_they_would_misread(bridge):
    from adaptrack.engines.native_bridge import _ptr

    a = np.zeros((4, 6))
    assert _ptr(a) == a.ctypes.data
    for bad in (a[:, ::2], a.astype(np.float32), np.asfortranarray(a)):
        with pytest.raises(ValueError, match="C-contiguous"):
            _ptr(bad)
    with pytest.raises(ValueError, match="int64"):
        _ptr(np.zeros(3), "i")


def test_divergence_in_a_later_chunk_is_reported_at_the_same_step(bridge):
    # With a progress callback the loops run in ~50 chunks: the step of a late divergence is
    # the chunk's base plus the loop's local step, as one call would report it.
    reports = []
    for engine_name in ("native", "numba"):
        sim = _sampled("simulation.control_rate=50", "simulation.duration=10.0")
        sim.engine = engine_name
        with pytest.raises(SimulationDiverged) as info:
            sim.run(progress=lambda done, total: None)
        reports.append(info.value)
    a, b = reports
    assert a.time > 0.5  # not in the first of the ~50 chunks
    assert (a.time, a.quantity, a.index_name) == (b.time, b.quantity, b.index_name)
    _identical(a.result, b.result, ("q", "dq", "theta_hat", "tau"))
