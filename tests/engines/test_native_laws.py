"""The native engine's general loop (adaptrack/laws.hpp, general_loop.hpp) against the reference engine.

The C++ general loop computes the reference engine's formulas (NumPy, the readable
specification) in plain loops, another order of floating-point operations, and calls
Pinocchio's own compiled instantiations (``computeJointJacobiansTimeVariation`` too), so every
native-against-reference comparison here agrees to 1e-10 of each field's scale: each law
(gradient with a diagonal or full gain, physically consistent with both viscous rules,
composite), each modification (dead zone, σ-modification, bounds, saturation awareness), each
plant option (sensor noise, torque noise, saturation, Coulomb / armature columns), continuous
and sampled, payload phases and divergence. Chunking is checked to the last bit: a run cut
into chunks of 7 or 1 steps equals the run in one call.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest
from test_compiled_laws import _composite, _gradient, _setup, _sim

from adaptrack.control.laws import PhysicallyConsistent, Robust
from adaptrack.engines import native
from adaptrack.errors import SimulationDiverged
from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import prepare

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"
FIELDS = ("q", "dq", "theta_hat", "tau", "tau_command", "V")


@pytest.fixture(scope="module")
def bridge():
    try:
        return native.bridge(wait=True)
    except native.NativeUnavailable as exc:
        if os.environ.get("CI"):
            raise
        pytest.skip(f"no native bridge here: {exc}")


def _identical(sim, fields=FIELDS, progress=None, rel=1e-10):
    """``sim`` on the native engine's general loop and on the reference engine: every field to ``rel``."""
    try:
        sim.engine = "native"
        assert "general loop" in sim.plan.note, sim.plan
        a = sim.run(progress=progress)
        sim.engine = "reference"
        b = sim.run()
    finally:
        sim.engine = "auto"
    for field in fields:
        x, y = getattr(a, field, None), getattr(b, field, None)
        if x is None and y is None:
            continue
        assert x.shape == y.shape, field
        assert float(np.max(np.abs(x - y))) <= rel * max(1.0, float(np.max(np.abs(y)))), field
    return a


def _scenario_sim(name, *overrides):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return prepare(load_scenario(SCENARIOS / name, ["compare=[]", *overrides])).simulations[0]


def _physical(rule="log"):
    return lambda param: PhysicallyConsistent(
        param, {"upper_arm": 0.5, "default": 1.5}, viscous_gamma=0.2, viscous_rule=rule
    )


