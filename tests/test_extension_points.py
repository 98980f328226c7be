"""Extension points, each shown by a worked example that counts the files it needs.

Each example copies the package into a temporary folder, adds the extension there and nothing
else, and runs the real command line on that copy (``PYTHONPATH`` first). The file count of the
addition is checked against docs/architecture.md's targets: a new adaptation law, controller,
plant or figure selectable from YAML is one module (plus its test and its docs: three files); a new
option of the simulation itself is its schema field and its keyword of ``Simulation`` (plus its
test and its docs: four files).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "adaptrack"


def _copy_package(tmp_path: Path) -> Path:
    copy = tmp_path / "src" / "adaptrack"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    return copy


def _added_or_changed(copy: Path) -> list[str]:
    """Files of the copy that differ from the package or are new (relative paths)."""
    changed = []
    for path in sorted(copy.rglob("*")):
        if not path.is_file() or "__pycache__" in path.parts:
            continue
        rel = path.relative_to(copy)
        original = PACKAGE / rel
        if not original.exists() or original.read_bytes() != path.read_bytes():
            changed.append(str(rel))
    return changed


def _run(copy: Path, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(copy.parent), "ADAPTRACK_ROBOTS": str(ROOT / "robots")}
    return subprocess.run(
        [sys.executable, "-m", "adaptrack", *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=600
    )


LEAKY_LAW = '''
"""A leaky gradient law (sigma-modification): dphi/dt = -Gamma Y^T s - sigma phi."""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import Field

from adaptrack.control.gains import as_spd
from adaptrack.control.laws.base import AdaptationLaw
from adaptrack.control.laws.registry import LawEntry, LawRequest, register_law
from adaptrack.schema_types import Real, Strict


class LeakyGradientSpec(Strict):
    """``adaptation.leaky_gradient``: the leak sigma [1/s]."""

    sigma: Annotated[Real, Field(gt=0)] = 0.5


class LeakyGradient(AdaptationLaw):
    name = "leaky_gradient"

    def __init__(self, gamma, size, sigma):
        self.gamma = as_spd("Gamma", gamma, size)
        self.sigma = float(sigma)

    def rate(self, regressor, s, phi_hat):
        return -(self.gamma @ (regressor.T @ s)) - self.sigma * phi_hat

    def lyapunov(self, phi_error, internal=None, phi_hat=None):
        phi_error = np.atleast_2d(phi_error)
        return 0.5 * np.einsum("ni,ij,nj->n", phi_error, np.linalg.inv(self.gamma), phi_error)


def _build(request: LawRequest) -> LeakyGradient:
    return LeakyGradient(request.resolved_gamma(), request.parameterization.size, request.options.sigma)


register_law(LawEntry("leaky_gradient", _build, options=LeakyGradientSpec, summary="gradient with a leak"))
'''

SCENARIO = """
name: leaky
robot: {name: two_link_planar}
controller:
  type: slotine_li
  gains: {Lambda: [6.0, 6.0], K_D: [12.0, 4.0]}
  parameterization: {kind: full}
  initial_estimates: {scale: 0.5}
  adaptation:
    law: leaky_gradient
    gamma: 0.5
    leaky_gradient: {sigma: SIGMA}
trajectory:
  type: sines
  offsets: [-0.6, 0.8]
  sines:
    - [{amplitude: 0.7, omega: 1.1}]
    - [{amplitude: 0.8, omega: 1.7, phase: 1.0}]
