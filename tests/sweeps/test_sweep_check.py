"""``adaptrack check`` on sweep files (every variant validated), docs/sweeps.md's worked example,
and no output folder for a sweep that does not start."""

from __future__ import annotations

import re
import shutil
import socket
from pathlib import Path

import pytest

from adaptrack.cli.main import main
from adaptrack.sweeps import sweep as sweep_module
from adaptrack.sweeps.sweep import check_sweep, expand, load_sweep

REPO = Path(__file__).resolve().parents[2]
BUNDLED_SWEEP = REPO / "scenarios" / "sweeps" / "panda_payload_mass.yaml"


def run(argv, capsys):
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def worked_example() -> str:
    text = (REPO / "docs" / "sweeps.md").read_text().split("## A worked example", 1)[1]
    return re.search(r"```yaml\n(.*?)```", text, re.S).group(1)


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    shutil.copy(REPO / "scenarios" / "panda_payload.yaml", tmp_path / "panda_payload.yaml")
    return tmp_path


@pytest.mark.parametrize("argument", [BUNDLED_SWEEP, "panda_payload_mass"], ids=["path", "name"])
def test_check_validates_the_bundled_sweep_and_counts_its_variants(argument, capsys):
    code, out, err = run(["check", argument], capsys)
    assert code == 0, err
    assert out.startswith(
        f"{BUNDLED_SWEEP}: ok (16 variants of panda_payload.yaml, each valid; panda, 7 DOF; "
        "controllers: slotine_li, fixed_model; output folder "
    )


def test_the_worked_example_checks_as_the_page_says(folder, capsys):
    path = folder / "panda_mass_gamma.yaml"
    path.write_text(worked_example())
    code, out, err = run(["check", path], capsys)
    assert code == 0, err
    assert f"{path}: ok (16 variants of panda_payload.yaml, each valid;" in out
    assert f"output folder {folder / 'out' / 'panda_mass_gamma'})" in out
    runs = expand(load_sweep(path).sweep)
    assert list(runs[0].values) == ["payloads.0.mass", "controller.adaptation.gamma.mass", "payloads.0.com.2"]
    # row-major grid, the last grid key fastest, `runs` draws per grid point
    assert [(r.values["payloads.0.mass"], r.values["controller.adaptation.gamma.mass"]) for r in runs[:4]] == [
        (0.5, 5.0),
        (0.5, 5.0),
        (0.5, 20.0),
        (0.5, 20.0),
    ]
    draws = [r.values["payloads.0.com.2"] for r in runs]
    assert len(set(draws)) == 16 and all(0.0 <= d < 0.08 for d in draws)
    assert draws == [r.values["payloads.0.com.2"] for r in expand(load_sweep(path).sweep)]  # seeded


def test_check_names_the_first_variant_that_does_not_validate(folder, capsys):
    path = folder / "bad.yaml"
    path.write_text("base: panda_payload.yaml\ngrid:\n  payloads.0.mass: [1.0, 2.0, -1.0, -2.0]\n")
    code, out, err = run(["check", path], capsys)
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith(f"adaptrack: error: {path}: variant 2 (payloads.0.mass=-1.0): ")
    assert "payloads.0.mass: Input should be greater than 0 (got -1.0)" in err
    with pytest.raises(Exception, match="variant 2"):
        check_sweep(load_sweep(path))


def test_check_reports_a_sweep_mistake_in_the_sweeps_own_terms(folder, capsys):
    path = folder / "bad.yaml"
    path.write_text("base: panda_payload.yaml\ngrid:\n  payloads.0.mass: {linspace: [0.5, 4.0]}\n")
    code, _, err = run(["check", path], capsys)
    assert code == 2 and err.count("\n") == 1
    assert f"{path}:3: grid.payloads.0.mass" in err and "expected [start, stop, num]" in err
    assert "allowed values: 'tracking'" not in err  # the old misreading as a scenario


def test_check_refuses_set_on_a_sweep(capsys):
    code, _, err = run(["check", BUNDLED_SWEEP, "--set", "seed=1"], capsys)
    assert code == 2 and "--set does not apply to a sweep file" in err


def test_a_sweep_whose_first_variant_is_invalid_leaves_no_folder(folder, capsys):
    path = folder / "bad.yaml"
    path.write_text("base: panda_payload.yaml\ngrid:\n  payloads.0.mass: [-1.0]\n")
    code, _, err = run(["sweep", path, "--out", folder / "out", "--quiet"], capsys)
    assert code == 2 and err.count("\n") == 1
    assert not (folder / "out").exists()


def test_a_sweep_that_cannot_reach_its_scheduler_leaves_no_folder(folder, capsys, monkeypatch):
    monkeypatch.setattr(sweep_module, "CONNECT_TIMEOUT", 2.0)
    with socket.socket() as probe:  # a port that was free a moment ago: nothing listens there
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    path = folder / "s.yaml"
    path.write_text("base: panda_payload.yaml\nset: {simulation.duration: 0.1}\ngrid:\n  payloads.0.mass: [1.0]\n")
    code, _, err = run(
        ["sweep", path, "--out", folder / "out", "--quiet", "--scheduler", f"tcp://127.0.0.1:{port}"], capsys
    )
    assert code == 2, err
    assert err.startswith(f"adaptrack: error: --scheduler tcp://127.0.0.1:{port}: cannot connect to a Dask scheduler")
    assert err.rstrip().endswith("nothing was run or written") and err.count("\n") == 1
    assert not (folder / "out").exists()
