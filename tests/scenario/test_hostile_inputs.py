"""Hostile and mistaken inputs: every one is exit 2, one stderr line, no traceback, no file.

Each case builds its inputs in a fresh folder, runs the real command line there (``main()`` in
this process, so a guard that does not hold shows as memory or time, not as a skipped
subprocess), and checks the four promises: exit code 2; exactly one line on stderr, starting
``adaptrack: error:`` and naming what was wrong; no traceback; the folder's contents unchanged
(no output folder, no staging folder, nothing else).

Categories: resource bombs in YAML (aliases, nesting, size, devices), ``--set`` values, numeric
ranges and the sample cap, strings where booleans or numbers belong, names with path
separators, URDF content, world-fixed payload frames, the output folder and the run's other
options, and sweep files.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from adaptrack.cli.main import main

ROOT = Path(__file__).resolve().parents[2]
TWO_LINK_URDF = ROOT / "robots" / "two_link_planar.urdf"

#: A short, valid scenario on a URDF copied next to it; the cases break one thing each.
BASE = """\
name: hostile
robot:
  urdf: arm.urdf
controller:
  type: slotine_li
  gains:
    Lambda: [6.0, 6.0]
    K_D: [12.0, 4.0]
  parameterization:
    kind: full
trajectory:
  type: sines
  sines:
    - [{amplitude: 0.5, omega: 1.0}]
    - [{amplitude: 0.4, omega: 1.5}]
simulation:
  dt: 1e-3
  duration: 0.05
"""

SWEEP = """\
name: hostile_sweep
base: scenario.yaml
grid:
  simulation.duration: [0.02, 0.03]