simulation: {dt: 1e-3, duration: 0.5}
outputs: {plots: [], report: false}
compare: []
"""


@pytest.mark.slow
def test_a_new_law_is_one_module(tmp_path):
    copy = _copy_package(tmp_path)
    (copy / "control" / "laws" / "leaky_gradient.py").write_text(textwrap.dedent(LEAKY_LAW))
    assert _added_or_changed(copy) == ["control/laws/leaky_gradient.py"]

    (tmp_path / "leaky.yaml").write_text(SCENARIO.replace("SIGMA", "0.5"))
    done = _run(copy, "run", "leaky.yaml", "--out", "out", "--quiet", cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert "leaky_gradient" in json.dumps(summary)
    # The leak pulls the estimates toward zero: with a huge leak they stay near zero.
    (tmp_path / "leaky.yaml").write_text(SCENARIO.replace("SIGMA", "500.0"))
    done = _run(copy, "run", "leaky.yaml", "--out", "out_big", "--quiet", cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    small = json.loads((tmp_path / "out" / "summary.json").read_text())
    big = json.loads((tmp_path / "out_big" / "summary.json").read_text())

    def final(summary):
        return np.array([entry["final"] for entry in summary["parameters"].values()], float)

    assert np.linalg.norm(final(big)) < 0.5 * np.linalg.norm(final(small))

    # Its options are validated and located like every built-in law's, and the law is listed.
    (tmp_path / "leaky.yaml").write_text(SCENARIO.replace("SIGMA", "-1.0"))
    bad = _run(copy, "check", "leaky.yaml", cwd=tmp_path)
    assert bad.returncode == 2 and "controller.adaptation.leaky_gradient.sigma" in bad.stderr, bad.stderr
    (tmp_path / "leaky.yaml").write_text(
        SCENARIO.replace("law: leaky_gradient", "law: leaky").replace("    leaky_gradient: {sigma: SIGMA}\n", "")
    )
    bad = _run(copy, "check", "leaky.yaml", cwd=tmp_path)
    assert bad.returncode == 2 and "'leaky_gradient'" in bad.stderr and "'gradient'" in bad.stderr, bad.stderr


def test_every_built_in_law_is_registered_by_its_module():
    from adaptrack.control.laws.registry import law_entries
    from adaptrack.scenario.controller_schema import AdaptationSpec

    entries = law_entries()
    assert list(entries)[:3] == ["gradient", "composite", "physically_consistent"]
    for name, entry in entries.items():
        assert entry.build.__module__ == f"adaptrack.control.laws.{name}"
        if entry.options is not None:
            assert name in AdaptationSpec.model_fields
    law = AdaptationSpec.model_fields["law"].annotation
    assert set(law.__args__) == set(entries)


EULER_PLANT = '''
"""A plant integrated by semi-implicit Euler on Pinocchio's ABA: a worked example of a new plant."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, ClassVar

import numpy as np
import pinocchio as pin
from pydantic import Field

from adaptrack.engines.base import Engine, LoopOutcome, Plan, Problem
from adaptrack.engines.plants import PlantEntry, PlantOptionError, PlantRequest, register_plant
from adaptrack.engines.registry import register
from adaptrack.engines.stepped import run_stepped
from adaptrack.errors import InvalidParameter
from adaptrack.schema_types import Integer, Strict


@dataclass(frozen=True)
class EulerSettings:
    engine: ClassVar[str] = "semi_implicit"
    label: ClassVar[str] = "the semi-implicit Euler plant's"
    substeps: int = 4

    def bind(self, sim):
        if sim.mode != "sampled":
            raise InvalidParameter("the semi-implicit plant runs the controller sampled")
        return self, EulerPlant(sim, self)

    def summary(self, sim):
        return {"plant": self.engine, "substeps": self.substeps, "log_step": sim.dt, "control": "sampled"}


class EulerPlant:
    engine, label = EulerSettings.engine, EulerSettings.label

    def __init__(self, sim, settings):
        self.models = [dyn.model for dyn in sim.plant.dynamics]
        self.datas = [model.createData() for model in self.models]
        self.timestep = sim.dt / settings.substeps
        self.phase, self.tau = 0, np.zeros(sim.robot.nv)

    def reset(self, q, dq):
        self.q, self.dq, self.phase = np.array(q, float), np.array(dq, float), 0

    def set_phase(self, index):
        self.phase = index

    def set_torque(self, tau):
        self.tau = np.array(tau, float)

    def applied_torque(self, tau):
        return tau

    def step(self, count=1):
        model, data = self.models[self.phase], self.datas[self.phase]
        for _ in range(count):
            ddq = pin.aba(model, data, self.q, self.dq, self.tau - model.damping * self.dq)
            self.dq = self.dq + self.timestep * ddq
            self.q = self.q + self.timestep * self.dq


class EulerEngine(Engine):
    name, order = "semi_implicit", 90
    description = "the semi-implicit Euler plant (plant.engine: semi_implicit), the controller sampled"

    def plan(self, problem: Problem) -> Plan | str:
        if problem.external_plant is None or problem.external_plant.engine != self.name:
            return "the plant is not the semi-implicit Euler plant"
        return Plan(self.name, "step_api", rank=0)

    def run(self, problem: Problem, plan: Plan, progress=None) -> LoopOutcome:
        return run_stepped(problem, progress)


register(EulerEngine())


class EulerOptions(Strict):
    substeps: Annotated[Integer, Field(ge=1, le=1000, description="semi_implicit: steps per logged step")] | None = None