def _cases():
    robot, param, theta, _ = _setup()
    phi0 = param.from_full(theta) * 0.7
    lower, upper = phi0 - 0.02 * np.abs(phi0) - 1e-3, phi0 + 0.02 * np.abs(phi0) + 1e-3
    a = np.random.default_rng(4).normal(size=(param.size, param.size))
    full_gamma = 0.05 * (a @ a.T) / param.size + 0.1 * np.eye(param.size)
    noisy = {"sensor_noise": (2e-3, 0.1), "seed": 3}
    hard = {"saturation": True, "q0": np.array([0.6, 0.8])}
    return {
        "sensor_noise": lambda: _sim(_gradient(), **noisy),
        "torque_noise_saturation": lambda: _sim(_gradient(), torque_noise=0.05, seed=5, **hard),
        "deadzone": lambda: _sim(_gradient(), robust=Robust(deadzone=0.05), **noisy),
        "sigma_full_gamma": lambda: _sim(_gradient(full_gamma), robust=Robust(sigma=0.5), **noisy),
        "bounds": lambda: _sim(_gradient(2.0), robust=Robust(lower=lower, upper=upper)),
        "saturation_aware": lambda: _sim(_gradient(), saturation_aware=True, **hard),
        "basis_noise": lambda: _sim(_gradient(), kind="lumped", robust=Robust(sigma=0.2), **noisy),
        "coulomb_armature_noise": lambda: _sim(
            _gradient(),
            space_kwargs={"coulomb": True, "armature": True},
            coulomb=[0.3, 0.2],
            armature=[0.01, 0.02],
            **noisy,
        ),
        "physical_log": lambda: _sim(_physical("log"), duration=0.4),
        "physical_gradient": lambda: _sim(_physical("gradient"), duration=0.4),
        "physical_every_option": lambda: _sim(
            _physical(),
            robust=Robust(sigma=0.3),
            saturation_aware=True,
            torque_noise=0.03,
            seed=2,
            sensor_noise=(1e-4, 1e-3),
            duration=0.3,
            **hard,
        ),
        "composite_every_option": lambda: _sim(
            _composite(weight=(10.0, 10.0), forgetting=0.5, gain_bound=40.0),
            robust=Robust(sigma=0.2, deadzone=0.01),
            saturation_aware=True,
            sensor_noise=(1e-4, 1e-3),
            torque_noise=0.02,
            seed=9,
            duration=0.3,
            **hard,
        ),
        "composite_basis": lambda: _sim(_composite(forgetting=0.5, gain_bound=40.0), kind="lumped", duration=0.3),
        "sampled_sigma_noise": lambda: _sim(
            _gradient(),
            robust=Robust(sigma=0.3),
            mode="sampled",
            control_rate=250.0,
            torque_noise=0.05,
            seed=4,
            sensor_noise=(1e-4, 1e-3),
            duration=0.4,
            **hard,
        ),
        "sampled_physical_bounds": lambda: _sim(
            _physical(),
            robust=Robust(lower=lower, upper=upper),
            mode="sampled",
            control_rate=500.0,
            duration=0.4,
        ),
        "sampled_composite_aware": lambda: _sim(
            _composite(weight=(10.0, 10.0)),
            saturation_aware=True,
            mode="sampled",
            control_rate=1000.0,
            duration=0.3,
            **hard,
        ),
        "sampled_coulomb_armature_deadzone": lambda: _sim(
            _gradient(),
            robust=Robust(deadzone=0.02),
            space_kwargs={"coulomb": True, "armature": True},
            coulomb=[0.3, 0.2],
            armature=[0.01, 0.02],
            mode="sampled",
            control_rate=500.0,
            duration=0.3,
            **noisy,
        ),
        "sampled_basis_sigma": lambda: _sim(
            _gradient(),
            kind="lumped",
            robust=Robust(sigma=0.2),
            mode="sampled",
            control_rate=250.0,
            duration=0.3,
        ),
    }


@pytest.mark.parametrize("case", list(_cases()))
def test_each_law_and_option_native_equals_reference(bridge, case):
    sim = _cases()[case]()
    a = _identical(sim)
    if "saturation" in case or "every_option" in case or "aware" in case or "sampled_sigma" in case:
        assert np.any(np.abs(a.tau_command[:, 0]) > 60.0)  # the limit is reached: the option is exercised


@pytest.mark.parametrize(
    "name, overrides, plan",
    [
        ("two_link_robust.yaml", ["simulation.duration=0.5"], "columns"),
        ("panda_physically_consistent.yaml", ["simulation.duration=0.2"], "body"),
        ("two_link_composite.yaml", ["simulation.duration=0.3"], "columns"),
        (
            "panda_payload.yaml",
            [
                "simulation.duration=0.1",
                "controller.adaptation.law=composite",
                "controller.adaptation.composite.filter_bandwidth=20.0",
                "controller.adaptation.composite.weight=10.0",
            ],
            "body",
        ),
        (
            "lesson.yaml",
            [
                "simulation.duration=0.3",
                "controller.adaptation.law=composite",
                "controller.adaptation.composite.filter_bandwidth=5.0",
            ],
            "basis",
        ),  # one joint
        (
            "two_link_robust.yaml",
            ["simulation.mode=sampled", "simulation.duration=0.503", "simulation.control_rate=250"],
            "columns",
        ),  # ends between two samples
        (
            "panda_physically_consistent.yaml",
            ["simulation.mode=sampled", "simulation.duration=0.2", "simulation.control_rate=500"],
            "body",
        ),
        (
            "two_link_composite.yaml",
            ["simulation.mode=sampled", "simulation.duration=0.3", "simulation.control_rate=1000"],
            "columns",
        ),
    ],
)
def test_bundled_law_scenarios_native_equals_reference(bridge, name, overrides, plan):
    sim = _scenario_sim(name, *overrides)
    sim.engine = "native"
    assert sim.plan.name == plan
    _identical(sim)


