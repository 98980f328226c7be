"""The native engine (adaptrack.engines.native): the C++ bridge and its loops.

The bridge's Pinocchio calls are the library's own instantiations, so each equals the Python
binding's to the last bit. Its loops (``_native.cpp``) compute the reference engine's formulas
(NumPy, :mod:`adaptrack.engines.reference`: the readable specification) in plain loops, another
order of floating-point operations: every plan and bundled scenario is compared with the
reference engine at 1e-12 (relative to the field's scale), divergences are reported at the same
step, and a native run is checked to be the same to the last bit when repeated and chunked.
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
    """The run on the native engine and on the reference engine (the NumPy loops: the specification)."""
    try:
        sim.engine = "native"
        a = sim.run()
        sim.engine = "reference"
        b = sim.run()
    finally:
        sim.engine = "auto"
    return a, b


def _agree(a, b, fields=FIELDS, rel=1e-12):
    """Each field of two runs equal to ``rel`` of its scale (another order of operations)."""
    for field in fields:
        x, y = getattr(a, field, None), getattr(b, field, None)
        if x is None and y is None:
            continue
        assert x.shape == y.shape, field
        scale = max(1.0, float(np.max(np.abs(y))))
        assert float(np.max(np.abs(x - y))) <= rel * scale, (field, float(np.max(np.abs(x - y))))


def _agree_until_divergence(a, b):
    """Two diverged runs: the same step and quantity, and the first half of the samples to 1e-6.

    (Gains that make a run diverge also amplify the rounding differences of the two orders of
    operations from the start: 1e-7 of the motion's scale by 90 % of the run at Gamma = 1e9.)
    """
    assert (a.time, a.quantity, a.index_name) == (b.time, b.quantity, b.index_name)
    keep = len(a.result.time) // 2
    for field in ("q", "dq", "theta_hat", "tau"):
        x, y = getattr(a.result, field)[:keep], getattr(b.result, field)[:keep]
        assert float(np.max(np.abs(x - y))) <= 1e-6 * max(1.0, float(np.max(np.abs(y)))), field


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
def test_bundled_scenarios_native_equals_reference(bridge, name):
    a, b = _both(_scenario_sim(name, "simulation.duration=1.0"))
    _agree(a, b)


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
    _agree(a, b)
    from adaptrack.model.robots import Payload
    from adaptrack.sim.simulation import ScheduledPayload

    box = Payload.box("forearm", mass=0.8, size=(0.1, 0.1, 0.1), com=(0.2, 0.0, 0.0), name="box")
    sim = _two_link("full", coulomb=[0.4, 0.1], payloads=[ScheduledPayload(box, t_on=0.4, t_off=1.1)])(True)
    a, b = _both(sim)
    assert list(np.unique(a.phase)) == [0, 1, 2]
    _agree(a, b)


@pytest.mark.parametrize("variant", ["lumped", "full_gamma", "coulomb_armature"])
def test_parameterizations_native_equals_reference(bridge, variant):
    if variant == "lumped":
        make = _two_link("lumped")
    elif variant == "full_gamma":
        g = np.random.default_rng(4).normal(size=(22, 22))
        make = _two_link("full", gamma=0.05 * (g @ g.T) / 22 + 0.1 * np.eye(22))
    else:
        make = _two_link(
            "full", space_kwargs={"coulomb": True, "armature": True}, coulomb=[0.3, 0.2], armature=[0.01, 0.02]
        )
    _agree(*_both(make(True)))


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
    sim.engine = "native"
    assert sim.plan.name == "columns"
    _agree(*_both(sim))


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
def test_sampled_native_equals_reference(bridge, overrides):
    _agree(*_both(_sampled(*overrides)))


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
    _agree(*_both(make(True)))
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
    _agree(*_both(sim))


def test_divergence_reported_at_the_same_step(bridge):
    reports = []
    for use_native in (True, False):
        sim = _two_link("full", gamma=1e9)(True)
        sim.engine = "native" if use_native else "reference"
        with pytest.raises(SimulationDiverged) as info:
            sim.run()
        reports.append(info.value)
    for use_native in (True, False):
        sim = _sampled("simulation.control_rate=50", "simulation.duration=10.0")
        sim.engine = "native" if use_native else "reference"
        with pytest.raises(SimulationDiverged) as info:
            sim.run()
        reports.append(info.value)
    for a, b in (reports[:2], reports[2:]):
        _agree_until_divergence(a, b)


def test_progress_is_reported_in_order(bridge):
    sim = _scenario_sim("two_link.yaml", "simulation.duration=1.0")
    sim.engine = "native"
    seen = []
    sim.run(progress=lambda done, total: seen.append((done, total)))
    total = sim.n_samples - 1
    assert len(seen) >= 10 and all(t == total for _, t in seen)
    assert [d for d, _ in seen] == sorted(d for d, _ in seen) and seen[-1] == (total, total)


def test_native_is_the_default(bridge):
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
    assert progress.startswith(f"adaptrack: {native.BUILD_NOTICE} into ")
    assert "the native bridge did not compile" in line and "build.log" in line
    assert not (tmp_path / "a").exists()
    # auto: the failed build is not retried; the reference engine runs, saying why in one line.
    done = _short_run(tmp_path, "b", {**env, "ADAPTRACK_NATIVE": "auto"})
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "b" / "summary.json").is_file()
    warnings_ = [li for li in done.stderr.splitlines() if "native" in li]
    assert len(warnings_) == 1 and "the reference engine runs" in warnings_[0], done.stderr
    assert "its last build failed" in warnings_[0] and "adaptrack native --build" in warnings_[0]
    assert "building" not in done.stderr
    status = _adaptrack("native", env={**env, "ADAPTRACK_NATIVE": "auto"})
    assert status.returncode == 0 and "built: False" in status.stdout
    assert "last_failure: the native bridge did not compile" in status.stdout
    build = _adaptrack("native", "--build", env={**env, "ADAPTRACK_NATIVE": "auto"})
    assert build.returncode == 2 and build.stderr.count("\n") == 2 and "did not compile" in build.stderr


def test_broken_compiler_falls_back_before_any_build(tmp_path):
    env = {"ADAPTRACK_CACHE": str(tmp_path / "cache"), "CXX": "false"}
    status = _adaptrack("native", env=env)
    assert status.returncode == 0 and "available: False" in status.stdout
    assert "reason: the C++ compiler 'false' does not work" in status.stdout
    done = _short_run(tmp_path, "a", env)
    lines = [li for li in done.stderr.splitlines() if "native" in li]
    assert done.returncode == 0 and len(lines) == 1, done.stderr
    assert "the reference engine runs" in lines[0] and "the C++ compiler 'false' does not work" in lines[0]
    build = _adaptrack("native", "--build", env=env)
    assert build.returncode == 2
    assert build.stderr.strip() == (
        "adaptrack: error: the C++ compiler 'false' does not work (`false --version` exited 1)"
    )
    assert not list((tmp_path / "cache").glob("native-*/build.running"))


@pytest.mark.slow  # (a whole build into an empty cache: about 10 s of CPU)
def test_first_use_builds_once_with_a_progress_line(tmp_path):
    env = {"ADAPTRACK_CACHE": str(tmp_path / "cache")}  # an empty cache, a working compiler
    done = _short_run(tmp_path, "a", env, scenario="scenarios/lesson.yaml")
    assert done.returncode == 0, done.stderr
    lines = done.stderr.splitlines()
    assert lines[0].startswith(f"adaptrack: {native.BUILD_NOTICE} into {tmp_path / 'cache'}")
    assert lines[1].startswith("adaptrack: native engine built in ") and lines[1].endswith(" s")
    assert len(list((tmp_path / "cache").glob("native-*/*.so"))) == 1
    done = _short_run(tmp_path, "b", env, scenario="scenarios/lesson.yaml")  # built: not again, nothing said
    assert done.returncode == 0 and "native" not in done.stderr, done.stderr
    done = _short_run(tmp_path, "c", {**env, "ADAPTRACK_NATIVE": "off"})
    assert done.returncode == 0 and "native" not in done.stderr, done.stderr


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
    assert done.returncode == 0 and done.stdout.split() == ["True", "reference"], done.stderr


def test_fixed_model_native_equals_reference(bridge):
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
    _agree(a, b, ("q", "dq", "tau"))


# -- the C++ loops: the 1-DOF closed form, chunks, repeats, the reference engine, the process -------


def test_lesson_closed_form_native_equals_reference(bridge):
    sim = _scenario_sim("lesson.yaml", "simulation.duration=3.0")
    assert sim.plan.engine == "native" and sim.plan.name == "scalar"  # auto: the C++ closed form
    a, b = _both(sim)
    _agree(a, b)


def test_a_native_run_is_the_same_to_the_last_bit_when_repeated_and_chunked(bridge):
    # One call per chunk of the desired motion (~50 with a progress callback, else CHUNK_STEPS):
    # the state carried across calls, the results those of one call, to the last bit.
    for sim in (
        _scenario_sim("panda_payload.yaml", "simulation.duration=1.0"),
        _sampled("simulation.duration=1.0", "plant.torque_noise=0.05"),
        _scenario_sim("two_link_composite.yaml", "simulation.duration=1.0"),
    ):
        sim.engine = "native"
        a, b = sim.run(), sim.run(progress=lambda done, total: None)
        sim.engine = "auto"
        _identical(a, b)


def test_chunked_native_run_equals_reference(bridge):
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
    sim.engine = "reference"
    b = sim.run()
    sim.engine = "auto"
    assert list(np.unique(a.phase)) == [0, 1, 2]
    _agree(a, b)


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
def test_a_native_run_imports_neither_scipy_nor_pandas(bridge, scenario, tmp_path):
    code = (
        "import sys, runpy\n"
        f"sys.argv = ['adaptrack', 'run', {scenario!r}, '--set', 'simulation.duration=0.05', '--set', 'compare=[]', "
        f"'--no-plots', '--no-report', '--quiet', '--out', {str(tmp_path / 'out')!r}]\n"
        "try:\n    runpy.run_module('adaptrack', run_name='__main__')\nexcept SystemExit as exc:\n    code = exc.code\n"
        "else:\n    code = 0\n"
        "import json\n"
        "loaded = sorted(m for m in ('scipy', 'pandas') if m in sys.modules)\n"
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


def test_the_workspace_is_a_typed_structure_over_one_flat_array():
    from adaptrack.engines.compiled_layout import LawDims, LawWorkspace, Plan, Workspace, WorkspaceDims

    spec = Workspace.spec  # the numbering the C++ reads: 13 header scalars, 32 field offsets
    assert (len(spec.scalars), len(spec.fields), spec.header) == (13, 32, 45)
    assert spec.slot("nv") == 0 and spec.slot("dt") == 9 and spec.slot("x") == 13 and spec.slot("lim") == 44
    assert LawWorkspace.spec.header == 51 and LawWorkspace.spec.slot("yp") == 15
    w = Workspace(WorkspaceDims(nv=2, p=3, n_full=20, selection=3, gamma=3))
    assert w.array.dtype == np.float64 and w.array.size == w.size
    assert w.array[spec.slot("x")] == spec.header and w.x.size == 2 * 2 + 3  # offsets in the header
    w.dt, w.plan, w.gamma_full = 1e-3, Plan.BASIS, True
    assert w.array[spec.slot("dt")] == 1e-3 and w.plan is Plan.BASIS and w.gamma_full is True
    w.lam[:] = [[1.0, 2.0], [3.0, 4.0]]  # a view of the array, (nv, nv) row-major
    start = w.offsets["lam"]
    assert w.lam.shape == (2, 2) and list(w.array[start : start + 4]) == [1.0, 2.0, 3.0, 4.0]
    assert w.k.shape == (4, 7) and np.shares_memory(w.k, w.array)
    with pytest.raises(AttributeError, match="view of the workspace"):
        w.gam = np.zeros(3)
    lw = LawWorkspace(LawDims(nv=2, p=3, n_full=20, n_bodies=0, n_viscous=0, n_inertial=20))
    assert lw.baug.shape == (20, 4) and lw.sup.shape == (2, 2) and lw.array[51 - 36] == 51


def test_a_bridge_reading_another_workspace_layout_is_refused(bridge, monkeypatch):
    import dataclasses

    from adaptrack.engines import compiled_layout, native_bridge

    spec = compiled_layout.Workspace.spec
    assert native_bridge._layout()[-5:] == (spec.header, 0, 1, 2, 3)  # noqa: SLF001 (test)
    native_bridge.Bridge(bridge.path)  # the built one reads this layout
    scalars = list(spec.scalars)  # a declaration with two header scalars swapped, by name
    i, j = spec.slot("dt"), spec.slot("period")
    scalars[i], scalars[j] = scalars[j], scalars[i]
    swapped = dataclasses.replace(spec, scalars=tuple(scalars))
    assert swapped.slot("dt") == j and swapped.slot("period") == i
    monkeypatch.setattr(compiled_layout.Workspace, "spec", swapped)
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
    for engine_name in ("native", "reference"):
        sim = _sampled("simulation.control_rate=50", "simulation.duration=10.0")
        sim.engine = engine_name
        with pytest.raises(SimulationDiverged) as info:
            sim.run(progress=lambda done, total: None)
        reports.append(info.value)
    a, b = reports
    assert a.time > 0.5  # not in the first of the ~50 chunks
    _agree_until_divergence(a, b)