def _keywords(request: PlantRequest) -> dict:
    substeps = request.options.substeps or 4
    if request.simulation.mode != "sampled":
        raise PlantOptionError("simulation.mode", "the semi-implicit plant needs mode: sampled")
    return {"plant": EulerSettings(substeps), "saturation": False}


register_plant(PlantEntry("semi_implicit", _keywords, options=EulerOptions, summary="semi-implicit Euler on ABA"))
'''

PLANT_SCENARIO = """
name: euler
robot: {name: two_link_planar}
controller:
  type: slotine_li
  gains: {Lambda: [6.0, 6.0], K_D: [12.0, 4.0]}
  parameterization: {kind: full}
  initial_estimates: {scale: 0.5}
  adaptation: {law: gradient, gamma: 0.5}
trajectory:
  type: sines
  offsets: [-0.6, 0.8]
  sines:
    - [{amplitude: 0.7, omega: 1.1}]
    - [{amplitude: 0.8, omega: 1.7, phase: 1.0}]
simulation: {dt: 1e-3, duration: 1.0, mode: sampled, control_rate: 1000}
plant: {engine: semi_implicit, substeps: SUBSTEPS}
outputs: {plots: [], report: false}
compare: []
"""


@pytest.mark.slow
def test_a_new_plant_with_its_own_field_is_one_module(tmp_path):
    copy = _copy_package(tmp_path)
    (copy / "engines" / "semi_implicit_.py").write_text(textwrap.dedent(EULER_PLANT))
    assert _added_or_changed(copy) == ["engines/semi_implicit_.py"]

    (tmp_path / "euler.yaml").write_text(PLANT_SCENARIO.replace("SUBSTEPS", "8"))
    done = _run(copy, "run", "euler.yaml", "--out", "out", "--quiet", cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["engine"] == {"plant": "semi_implicit", "substeps": 8, "log_step": 0.001, "control": "sampled"}
    # The same run on the built-in Pinocchio plant (RK4) tracks to the same error within the
    # integrators' difference: semi-implicit Euler at dt/8 is first order.
    rk4_scenario = PLANT_SCENARIO.replace("plant: {engine: semi_implicit, substeps: SUBSTEPS}\n", "")
    (tmp_path / "rk4.yaml").write_text(rk4_scenario)
    done = _run(copy, "run", "rk4.yaml", "--out", "rk4", "--quiet", cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    rk4 = json.loads((tmp_path / "rk4" / "summary.json").read_text())

    def rmse(summary):
        return summary["controllers"]["slotine_li"]["rmse"]

    assert rmse(summary) == pytest.approx(rmse(rk4), rel=0.05)

    # Its field is validated and located; the other plants' fields are refused for it.
    (tmp_path / "euler.yaml").write_text(PLANT_SCENARIO.replace("SUBSTEPS", "0"))
    bad = _run(copy, "check", "euler.yaml", cwd=tmp_path)
    assert bad.returncode == 2 and "plant.substeps" in bad.stderr, bad.stderr
    mixed = PLANT_SCENARIO.replace("SUBSTEPS", "8").replace("substeps: 8", "substeps: 8, timestep: 1e-4")
    (tmp_path / "euler.yaml").write_text(mixed)
    bad = _run(copy, "check", "euler.yaml", cwd=tmp_path)
    assert bad.returncode == 2 and "'timestep' applies to engine 'mujoco' only" in bad.stderr, bad.stderr
    listed = _run(copy, "engines", cwd=tmp_path)
    assert "semi_implicit" in listed.stdout


def test_every_built_in_plant_and_engine_is_registered_by_its_module():
    from adaptrack.engines import engine_names
    from adaptrack.engines.plants import plant_entries
    from adaptrack.scenario.schema import PlantSpec

    assert list(plant_entries()) == ["pinocchio", "mujoco"]
    assert engine_names() == ("reference", "native", "mujoco")
    engine = PlantSpec.model_fields["engine"].annotation
    assert set(engine.__args__) == {"pinocchio", "mujoco"}
    assert plant_entries()["mujoco"].build.__module__ == "adaptrack.engines.mujoco_"


VELOCITY_FIGURE = '''
"""The velocity figure: the joint velocities of every controller, one panel per joint."""

from __future__ import annotations

from adaptrack.outputs.figure_spec import FigureSpec, PanelSpec
from adaptrack.outputs.figures.registry import FigureContext, FigureEntry, register_figure