def test_payload_phases_on_the_general_loop(bridge):
    from adaptrack.model.robots import Payload
    from adaptrack.sim.simulation import ScheduledPayload

    box = Payload.box("forearm", mass=0.8, size=(0.1, 0.1, 0.1), com=(0.2, 0.0, 0.0), name="box")
    for mode in ({}, {"mode": "sampled", "control_rate": 500.0}):
        sim = _sim(
            _gradient(),
            robust=Robust(sigma=0.3),
            sensor_noise=(1e-4, 1e-3),
            seed=2,
            duration=0.6,
            payloads=[ScheduledPayload(box, t_on=0.2, t_off=0.4)],
            **mode,
        )
        a = _identical(sim)
        assert list(np.unique(a.phase)) == [0, 1, 2]
    sim = _scenario_sim(
        "panda_payload_swap.yaml",
        "simulation.duration=0.6",
        "payloads.0.attach=0.2",
        "payloads.0.detach=0.4",
        "payloads.1.attach=0.4",
        "controller.adaptation.law=composite",
        "controller.adaptation.composite.weight=10.0",
    )
    a = _identical(sim, progress=lambda done, total: None)  # the native loop in ~50 chunks
    assert list(np.unique(a.phase)) == [0, 1, 2]


def test_divergence_is_reported_at_the_same_step(bridge):
    for kwargs in (
        {"duration": 1.0},
        {"robust": Robust(sigma=0.3), "mode": "sampled", "control_rate": 50.0, "duration": 10.0},
    ):
        reports = []
        for name in ("native", "reference"):
            gradient = _gradient(1e9) if "mode" not in kwargs else _gradient()
            sim = _sim(gradient, sensor_noise=(1e-4, 1e-3), seed=1, engine=name, **kwargs)
            with pytest.raises(SimulationDiverged) as info:
                sim.run(progress=(lambda done, total: None) if name == "native" else None)
            reports.append(info.value)
        a, b = reports
        assert (a.time, a.quantity, a.index_name) == (b.time, b.quantity, b.index_name)
        keep = max(1, len(a.result.time) // 2)  # (the gains that diverge amplify rounding from the start)
        for field in ("q", "dq", "theta_hat", "tau", "tau_command"):
            if getattr(b.result, field) is None or getattr(b.result, field).size == 0:
                assert getattr(a.result, field) is None or getattr(a.result, field).size == 0, field
                continue
            x, y = getattr(a.result, field)[:keep], getattr(b.result, field)[:keep]
            assert float(np.max(np.abs(x - y))) <= 1e-6 * max(1.0, float(np.max(np.abs(y)))), field


@pytest.mark.parametrize(
    "name, overrides",
    [
        ("two_link_robust.yaml", ["simulation.duration=0.1"]),
        ("two_link_composite.yaml", ["simulation.duration=0.1"]),
        ("panda_physically_consistent.yaml", ["simulation.duration=0.05"]),
        (
            "two_link_robust.yaml",
            [
                "simulation.mode=sampled",
                "simulation.control_rate=250",
                "simulation.duration=0.1",
                "plant.torque_noise=0.05",
            ],
        ),
    ],
)
def test_the_native_general_loop_in_tiny_chunks_equals_one_call(bridge, name, overrides, monkeypatch):
    import adaptrack.engines.base as base
    import adaptrack.engines.compiled_runs as compiled_runs
    from adaptrack.engines import choose

    sim = _scenario_sim(name, *overrides)

    def outcome(engine_name, chunk):
        for module in (base, compiled_runs):
            monkeypatch.setattr(module, "CHUNK_STEPS", chunk)
        problem = sim.problem()
        chosen, plan = choose(problem, engine_name)
        return chosen.run(problem, plan)

    whole = outcome("native", 10**9)
    for chunk in (7, 1):
        parts = outcome("native", chunk)
        assert whole.divergence is None and parts.divergence is None
        for field in ("states", "torques", "commands"):
            assert np.array_equal(getattr(whole, field), getattr(parts, field)), (chunk, field)


@pytest.mark.parametrize(
    "case",
    [
        "sigma_full_gamma",
        "physical_every_option",
        "composite_every_option",
        "sampled_physical_bounds",
        "sampled_composite_aware",
    ],
)
def test_the_native_general_loop_against_the_reference_engine(bridge, case):
    sim = _cases()[case]()
    sim.engine = "native"
    a = sim.run()
    sim.engine = "reference"
    b = sim.run()
    for field in ("q", "dq", "theta_hat", "tau", "tau_command"):
        x, y = getattr(a, field), getattr(b, field)
        assert np.isfinite(x).all() and np.isfinite(y).all(), field
        assert float(np.max(np.abs(x - y))) <= 1e-10 * max(1.0, float(np.max(np.abs(y)))), field


def test_auto_takes_the_native_general_loop(bridge):
    for sim in (
        _sim(_gradient(), robust=Robust(sigma=0.3), duration=0.01),
        _sim(_physical(), sensor_noise=(1e-4, 1e-3), duration=0.01),
        _sim(_composite(), mode="sampled", control_rate=500.0, duration=0.01),
    ):
        assert sim.plan.engine == "native" and "general loop" in sim.plan.note


@pytest.mark.parametrize("scenario", ["two_link_composite", "panda_physically_consistent"])
def test_a_native_general_run_imports_no_scipy(bridge, scenario, tmp_path):
    argv = [
        "adaptrack",
        "run",
        scenario,
        "--set",
        "simulation.duration=0.05",
        "--set",
        "compare=[]",
    ]
    argv += ["--no-plots", "--no-report", "--quiet", "--out", str(tmp_path / "out")]
    code = textwrap.dedent(f"""
        import sys, runpy
        sys.argv = {argv!r}
        try:
            runpy.run_module("adaptrack", run_name="__main__")
        except SystemExit as exc:
            code = exc.code
        else:
            code = 0
        from adaptrack.scenario.runner import prepare
        from adaptrack.scenario.files import load_scenario
        file = load_scenario({str(SCENARIOS / (scenario + ".yaml"))!r}, ["compare=[]"])
        sim = prepare(file).simulations[0]
        loaded = sorted(m for m in ("scipy",) if m in sys.modules)
        print("report", code, sim.plan.engine, "general loop" in sim.plan.note, loaded)
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "report 0 native True []", done.stdout


def test_a_bridge_reading_another_law_layout_is_refused(bridge, monkeypatch):
    import dataclasses

    from adaptrack.engines import compiled_layout, native_bridge

    spec = compiled_layout.LawWorkspace.spec
    expected = native_bridge._law_layout()  # noqa: SLF001 (test)
    assert expected[-4:] == (spec.header, 0, 1, 2)
    native_bridge.Bridge(bridge.path)  # the built one reads this layout
    scalars = list(spec.scalars)  # a declaration with two header scalars swapped, by name
    i, j = spec.slot("sigma"), spec.slot("deadzone")
    scalars[i], scalars[j] = scalars[j], scalars[i]
    monkeypatch.setattr(compiled_layout.LawWorkspace, "spec", dataclasses.replace(spec, scalars=tuple(scalars)))
    assert native_bridge._law_layout() != expected  # noqa: SLF001 (test)
    with pytest.raises(native.NativeUnavailable, match="another law workspace layout"):
        native_bridge.Bridge(bridge.path)
