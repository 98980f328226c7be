"""Every command of the README runs, as written, and says what the README says it says.

The README's commands are collected from its code blocks and inline code (``adaptrack ...``,
``python3 ...``); each one is either run here, run by the test or CI step named in
:data:`RUN_ELSEWHERE` (which the test checks runs it), or a synopsis with placeholders
(``SCENARIO``, ``NAME``, ...) whose subcommand must exist. A command in the README that none of
these covers fails the test, so a new command cannot go untested.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
CI = (ROOT / ".ci" / "run").read_text()
LINES = 250


def _section(title: str) -> str:
    return README.split(f"## {title}\n", 1)[1].split("\n## ", 1)[0]


def _blocks(kind: str, text: str = README) -> list[str]:
    return re.findall(rf"```{kind}\n(.*?)```", text, re.S)


def _commands() -> list[str]:
    """Every command the README shows: lines of bash/console blocks, and inline ``adaptrack ...`` code."""
    found = []
    for block in _blocks("bash"):
        for line in block.strip().splitlines():
            found.extend(part.strip() for part in line.split("&&"))
    for block in _blocks("console"):
        found.extend(line[2:].split("#", 1)[0].strip() for line in block.splitlines() if line.startswith("$ "))
    for code in re.findall(r"`((?:adaptrack|python3) [^`]+)`", README):
        found.extend(part.strip() for part in code.split(" / "))
    return list(dict.fromkeys(c for c in found if c))


def _is_synopsis(command: str) -> bool:
    return bool(re.search(r"\b[A-Z][A-Z_.]+\b|\.\.\.|\[", command.split(" ", 2)[-1] if " " in command else ""))


#: Commands run by another test or by CI: the file, and the text in it that runs the command.
QUICK_START = "the quick start's block, which .ci/run extracts from this README and runs"
RUN_ELSEWHERE = {
    "python3 -m venv .venv": (".ci/run", QUICK_START),
    ". .venv/bin/activate": (".ci/run", QUICK_START),
    "python3 -m pip install -e .": (".ci/run", QUICK_START),
    'python3 -m pip install -e ".[test,sweep]"': (".ci/run", QUICK_START),
    "python3 -m pytest -q": (".ci/run", QUICK_START),
    "python3 -m pytest -q -m slow": (".ci/run", "python3 -m pytest -q -m slow"),
    "python3 -m build": ("tests/test_wheel.py", '[sys.executable, "-m", "build"'),
    "python3 -m pip install dist/adaptrack-0.1.0-py3-none-any.whl": ("tests/test_wheel.py", "_readme_wheel_commands()"),
    "adaptrack native --build": ("tests/engines/test_native.py", '_adaptrack("native", "--build")'),
}
#: Commands run here that take whole Panda runs: the slow test runs them.
SLOW = ("adaptrack run scenarios/panda_payload.yaml", "adaptrack run panda_payload --set payloads.0.mass=3.5")


def _adaptrack(command: str, cwd: Path, timeout: float = 900) -> subprocess.CompletedProcess:
    args = shlex.split(command)
    assert args[0] == "adaptrack", command
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "MPLBACKEND": "Agg"}
    return subprocess.run(
        [sys.executable, "-m", "adaptrack", *args[1:]],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=timeout,
    )


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    """A user's folder: the README's scenario ``my_arm.yaml``, and the repository's ``scenarios/``."""
    (tmp_path / "scenarios").symlink_to(ROOT / "scenarios")
    (tmp_path / "my_arm.yaml").write_text(_blocks("yaml", _section("Your first scenario"))[0])
    return tmp_path


def _here(command: str) -> bool:
    return command.startswith("adaptrack ") and not _is_synopsis(command) and command not in RUN_ELSEWHERE


def test_readme_is_at_most_250_lines_and_links_exist():
    assert len(README.splitlines()) <= LINES
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", README):
        if target.startswith("http"):
            continue
        if target in ("docs/identification.md", "docs/deploy.md"):  # written by other work of this release
            continue
        assert (ROOT / target).exists(), target