"""


def _bomb(levels: int = 9, width: int = 9) -> str:
    """A "billion laughs" document: ``width ** levels`` values once aliases are expanded."""
    lines = ["a0: &a0 [" + ", ".join(["x"] * width) + "]"]
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * width) + "]")
    return "\n".join(lines)


@dataclass
class Case:
    """One hostile input: how to build it, the command, and words the error line must hold."""

    id: str
    args: list[str]
    expect: list[str]
    scenario: str | None = BASE
    urdf: str | None = None
    sweep: str | None = None
    setup: object = None  # callable(folder) for files that YAML text cannot describe
    extra: dict = field(default_factory=dict)


def _sub(old: str, new: str) -> str:
    assert old in BASE, old
    return BASE.replace(old, new)


def _urdf(old: str, new: str) -> str:
    text = TWO_LINK_URDF.read_text()
    assert old in text, old
    return text.replace(old, new, 1)


RUN = ["run", "scenario.yaml", "--no-plots", "--quiet"]
CHECK = ["check", "scenario.yaml"]

CASES = [
    # --- YAML resource bombs and unreadable files --------------------------------------------
    Case(
        "alias-bomb-description", RUN, ["aliases are expanded", "limit"], scenario=BASE + "description: x\n" + _bomb()
    ),
    Case("alias-bomb-check", CHECK, ["aliases are expanded"], scenario=BASE + _bomb(8, 12)),
    Case(
        "alias-bomb-in-list",
        RUN,
        ["aliases are expanded"],
        scenario=_bomb() + "\n" + BASE.replace("Lambda: [6.0, 6.0]", "Lambda: *a8"),
    ),
    Case("recursive-alias", RUN, ["refers to its own anchor"], scenario=BASE + "extra: &r [1, *r]\n"),
    Case("nesting-5000-brackets", RUN, ["nesting deeper than"], scenario=BASE + "x: " + "[" * 5000 + "]" * 5000 + "\n"),
    Case(
        "nesting-block-mappings",
        CHECK,
        ["nesting deeper than"],
        scenario=BASE + "".join(f"{'  ' * i}k{i}:\n" for i in range(60)) + "  " * 60 + "v: 1\n",
    ),
    Case("file-over-1-mib", RUN, ["bytes", "limit"], scenario=BASE + "#" + "x" * (1 << 20) + "\n"),
    Case(
        "symlink-to-dev-zero",
        RUN,
        ["not a regular file"],
        scenario=None,
        setup=lambda d: os.symlink("/dev/zero", d / "scenario.yaml"),
    ),
    Case("scenario-is-a-folder", RUN, ["is a folder"], scenario=None, setup=lambda d: (d / "scenario.yaml").mkdir()),
    Case(
        "scenario-is-a-fifo",
        CHECK,
        ["not a regular file"],
        scenario=None,
        setup=lambda d: os.mkfifo(d / "scenario.yaml"),
    ),
    Case("scenario-missing", RUN, ["cannot read scenario file"], scenario=None),
    Case(
        "not-utf8",
        RUN,
        ["not valid YAML"],
        scenario=None,
        setup=lambda d: (d / "scenario.yaml").write_bytes(BASE.encode() + b"description: \xff\xfe\n"),
    ),
    Case("empty-file", RUN, ["must be a YAML mapping"], scenario=""),
    Case("top-level-list", CHECK, ["must be a YAML mapping"], scenario="- robot\n- controller\n"),
    Case("two-documents", RUN, ["not valid YAML"], scenario=BASE + "---\nname: again\n"),
    Case("duplicate-key", RUN, ["not valid YAML"], scenario=BASE + "name: twice\n"),
    Case("tab-indentation", RUN, ["not valid YAML"], scenario=BASE.replace("  dt: 1e-3", "\tdt: 1e-3")),
    # --- --set values -------------------------------------------------------------------------
    Case("set-recursive-alias", RUN + ["--set", "simulation.dt=&a [*a]"], ["--set simulation.dt", "own anchor"]),
    Case(
        "set-alias-bomb",
        RUN + ["--set", "description=" + _bomb().replace("\n", ", ").join("{}")],
        ["--set description", "aliases are expanded"],
    ),
    Case(
        "set-deep-nesting",
        RUN + ["--set", "description=" + "[" * 200 + "]" * 200],
        ["--set description", "nesting deeper"],
    ),
    Case("set-without-equals", RUN + ["--set", "simulation.dt"], ["expected key=value"]),
    Case("set-empty-key", RUN + ["--set", "=5"], ["empty key"]),
    Case("set-bad-yaml", RUN + ["--set", "simulation.dt=[1e-3"], ["not valid YAML"]),
    Case("set-index-beyond", RUN + ["--set", "trajectory.sines.7.0.amplitude=1"], ["not a valid list index"]),
    # --- numbers and the sample cap -------------------------------------------------------------
    Case("dt-denormal", RUN, ["simulation", "finite number of steps"], scenario=_sub("dt: 1e-3", "dt: 5e-324")),
    Case(
        "samples-over-cap",
        RUN,
        ["simulation.duration", "GiB", "max_samples"],
        scenario=_sub("dt: 1e-3\n  duration: 0.05", "dt: 1e-7\n  duration: 3600"),
    ),
    Case(
        "samples-over-cap-check",
        CHECK,
        ["simulation.duration", "GiB"],
        scenario=_sub("dt: 1e-3\n  duration: 0.05", "dt: 1e-6\n  duration: 3600"),
    ),
    Case(
        "samples-over-explicit-cap",
        RUN,
        ["simulation.max_samples", "over the cap of 10"],
        scenario=_sub("duration: 0.05", "duration: 0.05\n  max_samples: 10"),
    ),
    Case(
        "max-samples-zero",
        RUN,
        ["simulation.max_samples"],
        scenario=_sub("duration: 0.05", "duration: 0.05\n  max_samples: 0"),
    ),
    Case(
        "duration-below-dt",
        RUN,
        ["simulation", "at least one step"],
        scenario=_sub("duration: 0.05", "duration: 0.0005"),
    ),
    Case("seed-negative", RUN, ["seed", "greater than or equal to 0"], scenario=BASE + "seed: -5\n"),
    Case("seed-huge", CHECK, ["seed", "less than or equal"], scenario=BASE + "seed: 18446744073709551616\n"),
    Case("seed-float", RUN, ["seed", "integer"], scenario=BASE + "seed: 1.5\n"),
    Case("seed-string", RUN, ["seed", "integer"], scenario=BASE + "seed: '7'\n"),
    Case("dt-infinite", RUN, ["simulation.dt", "finite"], scenario=_sub("dt: 1e-3", "dt: .inf")),
    Case("duration-nan", RUN, ["simulation.duration", "finite"], scenario=_sub("duration: 0.05", "duration: .nan")),
    Case("dt-quoted-number", RUN, ["simulation.dt", "got a string"], scenario=_sub("dt: 1e-3", "dt: '1e-3'")),
    Case("gain-string", RUN, ["controller.gains.K_D", "got a string"], scenario=_sub("K_D: [12.0, 4.0]", "K_D: '12'")),
    Case("torque-noise-above-one", RUN, ["plant.torque_noise"], scenario=BASE + "plant: {torque_noise: 2}\n"),
    Case(
        "harmonics-float",
        CHECK,
        ["harmonics", "integer"],
        scenario=_sub(
            """  type: sines
  sines:
    - [{amplitude: 0.5, omega: 1.0}]
    - [{amplitude: 0.4, omega: 1.5}]""",
            """  type: fourier
  base_frequency: 0.2
  optimize: {harmonics: 2.5}""",
        ),
    ),
    # --- strings as booleans, names, options that do not apply ----------------------------------
    Case("bool-yes", RUN, ["outputs.lesson_csv", "boolean"], scenario=BASE + "outputs: {lesson_csv: 'yes'}\n"),
    Case("bool-one", RUN, ["outputs.diagnostics", "boolean"], scenario=BASE + "outputs: {diagnostics: 1}\n"),
    Case("bool-string-true", RUN, ["plant.saturation", "boolean"], scenario=BASE + "plant: {saturation: 'true'}\n"),
    Case(
        "bool-on-yaml12",
        RUN,
        ["controller.parameterization.friction", "boolean"],
        scenario=_sub("kind: full", "kind: full\n    friction: on"),
    ),
    Case("name-parent-escape", RUN, ["name", "path separators"], scenario=_sub("name: hostile", "name: ../../x")),
    Case("name-with-slash", RUN, ["name", "path separators"], scenario=_sub("name: hostile", "name: a/b")),
    Case("name-dotdot", CHECK, ["name", "path separators"], scenario=_sub("name: hostile", "name: '..'")),
    Case("name-empty", RUN, ["name", "not empty"], scenario=_sub("name: hostile", "name: ''")),
    Case(
        "end-effector-empty",
        RUN,
        ["robot.end_effector", "at least 1 character"],
        scenario=_sub("urdf: arm.urdf", "urdf: arm.urdf\n  end_effector: ''"),
    ),
    Case(
        "outputs-folder-empty",
        RUN,
        ["outputs.folder", "at least 1 character"],
        scenario=BASE + "outputs: {folder: ''}\n",
    ),
    Case(
        "saturation-aware-on-pd-gravity",
        RUN,
        ["saturation_aware", "only applies to type 'slotine_li'"],
        scenario=_sub("type: slotine_li", "type: pd_gravity\n  saturation_aware: true"),
    ),
    # --- URDF content and payload frames ---------------------------------------------------------
    Case(
        "urdf-inertia-with-unit",
        RUN,
        ["robot.urdf", "ixx", "0.01kg", "finite number"],
        urdf=_urdf('ixx="0.00256"', 'ixx="0.01kg"'),
    ),
    Case(
        "urdf-mass-word",
        RUN,
        ["robot.urdf", "mass", "heavy"],
        urdf=_urdf('<mass value="3.2"/>', '<mass value="heavy"/>'),
    ),
    Case(
        "urdf-mass-nan",
        CHECK,
        ["robot.urdf", "finite number"],
        urdf=_urdf('<mass value="3.2"/>', '<mass value="nan"/>'),
    ),
    Case(
        "urdf-mimic-joint",
        RUN,
        ["robot.urdf", "mimic"],
        urdf=_urdf(
            '<dynamics damping="0.08" friction="0.0"/>',
            '<dynamics damping="0.08" friction="0.0"/>\n    <mimic joint="shoulder" multiplier="1"/>',
        ),
    ),
    Case("urdf-not-xml", RUN, ["robot.urdf", "not valid XML"], urdf="<robot name='x'><link name='a'>"),
    Case(
        "urdf-negative-mass",
        RUN,
        ["robot.urdf", "non-physical"],
        urdf=_urdf('<mass value="3.2"/>', '<mass value="-3.2"/>'),
    ),
    Case("urdf-missing", RUN, ["robot.urdf", "not found"], urdf=None, setup=lambda d: (d / "arm.urdf").unlink()),
    Case(
        "payload-on-universe",
        RUN,
        ["payloads.0.frame", "fixed to the world"],
        scenario=BASE + "payloads:\n  - {frame: universe, mass: 1.0, shape: {sphere: 0.05}}\n",
    ),
    Case(
        "payload-on-base-link",
        CHECK,
        ["payloads.0.frame", "fixed to the world", "forearm"],
        scenario=BASE + "payloads:\n  - {frame: base, mass: 1.0, shape: {sphere: 0.05}}\n",
    ),
    Case(
        "payload-frame-empty",
        RUN,
        ["payloads.0.frame", "at least 1 character"],
        scenario=BASE + "payloads:\n  - {frame: '', mass: 1.0, shape: {sphere: 0.05}}\n",
    ),
    Case(
        "payload-mass-word",
        RUN,
        ["payloads.0.mass", "got a string"],
        scenario=BASE + "payloads:\n  - {frame: forearm, mass: heavy, shape: {sphere: 0.05}}\n",
    ),
    # --- the output folder and the run's options ------------------------------------------------
    Case("out-is-a-file", RUN + ["--out", "taken"], ["is a file"], setup=lambda d: (d / "taken").write_text("x")),
    Case(
        "outputs-folder-is-a-file",
        RUN,
        ["is a file"],
        scenario=BASE + "outputs: {folder: taken}\n",
        setup=lambda d: (d / "taken").write_text("x"),
    ),
    Case(
        "out-under-a-file",
        RUN + ["--out", "taken/run"],
        ["taken", "is a file"],
        setup=lambda d: (d / "taken").write_text("x"),
    ),
    Case("out-empty", RUN + ["--out", ""], ["--out", "must not be empty"]),
    Case("out-not-a-run-folder", RUN + ["--out", "."], ["not an earlier run", "scenario.yaml"]),
    Case(
        "check-out-is-a-file", CHECK + ["--out", "taken"], ["is a file"], setup=lambda d: (d / "taken").write_text("x")
    ),
    Case("html-is-a-folder", RUN + ["--html", "page"], ["--html", "is a folder"], setup=lambda d: (d / "page").mkdir()),
    Case("html-folder-missing", RUN + ["--html", "nowhere/page.html"], ["--html", "does not exist"]),
    Case(
        "html-missing-mesh",
        RUN + ["--html", "page.html"],
        ["missing_upper_arm.stl", "could not be found"],
        urdf=_urdf(
            '<geometry><cylinder radius="0.04" length="0.45"/></geometry>',
            '<geometry><mesh filename="missing_upper_arm.stl"/></geometry>',
        ),
    ),
    Case(
        "check-html-missing-mesh",
        CHECK + ["--html", "page.html"],
        ["missing_upper_arm.stl"],
        urdf=_urdf(
            '<geometry><cylinder radius="0.04" length="0.45"/></geometry>',
            '<geometry><mesh filename="missing_upper_arm.stl"/></geometry>',
        ),
    ),
    Case("speed-nan", RUN + ["--speed", "nan"], ["--speed", "finite number > 0"]),
    Case("speed-negative", RUN + ["--speed", "-1"], ["--speed", "finite number > 0"]),
    Case("speed-inf", CHECK + ["--speed", "inf"], ["--speed", "finite number > 0"]),
    Case("viz-timeout-nan", RUN + ["--viz-timeout", "nan"], ["--viz-timeout", "finite number > 0"]),
    Case("viz-host-bad", RUN + ["--viz", "--no-browser", "--viz-host", "bad..host"], ["--viz-host", "bad..host"]),
    Case("viz-host-bad-check", CHECK + ["--viz", "--viz-host", "notaurl:::"], ["--viz-host"]),
    # --- sweep files ---------------------------------------------------------------------------
    Case(
        "sweep-linspace-inf",
        ["sweep", "sweep.yaml", "--quiet"],
        ["grid.simulation.duration", "finite"],
        sweep=SWEEP.replace("[0.02, 0.03]", "{linspace: [0.02, .inf, 3]}"),
    ),
    Case(
        "sweep-linspace-1e8",
        ["sweep", "sweep.yaml", "--quiet"],
        ["runs", "limit"],
        sweep=SWEEP.replace("[0.02, 0.03]", "{linspace: [0.02, 0.03, 100000000]}"),
    ),
    Case(
        "sweep-grid-1e12",
        ["sweep", "sweep.yaml", "--quiet"],
        ["runs", "limit"],
        sweep=SWEEP.replace(
            "simulation.duration: [0.02, 0.03]",
            "\n".join(f"  k{i}: {{linspace: [0, 1, 1000]}}" for i in range(4)).lstrip(),
        ),
    ),
    Case("sweep-alias-bomb", ["sweep", "sweep.yaml", "--quiet"], ["aliases are expanded"], sweep=SWEEP + _bomb()),
    Case(
        "sweep-symlink-dev-zero",
        ["sweep", "sweep.yaml", "--quiet"],
        ["not a regular file"],
        setup=lambda d: os.symlink("/dev/zero", d / "sweep.yaml"),
    ),
    Case(
        "sweep-scheduler-not-an-address",
        ["sweep", "sweep.yaml", "--quiet", "--scheduler", "notaurl:::"],
        ["--scheduler", "notaurl:::"],
        sweep=SWEEP,
    ),
    Case("sweep-workers-zero", ["sweep", "sweep.yaml", "--quiet", "--workers", "0"], ["--workers"], sweep=SWEEP),
    Case(
        "sweep-bad-base-variant",
        ["sweep", "sweep.yaml", "--quiet"],
        ["seed"],
        sweep=SWEEP.replace("simulation.duration: [0.02, 0.03]", "seed: [-1, 2]"),
    ),
]


def _build(case: Case, folder: Path) -> None:
    if case.scenario is not None:
        (folder / "scenario.yaml").write_text(case.scenario)
    (folder / "arm.urdf").write_text(case.urdf if case.urdf is not None else TWO_LINK_URDF.read_text())
    if case.sweep is not None:
        (folder / "sweep.yaml").write_text(case.sweep)
    if case.setup is not None:
        case.setup(folder)


def _snapshot(folder: Path) -> dict[str, tuple]:
    out = {}
    for path in sorted(folder.rglob("*")):
        info = path.lstat()
        out[str(path.relative_to(folder))] = (
            info.st_mode,
            info.st_size if path.is_file() and not path.is_symlink() else 0,
        )
    return out


def run_cli(args: list[str], capsys) -> tuple[int, str, str]:
    """``adaptrack ARGS`` in this process: exit code, stdout, stderr (argparse exits included)."""
    try:
        code = main(args)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 2
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_hostile_input_is_one_line_exit_2_and_writes_nothing(case: Case, tmp_path: Path, monkeypatch, capsys):
    folder = tmp_path / "work"
    folder.mkdir()
    _build(case, folder)
    monkeypatch.chdir(folder)
    before = _snapshot(folder)
    parent_before = sorted(p.name for p in tmp_path.iterdir())
    code, out, err = run_cli(case.args, capsys)
    lines = err.strip().splitlines()
    assert "Traceback" not in err and "Traceback" not in out, err
    assert code == 2, f"exit {code}; stderr: {err}"
    assert len(lines) == 1, f"expected one stderr line, got {len(lines)}:\n{err}"
    assert lines[0].startswith("adaptrack: error: "), lines[0]
    for word in case.expect:
        assert word in lines[0], f"{word!r} not in: {lines[0]}"
    assert _snapshot(folder) == before, "files were created or changed"
    assert sorted(p.name for p in tmp_path.iterdir()) == parent_before


def test_there_are_at_least_sixty_cases():
    assert len(CASES) >= 60
    assert len({c.id for c in CASES}) == len(CASES)


def test_a_valid_base_runs(tmp_path: Path, monkeypatch, capsys):
    """The base the cases break is itself valid: each failure is the case's own."""
    folder = tmp_path / "work"
    folder.mkdir()
    _build(Case("base", RUN, []), folder)
    (folder / "sweep.yaml").write_text(SWEEP)
    monkeypatch.chdir(folder)
    code, _, err = run_cli(["run", "scenario.yaml", "--no-plots", "--quiet", "--out", "out"], capsys)
    assert code == 0, err
    assert (folder / "out" / "summary.json").is_file()
    code, _, err = run_cli(["check", "scenario.yaml"], capsys)
    assert code == 0, err
