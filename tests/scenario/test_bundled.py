"""Bundled scenarios by name: ``adaptrack scenarios``, ``run NAME``, ``init NAME [DIR]`` (source tree).

The installed-wheel side of the same commands is in ``test_wheel.py``.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from adaptrack.bundled import bundled_dir, bundled_scenarios, init_scenario, resolve_scenario
from adaptrack.cli.main import main
from adaptrack.errors import ScenarioError
from adaptrack.scenario.files import load_scenario

REPO = Path(__file__).resolve().parents[2]


def run(argv, capsys):
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_the_source_tree_serves_its_own_folders():
    assert bundled_dir("robots") == REPO / "robots"
    assert bundled_dir("scenarios") == REPO / "scenarios"


def test_every_bundled_file_is_listed_once_with_its_robot():
    entries = bundled_scenarios()
    files = sorted(p for p in (REPO / "scenarios").rglob("*.yaml"))
    assert sorted(e.path for e in entries) == files
    assert len({e.name for e in entries}) == len(entries)  # names are unambiguous
    for entry in entries:
        if entry.kind == "scenario":
            robot = load_scenario(entry.path).scenario.robot
            assert entry.robot == (robot.name or robot.urdf)


def test_scenarios_command_prints_a_row_per_file(capsys):
    code, out, err = run(["scenarios"], capsys)
    assert code == 0 and err == ""
    rows = [line.split() for line in out.splitlines()[1:] if line and not line.startswith("(")]
    assert [r[0] for r in rows] == [e.name for e in bundled_scenarios()]
    assert ["lesson", "scenario", "lesson_link"] == rows[0][:3]


def test_a_bare_name_means_the_bundled_file_and_a_file_wins(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert resolve_scenario("lesson") == REPO / "scenarios" / "lesson.yaml"
    assert resolve_scenario("panda_payload_mass", "sweep") == REPO / "scenarios" / "sweeps" / "panda_payload_mass.yaml"
    (tmp_path / "lesson").write_text("robot: {name: lesson_link}\n")
    assert resolve_scenario("lesson") == Path("lesson")  # a file of that name in the cwd is itself
    assert resolve_scenario("missing.yaml") == Path("missing.yaml")  # reading it will say "cannot read"


def test_an_unknown_name_is_one_line_listing_the_bundled_ones(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(["check", "lessn"], capsys)
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "lessn: no such file, and no bundled scenario of that name (bundled: lesson, " in err
    code, _, err = run(["sweep", "lesson"], capsys)  # a scenario name is not a sweep
    assert code == 2 and "no bundled sweep of that name (bundled: panda_payload_mass;" in err
    assert list(tmp_path.iterdir()) == []


def test_check_by_name(capsys):
    code, out, _ = run(["check", "two_link"], capsys)
    assert code == 0 and out.startswith(f"{REPO / 'scenarios' / 'two_link.yaml'}: ok (two_link_planar, 2 DOF")


def test_init_copies_the_urdf_and_points_the_copy_at_it(tmp_path, capsys):
    code, out, _ = run(["init", "two_link", tmp_path / "mine"], capsys)
    assert code == 0
    copy = tmp_path / "mine" / "my_two_link.yaml"
    assert out.splitlines() == [
        f"wrote {copy}",
        f"wrote {tmp_path / 'mine' / 'robots' / 'two_link_planar.urdf'}",
        f"edit it, then: adaptrack run {copy} (writes out/my_two_link/, not the bundled two_link's out folder)",
    ]
    original = (REPO / "scenarios" / "two_link.yaml").read_text().splitlines()
    copied = copy.read_text().splitlines()
    changed = [line for line in copied if line not in original]
    assert [line.strip() for line in changed] == [
        "name: my_two_link",
        "urdf: robots/two_link_planar.urdf",
        "end_effector: tool",
    ]
    assert len(copied) == len(original) + 1  # every other line kept as it was
    file = load_scenario(copy)
    assert file.scenario.robot.urdf == "robots/two_link_planar.urdf" and file.scenario.robot.name is None
    from adaptrack.scenario.runner import prepare

    robot = prepare(file).robot
    assert robot.urdf_path == (tmp_path / "mine" / "robots" / "two_link_planar.urdf").resolve()
    assert robot.end_effector == "tool"


def test_init_of_an_example_robot_data_scenario_copies_only_the_file(tmp_path):
    written = init_scenario("panda_payload", tmp_path)
    assert written == [tmp_path / "my_panda_payload.yaml"]
    original = (REPO / "scenarios" / "panda_payload.yaml").read_text()
    assert written[0].read_text() == original.replace("\nname: panda_payload\n", "\nname: my_panda_payload\n", 1)
    assert load_scenario(written[0]).name == "my_panda_payload"  # its run writes out/my_panda_payload/


def test_init_of_a_sweep_brings_its_base_and_the_copy_checks(tmp_path, capsys):
    written = init_scenario("panda_payload_mass", tmp_path)
    assert written == [tmp_path / "my_panda_payload_mass.yaml", tmp_path / "my_panda_payload.yaml"]
    assert "base: my_panda_payload.yaml\n" in written[0].read_text()
    assert "\nname: my_panda_payload_mass\n" in written[0].read_text()
    code, out, err = run(["check", written[0]], capsys)
    assert code == 0, err
    assert f"{written[0]}: ok (16 variants of my_panda_payload.yaml, each valid;" in out


def test_init_never_overwrites_and_writes_nothing_then(tmp_path, capsys):
    (tmp_path / "robots").mkdir()
    (tmp_path / "robots" / "lesson_link.urdf").write_text("mine")
    code, out, err = run(["init", "lesson", tmp_path], capsys)
    assert code == 2 and err.count("\n") == 1
    assert f"{tmp_path / 'robots' / 'lesson_link.urdf'}: exists already; nothing was written" in err
    assert not (tmp_path / "my_lesson.yaml").exists()
    assert (tmp_path / "robots" / "lesson_link.urdf").read_text() == "mine"


def test_init_unknown_name(tmp_path):
    with pytest.raises(ScenarioError, match=r"^nope: no bundled scenario or sweep of that name \(bundled: lesson, "):
        init_scenario("nope", tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_the_command_line_imports_nothing_heavy_before_it_needs_to_and_uses_one_blas_thread(tmp_path):
    import subprocess
    import sys

    code = (
        "import os, sys; os.environ.pop('OPENBLAS_NUM_THREADS', None); import adaptrack.cli.main as cli; "
        "heavy = sorted(m for m in ('numpy', 'pinocchio', 'pydantic') if m in sys.modules); "
        "cli.main(['scenarios']); print(heavy, os.environ['OPENBLAS_NUM_THREADS'])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines()[-1] == "[] 1"
    kept = subprocess.run(
        [
            sys.executable,
            "-c",
            "import os, adaptrack.cli.main as c; c.main(['scenarios']); print(os.environ['OPENBLAS_NUM_THREADS'])",
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
        env={**__import__("os").environ, "OPENBLAS_NUM_THREADS": "2"},
    )
    assert kept.stdout.splitlines()[-1] == "2"  # the user's choice stands