def test_every_command_is_run_by_a_test_or_ci():
    commands = _commands()
    assert len(commands) >= 15, commands
    quick_start = _blocks("bash", _section("Quick start"))[0]
    help_text = subprocess.run(
        [sys.executable, "-m", "adaptrack", "--help"],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT / "src")},
    ).stdout
    for command in commands:
        if command in RUN_ELSEWHERE:
            file, evidence = RUN_ELSEWHERE[command]
            if evidence == QUICK_START:
                assert command in quick_start, command
            else:
                assert evidence in (ROOT / file).read_text(), (command, file)
            continue
        assert command.startswith("adaptrack "), f"README command not run by any test: {command!r}"
        assert command.split()[1] in help_text, command
    # .ci/run runs the quick start's block itself, taken from this README, and then the slow tests.
    assert '"## Quick start"' in CI and "```bash" in CI and 'set -x; . "$1"' in CI and '"$WORK/quickstart.sh"' in CI
    assert "python3 -m pytest -q -m slow" in CI


def test_quick_start_is_a_venv_then_two_commands_on_existing_files():
    lines = _blocks("bash", _section("Quick start"))[0].strip().splitlines()
    assert lines[0] == "python3 -m venv .venv && . .venv/bin/activate"
    assert len(lines) == 3
    scenario = re.search(r"adaptrack run (\S+)", lines[1]).group(1)
    assert (ROOT / scenario).is_file()
    assert lines[2].endswith("&& python3 -m pytest -q")
    pyproject = (ROOT / "pyproject.toml").read_text()
    assert "addopts = \"-ra -m 'not slow'\"" in pyproject  # the README's test command is the default run
    for extra in ("test", "sweep", "mujoco"):  # the extras the README describes are the package's
        assert re.search(rf"^{extra} = \[", pyproject, re.M), extra
        assert f"`{extra}`" in _section("Quick start")


def test_sample_output_is_the_lesson_run_today(folder):
    block = _blocks("console", _section("What a run looks like"))[0].strip().splitlines()
    assert block[0] == "$ adaptrack run lesson"
    done = _adaptrack("adaptrack run lesson --no-report", folder)
    assert done.returncode == 0, done.stderr
    shown, printed = block[1:], done.stdout.strip().splitlines()
    timing = re.compile(r"simulated in [\d.]+ s")
    assert timing.sub("", shown[0]) == timing.sub("", printed[0])
    assert shown[1:-1] == printed[1:-1]  # every line of the table and the estimates, as printed today
    assert printed[-1].startswith("wrote ") and printed[-1].endswith(str(folder / "out" / "lesson"))
    assert re.sub(r"\d+ files", "", shown[-1]).removesuffix("out/lesson") == re.sub(
        r"\d+ files", "", printed[-1]
    ).removesuffix(str(folder / "out" / "lesson"))


def test_first_scenario_walkthrough(folder):
    commands = _blocks("bash", _section("Your first scenario"))[0].strip().splitlines()
    assert commands == [
        "adaptrack check my_arm.yaml",
        "adaptrack show my_arm.yaml",
        "adaptrack run my_arm.yaml --no-report",
    ]
    check, show, run = (_adaptrack(c, folder) for c in commands)
    assert check.returncode == 0 and check.stdout.strip() == (
        f"{folder / 'my_arm.yaml'}: ok (two_link_planar, 2 DOF; controllers: slotine_li, fixed_model)"
    )
    said = " ".join(_section("Your first scenario").split())
    assert "`my_arm.yaml: ok (two_link_planar, 2 DOF; controllers: slotine_li, fixed_model)`" in said
    assert show.returncode == 0 and "null" not in show.stdout and "body: forearm" in show.stdout
    assert run.returncode == 0, run.stderr
    summary = json.loads((folder / "out" / "my_arm" / "summary.json").read_text())
    adaptive, fixed = (summary["controllers"][n] for n in ("slotine_li", "fixed_model"))
    assert adaptive["rmse"] < 0.012 and fixed["rmse"] > 0.3  # "~0.009 rad", "~0.38 rad"
    mass = summary["parameters"]["forearm.m"]
    assert abs(mass["final"] - 2.6) < 0.05 and abs(mass["true"] - 2.6) < 1e-12  # "2.61 kg against 2.6 kg"
    assert not (folder / "out" / "my_arm" / "report.html").exists()


