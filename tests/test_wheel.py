"""The package as a user installs it: sdist and wheel built, the wheel installed in a fresh venv.

``python -m build`` makes the sdist and then the wheel *from the sdist* (so both must carry
the bundled data); the wheel goes into a new, isolated virtualenv (no ``--system-site-packages``)
with its dependencies, which pip resolves from the package index as for a user's
``pip install adaptrack-*.whl`` (pip's own configuration applies: an index mirror or a local
wheelhouse works the same). The venv's ``pip check`` must pass.
The venv's ``adaptrack`` must be the wheel's (checked through ``adaptrack.__file__``, not
assumed), and from an empty folder it lists the bundled scenarios, runs the lesson by name with
the lesson's published figures, runs ``panda_payload``, and copies a scenario with ``init``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.slow


def _data_files(folder: str) -> set[str]:
    root = REPO / folder
    return {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file() and "__pycache__" not in p.parts}


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> dict:
    """Build sdist + wheel once, install the wheel into a fresh venv."""
    work = tmp_path_factory.mktemp("wheel")
    dist = work / "dist"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    build = subprocess.run(
        [sys.executable, "-m", "build", "--outdir", str(dist), str(REPO)],
        capture_output=True,
        text=True,
        timeout=900,
        env=env,
    )
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    wheels = sorted(dist.glob("adaptrack-*.whl"))
    sdists = sorted(dist.glob("adaptrack-*.tar.gz"))
    assert len(wheels) == 1 and len(sdists) == 1, list(dist.iterdir())
    venv = work / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    python = venv / "bin" / "python"
    install = subprocess.run(
        [str(python), "-m", "pip", "install", "-q", str(wheels[0])],
        capture_output=True,
        text=True,
        timeout=1800,
        env=env,
    )
    assert install.returncode == 0, install.stderr[-3000:]
    check = subprocess.run([str(python), "-m", "pip", "check"], capture_output=True, text=True, timeout=300, env=env)
    assert check.returncode == 0, check.stdout + check.stderr
    return {"wheel": wheels[0], "sdist": sdists[0], "venv": venv, "python": python, "env": env}


def _adaptrack(built: dict, *args: str, cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess:
    """The venv's ``adaptrack`` console script, from ``cwd``, without this tree on PYTHONPATH."""
    return subprocess.run(
        [str(built["venv"] / "bin" / "adaptrack"), *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=timeout,
        env={**built["env"], "MPLBACKEND": "Agg"},
    )


def test_wheel_and_sdist_carry_license_robots_and_scenarios(built):
    with zipfile.ZipFile(built["wheel"]) as wheel:
        names = set(wheel.namelist())
    assert any(n.endswith(".dist-info/LICENSE") or "/licenses/LICENSE" in n for n in names), sorted(names)
    for folder in ("robots", "scenarios"):
        inside = {
            n.removeprefix(f"adaptrack/_bundled/{folder}/")
            for n in names
            if n.startswith(f"adaptrack/_bundled/{folder}/")
        }
        assert inside == _data_files(folder), (folder, inside ^ _data_files(folder))
    with tarfile.open(built["sdist"]) as sdist:
        members = {m.name.split("/", 1)[1] for m in sdist.getmembers() if "/" in m.name}
    assert "LICENSE" in members
    assert {f"robots/{n}" for n in _data_files("robots")} <= members
    assert {f"scenarios/{n}" for n in _data_files("scenarios")} <= members


def test_the_venv_imports_the_wheel_and_its_dependencies_not_the_base_interpreters(built, tmp_path):
    probe = subprocess.run(
        [
            str(built["python"]),
            "-c",
            "import adaptrack, adaptrack.bundled as b, pinocchio, "
            "ruamel.yaml, pyarrow; print(adaptrack.__file__); print(b.bundled_dir('robots')); "
            "print(pinocchio.__file__); print(ruamel.yaml.__file__); print(pyarrow.__file__)",
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=built["env"],
        timeout=120,
    )
    assert probe.returncode == 0, probe.stderr
    module, robots, *dependencies = probe.stdout.split()
    assert Path(module).is_relative_to(built["venv"]), module
    assert Path(robots).is_relative_to(built["venv"]) and Path(robots).parts[-2:] == ("_bundled", "robots")
    for path in dependencies:  # installed into the venv with the wheel, not borrowed from outside it
        assert Path(path).is_relative_to(built["venv"]), path


def test_scenarios_lists_every_bundled_file_from_an_empty_folder(built, tmp_path):
    result = _adaptrack(built, "scenarios", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    listed = {line.split()[0] for line in result.stdout.splitlines()[1:] if line and not line.startswith("(")}
    expected = {Path(n).stem for n in _data_files("scenarios") if n.endswith(".yaml")}
    assert listed == expected
    assert str(built["venv"]) in result.stdout  # it says where they are: inside the installation
    assert list(tmp_path.iterdir()) == []


def test_run_lesson_by_name_from_an_empty_folder(built, tmp_path):
    result = _adaptrack(built, "run", "lesson", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "Tracking RMSE: 0.034508 rad" in result.stdout
    assert "Final estimates [J, b, h]: [0.901339, 0.344138, 3.065208]" in result.stdout
    out = tmp_path / "out" / "lesson"
    for name in ("trajectory.csv", "summary.json", "lesson_results.csv", "tracking.png"):
        assert (out / name).is_file(), name
    summary = json.loads((out / "summary.json").read_text())
    assert Path(summary["robot"]["urdf"]).is_relative_to(built["venv"])


def test_run_panda_payload_from_an_empty_folder(built, tmp_path):
    result = _adaptrack(built, "run", "panda_payload", "--no-plots", "--quiet", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "out" / "panda_payload" / "summary.json").read_text())
    assert summary["complete"] is True
    assert set(summary["controllers"]) == {"slotine_li", "fixed_model"}


def test_init_copies_the_lesson_and_its_urdf_and_the_copy_runs_the_same(built, tmp_path):
    result = _adaptrack(built, "init", "lesson", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*") if p.is_file()) == [
        "my_lesson.yaml",
        "robots/lesson_link.urdf",
    ]
    assert (tmp_path / "robots" / "lesson_link.urdf").read_bytes() == (
        REPO / "robots" / "lesson_link.urdf"
    ).read_bytes()
    run = _adaptrack(built, "run", "my_lesson.yaml", "--no-plots", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert "Tracking RMSE: 0.034508 rad" in run.stdout
    summary = json.loads((tmp_path / "out" / "my_lesson" / "summary.json").read_text())  # not out/lesson/
    assert Path(summary["robot"]["urdf"]) == (tmp_path / "robots" / "lesson_link.urdf").resolve()
    again = _adaptrack(built, "init", "lesson", cwd=tmp_path)
    assert again.returncode == 2 and again.stderr.count("\n") == 1 and "exists already" in again.stderr


def _readme_wheel_commands() -> list[str]:
    """The README's "Without the repository" console block, one command per line."""
    readme = (REPO / "README.md").read_text()
    block = readme.split("Without the repository", 1)[1].split("```console\n", 1)[1].split("```", 1)[0]
    return [line[2:].split("#", 1)[0].strip() for line in block.splitlines() if line.startswith("$ ")]


def test_the_readmes_wheel_commands_run_in_the_venv(built, tmp_path):
    commands = _readme_wheel_commands()
    install, *rest = commands
    assert install == f"python3 -m pip install dist/{built['wheel'].name}"  # the wheel `python3 -m build` makes
    assert rest and all(c.startswith("adaptrack ") for c in rest), rest
    for command in rest:
        done = _adaptrack(built, *command.split()[1:], cwd=tmp_path)
        assert done.returncode == 0, (command, done.stderr)
    assert (tmp_path / "out" / "lesson" / "summary.json").is_file() and (tmp_path / "my_lesson.yaml").is_file()
