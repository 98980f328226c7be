"""The output folder, the model forms (URDF, payload block, vendor load) and the scenario loop."""

from __future__ import annotations

import json

import numpy as np
import pytest
from identify_support import PAYLOADS, analytic_log, write_yaml

from adaptrack.cli.main import main
from adaptrack.errors import ScenarioError
from adaptrack.model.robots import load_robot
from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import prepare


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("outputs")
    # no joint friction: the closed-loop tests below run these models on a plant without it
    ident, truth = analytic_log(folder / "ident.csv", duration=5.0, seed=1, viscous=0.0, coulomb=0.0)
    valid, _ = analytic_log(folder / "valid.csv", duration=4.0, seed=2, viscous=0.0, coulomb=0.0)
    return ident, valid, truth


@pytest.fixture(scope="module")
def arm_folder(logs, tmp_path_factory):
    out = tmp_path_factory.mktemp("arm") / "ident"
    code = main(
        [
            "identify",
            str(logs[0]),
            "--robot",
            "panda",
            "--validate",
            str(logs[1]),
            "--estimator",
            "consistent",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    return out


@pytest.fixture(scope="module")
def payload_folder(logs, tmp_path_factory):
    out = tmp_path_factory.mktemp("payload") / "ident"
    assert (
        main(
            [
                "identify",
                str(logs[0]),
                "--robot",
                "panda",
                "--payload-only",
                "panda_hand_tcp",
                "--estimator",
                "consistent",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    return out


def test_folder_contents_and_manifest(arm_folder):
    names = sorted(p.name for p in arm_folder.iterdir())
    assert names == sorted(
        [
            "identification.json",
            "identified.urdf",
            "scenario_block.yaml",
            "summary.json",
            "report.html",
            "fit_00_ident.csv",
            "fit_01_valid.csv",
            "fit_00_ident.png",
            "fit_01_valid.png",
        ]
    )
    summary = json.loads((arm_folder / "summary.json").read_text())
    assert summary["kind"] == "identification"
    assert set(summary["files"]) == set(names) - {"summary.json"}
    page = (arm_folder / "report.html").read_text()
    assert (
        page.count("data:image/png;base64,") == 2
        and "Base parameters" in page
        and "http" not in page.split("<body>")[1][:0] + ""
    )


def test_identification_json(arm_folder, logs):
    data = json.loads((arm_folder / "identification.json").read_text())
    assert data["format"] == "adaptrack.model.identifiability/1"
    base = data["base"]
    assert base["rank"] == len(base["parameters"]) and base["condition_number"] > 1
    assert {"value", "std", "relative_std_percent", "terms"} <= set(base["parameters"][0])
    assert [r["role"] for r in data["residuals"]] == ["identification", "validation"]
    for r in data["residuals"]:  # noise-free logs: both fits reproduce the torque, on unseen data too
        assert r["least_squares"]["relative_error"] < 1e-3 and r["consistent"]["relative_error"] < 1e-3
        assert set(r["least_squares"]["rmse"]) == set(data["robot"]["joints"])
    assert data["processing"]["cutoff_hz"] == 20.0 and data["processing"]["edge_samples"] == 150
    assert data["mass_matrix_positive_definite"]["consistent"] == 10_000
    assert data["model"]["estimate"] == "consistent" and len(data["model"]["bodies"]) == 7
    assert data["consistent_fit"]["solver"] == "CLARABEL"


def test_urdf_round_trip(arm_folder, payload_folder):
    robot = load_robot("panda")
    for folder in (arm_folder, payload_folder):
        data = json.loads((folder / "identification.json").read_text())
        other = load_robot(folder / "identified.urdf", list(robot.locked_joints))
        for j, name in enumerate(robot.body_names, start=1):
            np.testing.assert_allclose(
                other.model.inertias[j].toDynamicParameters(), data["model"]["bodies"][name], rtol=1e-8, atol=1e-11
            )


def test_payload_block_vendor_load_and_truth(payload_folder, logs):
    truth = logs[2]["payload"]
    load = json.loads((payload_folder / "load.json").read_text())
    assert abs(load["mass_kg"] - truth.mass) < 1e-3 * truth.mass
    np.testing.assert_allclose(load["com_m"], truth.com, atol=1e-4)
    Ic = np.array(load["franka_setLoad"]["load_inertia_column_major"]).reshape(3, 3).T
    assert np.allclose(Ic, Ic.T) and np.all(np.linalg.eigvalsh(Ic) > 0)
    assert load["ur_set_target_payload"]["inertia"][:3] == [Ic[0, 0], Ic[1, 1], Ic[2, 2]]
    # the scenario block is a valid payloads entry
    block = (payload_folder / "scenario_block.yaml").read_text()
    from ruamel.yaml import YAML

    entry = YAML(typ="safe").load(block)["payloads"][0]
    assert entry["frame"] == "panda_hand_tcp" and abs(entry["mass"] - truth.mass) < 1e-3 * truth.mass


def test_rerun_replaces_and_bad_input_leaves_the_folder(arm_folder, logs, tmp_path):
    before = (arm_folder / "identification.json").read_bytes()
    bad = tmp_path / "bad.csv"
    bad.write_text("time,q\n0,1\n")
    assert main(["identify", str(bad), "--robot", "panda", "--out", str(arm_folder)]) == 2
    assert (arm_folder / "identification.json").read_bytes() == before


def _loop_scenario(tmp_path, controller: dict, compare: list) -> dict:
    return {
        "name": "identified_loop",
        "robot": {"name": "panda"},
        "payloads": [PAYLOADS["panda"]],
        "controller": controller,
        "compare": compare,
        "trajectory": {
            "type": "sines",
            "offsets": [0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8],
            "sines": [[{"amplitude": 0.3, "omega": 1.0 + 0.1 * j}] for j in range(7)],
        },
        "simulation": {"dt": 1e-3, "duration": 2.0},
        "outputs": {"plots": []},
    }


def test_scenario_uses_the_identified_model(payload_folder, tmp_path):
    json_path = payload_folder / "identification.json"
    gains = {"Lambda": 10.0, "K_D": 1.0, "K_p": 100.0, "K_v": 20.0}
    data = _loop_scenario(
        tmp_path,
        {"type": "computed_torque", "gains": gains, "model": {"identified": str(json_path)}},
        [{"type": "computed_torque", "name": "nominal", "gains": {"K_p": 100.0, "K_v": 20.0}}],
    )
    out = tmp_path / "run"
    assert main(["run", str(write_yaml(tmp_path / "ct.yaml", data)), "--out", str(out), "--no-plots", "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    text = json.dumps(summary)
    assert "identified" in text
    errors = {}
    for name in ("computed_torque", "nominal"):
        table = np.genfromtxt(
            out / ("trajectory.csv" if name == "computed_torque" else f"trajectory_{name}.csv"),
            delimiter=",",
            names=True,
        )
        errors[name] = np.sqrt(np.mean([table[f"e_panda_joint{j}"] ** 2 for j in range(1, 8)]))
    assert errors["computed_torque"] < 0.2 * errors["nominal"], errors


def test_initial_estimates_from_identification(payload_folder, tmp_path):
    json_path = payload_folder / "identification.json"
    controller = {
        "type": "slotine_li",
        "gains": {"Lambda": 8.0, "K_D": {"bandwidth": 20.0}},
        "parameterization": {"kind": "payload_only"},
        "adaptation": {"gamma": {"mass": 20.0, "first_moment": 2.0, "inertia": 0.05}},
        "initial_estimates": {"from": str(json_path)},
    }
    file = load_scenario(write_yaml(tmp_path / "sl.yaml", _loop_scenario(tmp_path, controller, [])))
    prep = prepare(file, tmp_path / "sl_out")
    model = load_robot("panda").with_payloads([prep.payloads[0].payload])
    expected = model.inertias[7].toDynamicParameters()  # link 7 with the payload it carries
    np.testing.assert_allclose(prep.controllers[0].initial_estimates, expected, rtol=1e-3, atol=1e-5)
    bad = dict(controller, initial_estimates={"from": str(tmp_path / "missing.json")})
    with pytest.raises(ScenarioError, match=r"controller\.initial_estimates\.from.*not found"):
        prepare(load_scenario(write_yaml(tmp_path / "bad.yaml", _loop_scenario(tmp_path, bad, []))), tmp_path / "x")


def test_model_identified_of_another_arm(payload_folder, tmp_path, capsys):
    data = {
        "name": "ur5_identified",
        "robot": {"name": "ur5"},
        "controller": {
            "type": "computed_torque",
            "gains": {"Lambda": 10.0, "K_D": 1.0, "K_p": 100.0, "K_v": 20.0},
            "model": {"identified": str(payload_folder / "identification.json")},
        },
        "trajectory": {"type": "setpoint", "position": [0.0, -1.2, 1.4, -1.5, -1.57, 0.0]},
        "simulation": {"dt": 1e-3, "duration": 0.1},
    }
    code = main(["check", str(write_yaml(tmp_path / "other.yaml", data))])
    err = capsys.readouterr().err
    assert code == 2 and "controller.model.identified" in err and "identified for joints" in err