def test_every_other_adaptrack_command_runs(folder):
    ran = []
    for command in _commands():
        if not _here(command) or command in SLOW or "my_arm.yaml" in command or command == "adaptrack run lesson":
            continue
        done = _adaptrack(command, folder)
        assert done.returncode == 0, (command, done.stderr)
        ran.append(command)
    assert {"adaptrack scenarios", "adaptrack init lesson", "adaptrack robots", "adaptrack engines"} <= set(ran), ran
    assert (folder / "my_lesson.yaml").is_file() and (folder / "robots" / "lesson_link.urdf").is_file()


@pytest.mark.slow
def test_the_panda_commands_run(folder):
    for command in SLOW:
        assert command in _commands(), command
        done = _adaptrack(command, folder)
        assert done.returncode == 0, (command, done.stderr)
        summary = json.loads((folder / "out" / "panda_payload" / "summary.json").read_text())
        assert summary["complete"] is True and set(summary["controllers"]) == {"slotine_li", "fixed_model"}


def test_python_example_runs_and_adapts_the_payload_mass():
    blocks = _blocks("python")
    assert blocks, "README has no Python example"
    namespace: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)
    result = namespace["result"]
    assert result.completed
    # Panda hand link: 1.49552 kg nominal + 2 kg box.
    assert abs(result.final_estimates()["panda_link7.m"] - 3.49552) < 0.1
    assert result.metrics().rmse_last < 0.01


def test_robots_and_notebooks_sections_are_complete():
    robots = _section("Robots")
    for urdf in (ROOT / "robots").glob("*.urdf"):
        assert f"`{urdf.stem}`" in robots, urdf.stem
    notebooks = _section("Notebooks")
    for notebook in (ROOT / "notebooks").glob("*.ipynb"):
        assert f"notebooks/{notebook.name}" in notebooks, notebook.name


def test_bundled_descriptions_name_the_baselines_they_run():
    """A description that names a baseline ("vs the fixed model") names one its file compares."""
    sys.path.insert(0, str(ROOT / "src"))
    from adaptrack.bundled import bundled_scenarios
    from adaptrack.scenario.files import load_scenario

    spoken = {"computed torque": "computed_torque", "fixed model": "fixed_model", "PD + gravity": "pd_gravity"}
    for entry in bundled_scenarios():
        path = entry.path
        if entry.kind == "sweep":
            base = re.search(r"^base: (\S+)", path.read_text(), re.M).group(1)
            path = (path.parent / base).resolve()
        compared = {c if isinstance(c, str) else c.type for c in load_scenario(path).scenario.compare}
        for words, kind in spoken.items():
            if words in entry.description:
                assert kind in compared, (entry.name, entry.description, compared)


def test_benchmark_table_is_the_committed_results():
    """benchmarks/README.md's speed table is generated from benchmarks/results.json, not typed in."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import bench
    finally:
        sys.path.pop(0)
    new = json.loads((ROOT / "benchmarks" / "results.json").read_text())
    text = (ROOT / "benchmarks" / "README.md").read_text()
    table = bench.markdown(new)
    assert table and table in text
    # ... and so is the table of what each figure became (the earlier results file beside it)
    before = bench.compare_markdown(json.loads((ROOT / "benchmarks" / "results_2026-12-21.json").read_text()), new)
    assert before.count("\n") > 10 and before in text


def test_first_hour_tables_are_the_committed_results():
    """benchmarks/README.md's first-hour tables come from quickstart_vs_peer.json and first_run.json."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import first_run
        import quickstart_vs_peer
    finally:
        sys.path.pop(0)
    text = (ROOT / "benchmarks" / "README.md").read_text()
    versus = json.loads((ROOT / "benchmarks" / "quickstart_vs_peer.json").read_text())
    first = json.loads((ROOT / "benchmarks" / "first_run.json").read_text())
    assert quickstart_vs_peer.markdown(versus) in text
    assert first_run.markdown(first) in text
    assert set(versus["processes"]) == {
        "peer",
        "peer --plot",
        "quickstart",
        "quickstart --no-plots",
        "quickstart --plots",
    }
    assert {"report.html", "loop (controller under test)", "tables, diagnostics, summary"} <= set(versus["parts"])