def velocity_figure(context: FigureContext) -> FigureSpec | str:
    if context.main.dq is None:
        return "the run logged no velocities"
    panels = [
        PanelSpec(f"dq {joint} [{context.joint_unit(j, 1)}]", context.controller_traces("dq", j))
        for j, joint in enumerate(context.joints)
    ]
    return FigureSpec("velocity", f"{context.name}: joint velocities", panels, context.events, caption="dq")


register_figure(FigureEntry("velocity", velocity_figure, order=15, description="joint velocities dq"))
'''

FIGURE_SCENARIO = """
name: velocity
robot: {name: two_link_planar}
controller:
  type: slotine_li
  gains: {Lambda: [6.0, 6.0], K_D: [12.0, 4.0]}
  parameterization: {kind: full}
  initial_estimates: {scale: 0.5}
  adaptation: {law: gradient, gamma: 0.5}
trajectory:
  type: sines
  offsets: [-0.6, 0.8]
  sines:
    - [{amplitude: 0.7, omega: 1.1}]
    - [{amplitude: 0.8, omega: 1.7, phase: 1.0}]
simulation: {dt: 1e-3, duration: 0.5}
outputs: {plots: PLOTS, report: false, diagnostics: false}
compare: []
"""


@pytest.mark.slow
def test_a_new_figure_is_one_module(tmp_path):
    copy = _copy_package(tmp_path)
    (copy / "outputs" / "figures" / "velocity.py").write_text(textwrap.dedent(VELOCITY_FIGURE))
    assert _added_or_changed(copy) == ["outputs/figures/velocity.py"]

    # Named in outputs.plots, it is drawn alone.
    (tmp_path / "velocity.yaml").write_text(FIGURE_SCENARIO.replace("PLOTS", "[velocity]"))
    done = _run(copy, "run", "velocity.yaml", "--out", "alone", "--quiet", cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    assert sorted(p.name for p in (tmp_path / "alone").glob("*.png")) == ["velocity.png"]
    # `run --plots` draws it with the others; the figures that do not apply (no diagnostics: no
    # identification figure) stay absent.
    (tmp_path / "velocity.yaml").write_text(FIGURE_SCENARIO.replace("PLOTS", "[]"))
    done = _run(copy, "run", "velocity.yaml", "--out", "every", "--plots", "--quiet", cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    drawn = {p.stem for p in (tmp_path / "every").glob("*.png")}
    assert drawn == {"tracking", "velocity", "error", "lyapunov", "torque", "cartesian", "estimates"}

    # `adaptrack check` accepts its stem and refuses an unknown one, listing the allowed stems.
    (tmp_path / "velocity.yaml").write_text(FIGURE_SCENARIO.replace("PLOTS", "[velocity, tracking]"))
    good = _run(copy, "check", "velocity.yaml", cwd=tmp_path)
    assert good.returncode == 0, good.stderr
    (tmp_path / "velocity.yaml").write_text(FIGURE_SCENARIO.replace("PLOTS", "[velocty]"))
    bad = _run(copy, "check", "velocity.yaml", cwd=tmp_path)
    assert bad.returncode == 2 and "outputs.plots" in bad.stderr, bad.stderr
    assert "'velocity'" in bad.stderr and "'tracking'" in bad.stderr, bad.stderr


def test_every_built_in_figure_is_registered_by_its_module():
    from adaptrack.outputs.figures.registry import figure_entries
    from adaptrack.scenario.schema import OutputsSpec

    entries = figure_entries()
    assert list(entries) == ["tracking", "error", "lyapunov", "torque", "cartesian", "estimates", "identification"]
    for name, entry in entries.items():
        assert entry.build.__module__ == f"adaptrack.outputs.figures.{name}"
        assert entry.description
    assert {name for name, entry in entries.items() if entry.main_only} == {"estimates", "identification"}
    plots = OutputsSpec.model_fields["plots"].annotation
    assert plots.__args__[0].__args__ == tuple(entries)


PD_FEEDFORWARD = """
r\"\"\"PD plus feed-forward: the model's inverse dynamics of the desired motion, PD on the errors.

tau = M(q_d) ddq_d + C(q_d, dq_d) dq_d + g(q_d) - K_p e - K_v de
\"\"\"

from __future__ import annotations

import numpy as np
import pinocchio as pin

from adaptrack.control.base import Controller
from adaptrack.control.pd_gravity import default_pd_gains
from adaptrack.control.registry import ControllerEntry, ControllerRequest, register_controller


class PDFeedforward(Controller):
    def __init__(self, model, gains, pd_gains=None, *, name="pd_feedforward"):
        super().__init__(gains)
        self.name = name
        self._set_models(model)
        self.pd_gains = default_pd_gains(gains) if pd_gains is None else pd_gains
        self._empty = np.zeros(0)

    def evaluate(self, q, dq, q_d, dq_d, ddq_d, state):
        dyn = self.dynamics
        desired = (np.asarray(v, dtype=float) for v in (q_d, dq_d, ddq_d))
        tau = pin.rnea(dyn.model, dyn.data, *desired).copy()
        tau -= self.pd_gains.K_p @ (np.asarray(q) - q_d) + self.pd_gains.K_v @ (np.asarray(dq) - dq_d)
        return tau, self._empty


def _build(request: ControllerRequest) -> PDFeedforward:
    return PDFeedforward(request.model, request.gains, request.pd_gains, name=request.label)


register_controller(
    ControllerEntry(
        "pd_feedforward", _build, builds=PDFeedforward, takes_pd_gains=True, order=50, summary="PD + feed-forward"
    )
)
"""

CONTROLLER_SCENARIO = """
name: feedforward
robot: {name: two_link_planar}
controller:
  type: slotine_li
  gains: {Lambda: [6.0, 6.0], K_D: [12.0, 4.0]}
  parameterization: {kind: full}
  initial_estimates: {scale: 0.5}
  adaptation: {law: gradient, gamma: 0.5}
trajectory:
  type: sines
  offsets: [-0.6, 0.8]
  sines:
    - [{amplitude: 0.7, omega: 1.1}]
    - [{amplitude: 0.8, omega: 1.7, phase: 1.0}]
simulation: {dt: 1e-3, duration: 1.0}
outputs: {plots: [], report: false, diagnostics: false}
compare: []
"""


@pytest.mark.slow
def test_a_new_controller_is_one_module(tmp_path):
    copy = _copy_package(tmp_path)
    (copy / "control" / "pd_feedforward.py").write_text(textwrap.dedent(PD_FEEDFORWARD))
    assert _added_or_changed(copy) == ["control/pd_feedforward.py"]
    (tmp_path / "ff.yaml").write_text(CONTROLLER_SCENARIO)

    # As a baseline (`compare`), next to plain PD with the same gains: its trajectory file, its
    # type in summary.json, and the feed-forward of the (nominal = true) model tracks better.
    both = ("--set", "compare=[pd_feedforward, pd]")
    done = _run(copy, "run", "ff.yaml", "--out", "out", "--quiet", *both, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    out = tmp_path / "out"
    assert (out / "trajectory_pd_feedforward.csv").is_file() and (out / "trajectory_pd.csv").is_file()
    summary = json.loads((out / "summary.json").read_text())
    controllers = summary["controllers"]
    assert controllers["pd_feedforward"]["type"] == "pd_feedforward"
    assert controllers["pd_feedforward"]["gains"] == controllers["pd"]["gains"]
    assert controllers["pd_feedforward"]["rmse"] < 0.5 * controllers["pd"]["rmse"]

    # As the controller under test, with its own K_p, K_v (it declares it takes PD gains).
    given = ("--set", "controller.gains.K_p=100", "--set", "controller.gains.K_v=20")
    args = ("--set", "controller.type=pd_feedforward", *given)
    done = _run(copy, "run", "ff.yaml", "--out", "main", "--quiet", *args, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((tmp_path / "main" / "summary.json").read_text())
    assert summary["controllers"]["pd_feedforward"]["gains"]["source"] == "given"
    assert (tmp_path / "main" / "trajectory.csv").is_file()

    # `adaptrack check` refuses an unknown name, listing the allowed ones (the new one with them).
    for field, where in (("compare=[pd_feedfwd]", "compare.0"), ("controller.type=pd_feedfwd", "controller.type")):
        bad = _run(copy, "check", "ff.yaml", "--set", field, cwd=tmp_path)
        assert bad.returncode == 2 and where in bad.stderr, bad.stderr
        assert "'pd_feedforward'" in bad.stderr and "'fixed_model'" in bad.stderr, bad.stderr
    # Its declarations are honoured: no adaptation, so no `saturation_aware`.
    bad = _run(copy, "check", "ff.yaml", *args, "--set", "controller.saturation_aware=true", cwd=tmp_path)
    assert bad.returncode == 2 and "only applies to type 'slotine_li'" in bad.stderr, bad.stderr


def test_every_built_in_controller_is_registered_by_its_module():
    from adaptrack.control.registry import baseline_names, controller_entries
    from adaptrack.scenario.controller_schema import BaselineSpec, ControllerSpec

    entries = controller_entries()
    assert list(entries) == ["slotine_li", "fixed_model", "computed_torque", "pd_gravity", "pd"]
    modules = {"pd": "pd_gravity"}
    for name, entry in entries.items():
        assert entry.build.__module__ == f"adaptrack.control.{modules.get(name, name)}"
        assert entry.builds is not None and entry.builds.form == name and entry.summary
    assert {name for name, entry in entries.items() if entry.adapts} == {"slotine_li"}
    assert {name for name, entry in entries.items() if entry.takes_pd_gains} == {"computed_torque", "pd_gravity", "pd"}
    assert baseline_names() == ("fixed_model", "computed_torque", "pd_gravity", "pd")
    assert ControllerSpec.model_fields["type"].annotation.__args__ == tuple(entries)
    assert ControllerSpec.model_fields["type"].default == "slotine_li"
    assert BaselineSpec.model_fields["type"].annotation.__args__ == baseline_names()


INITIAL_ERROR_FIELD = (
    '    adaptation_integrator: Literal["euler", "rk4"] = "euler"\n',
    '    initial_error: Annotated[Real, Field(ge=-1, le=1, description="[rad] added to q0 on every joint")] = 0.0\n',
)
INITIAL_ERROR_KEYWORD = ('        engine: str = "auto",\n    ):\n', "        initial_error: float = 0.0,\n")
INITIAL_ERROR_USE = (
    "        self.dq0 = np.zeros(robot.nv) if dq0 is None else np.array(dq0, dtype=float)\n",
    "        self.q0 = self.q0 + float(initial_error)\n",
)


def _insert(path: Path, anchor: str, text: str, *, before: str | None = None) -> None:
    """Insert ``text`` after ``anchor`` (or before the part ``before`` of it) in ``path``, found once."""
    source = path.read_text()
    assert source.count(anchor) == 1, anchor
    at = source.index(anchor) + (anchor.index(before) if before is not None else len(anchor))
    path.write_text(source[:at] + text + source[at:])


@pytest.mark.slow
def test_a_new_simulation_field_is_its_field_and_its_keyword(tmp_path):
    copy = _copy_package(tmp_path)
    _insert(copy / "scenario" / "schema.py", *INITIAL_ERROR_FIELD)
    _insert(copy / "sim" / "simulation.py", *INITIAL_ERROR_KEYWORD, before="    ):")
    _insert(copy / "sim" / "simulation.py", *INITIAL_ERROR_USE)
    assert _added_or_changed(copy) == ["scenario/schema.py", "sim/simulation.py"]

    (tmp_path / "start.yaml").write_text(FIGURE_SCENARIO.replace("PLOTS", "[]"))
    done = _run(
        copy, "run", "start.yaml", "--out", "offset", "--quiet", "--set", "simulation.initial_error=0.05", cwd=tmp_path
    )
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((tmp_path / "offset" / "summary.json").read_text())
    assert summary["simulation"]["initial_error"] == 0.05  # the summary shows it, as every field
    header, first = (tmp_path / "offset" / "trajectory.csv").read_text().splitlines()[:2]
    row = dict(zip(header.split(","), map(float, first.split(","))))
    errors = [value for key, value in row.items() if key.startswith("e_")]
    assert len(errors) == 2 and errors == pytest.approx([0.05, 0.05], abs=1e-12)  # Simulation read it
    done = _run(copy, "run", "start.yaml", "--out", "default", "--quiet", cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    assert json.loads((tmp_path / "default" / "summary.json").read_text())["simulation"]["initial_error"] == 0.0

    # It is validated and located like every field of the section.
    bad = _run(copy, "check", "start.yaml", "--set", "simulation.initial_error=2", cwd=tmp_path)
    assert bad.returncode == 2 and "simulation.initial_error" in bad.stderr, bad.stderr


def test_every_simulation_field_is_read_by_the_scenario_or_simulation():
    import inspect

    from adaptrack.scenario.schema import SimulationSpec
    from adaptrack.sim.simulation import Simulation

    keywords = inspect.signature(Simulation).parameters
    passed = [key for key in SimulationSpec.model_fields if key not in SimulationSpec.SCENARIO_FIELDS]
    assert passed == ["mode", "control_rate", "adaptation_integrator"]
    assert all(keywords[key].kind is inspect.Parameter.KEYWORD_ONLY for key in passed)
    assert set(SimulationSpec.SAMPLED_FIELDS) <= set(SimulationSpec.model_fields)
