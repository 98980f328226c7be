"""The identification's output folder: identification.json and the model in the forms users take.

One folder, written as a whole or not at all (:class:`~adaptrack.outputs.run_folder.RunFolder`, with a
``summary.json`` manifest like a run's):

* ``identification.json``: options, processing, logs, the base parameters (values, σ, %σ,
  terms), both estimates, every unknown body as mass / CoM / inertia, friction, residuals per
  log, condition numbers, the M(q) check, timings, and the ``model`` section a scenario reads;
* ``identified.urdf``: the robot's URDF with the identified inertials (whole arm or bodies:
  each joint's moving link carries its body's identified inertia, the fixed links merged into
  it lose theirs; payload-only: a link ``identified_payload`` fixed at the frame);
* ``scenario_block.yaml``: a ``payloads:`` entry (payload-only) or the ``model:`` entry;
* ``load.json`` (payload-only): mass, CoM and inertia about the CoM in the forms robot vendors
  take for a tool load;
* ``fit_<log>.csv``, and with plots ``fit_<log>.png`` and ``report.html`` (:mod:`adaptrack.identify.report`).
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin

from adaptrack.io.tables import write_table_file
from adaptrack.model.model_choice import IDENTIFICATION_FORMAT as FORMAT
from adaptrack.model.physical import min_eigenvalue, pseudo_inertia
from adaptrack.outputs.run_folder import RunFolder

__all__ = ["body_summary", "identification_dict", "open_folder", "write_outputs"]


def body_summary(theta10) -> dict:
    """Mass [kg], CoM [m] and inertia about the CoM [kg m^2] of ten parameters (may be non-physical)."""
    t = np.asarray(theta10, float)
    m, h = float(t[0]), t[1:4]
    c = h / m if m != 0 else np.zeros(3)
    xx, xy, yy, xz, yz, zz = t[4:]
    I_o = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    I_c = I_o - m * (float(c @ c) * np.eye(3) - np.outer(c, c))
    return {
        "mass": m,
        "com": c.tolist(),
        "inertia_com": I_c.tolist(),
        "pseudo_inertia_min_eigenvalue": float(min_eigenvalue(t)),
        "physical": bool(min_eigenvalue(t) > 0),
    }


def _finite(value):
    """JSON cannot hold inf/NaN: ``None`` instead."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def _stem(fit, index: int) -> str:
    return f"{index:02d}_{fit.processed.log.path.stem}"


def identification_dict(result) -> dict:
    """The content of identification.json."""
    robot, problem, base, ls = result.robot, result.problem, result.base, result.ls
    names = problem.names
    estimates = {"least_squares": dict(zip(names, result.x_ls.tolist()))}
    consistent = result.consistent
    if consistent is not None:
        estimates["consistent"] = dict(zip(names, consistent.x.tolist()))
    bodies = {}
    for i, label in enumerate(problem.body_labels):
        sl = problem.body_slices[i]
        entry: dict[str, object] = {"least_squares": body_summary(result.x_ls[sl])}
        if consistent is not None:
            entry["consistent"] = body_summary(consistent.x[sl])
        entry["frame"] = (
            problem.payload_frame
            if problem.payload_frame
            else f"joint frame of {robot.joint_names[problem.unknown_bodies[i]]}"
        )
        bodies[label] = entry
    friction = {}
    for term in problem.friction.terms:
        sl = problem.friction_slice(term)
        friction[term] = {"least_squares": dict(zip(robot.joint_names, result.x_ls[sl].tolist()))}
        if consistent is not None:
            friction[term]["consistent"] = dict(zip(robot.joint_names, consistent.x[sl].tolist()))
    best = "consistent" if consistent is not None else "least_squares"
    x = result.x
    theta = result.theta()
    model = {
        "estimate": best,
        "bodies": {name: theta[10 * j : 10 * j + 10].tolist() for j, name in enumerate(robot.body_names)},
        "friction": {
            term: dict(zip(robot.joint_names, x[problem.friction_slice(term)].tolist()))
            for term in problem.friction.terms
        },
        "coulomb_smoothing": problem.friction.smoothing,
    }
    rate = result.fits[0].processed.log.rate
    out = {
        "format": FORMAT,
        "robot": {
            "name": robot.name,
            "urdf": str(robot.urdf_path),
            "joints": list(robot.joint_names),
            "bodies": list(robot.body_names),
            "locked_joints": list(robot.locked_joints),
        },
        "options": result.options,
        "processing": result.processing.as_dict(rate),
        "logs": [
            {"role": f.role, **f.processed.log.describe(), "samples_used": int(f.processed.q.shape[0])}
            for f in result.fits
        ],
        "unknowns": list(names),
        "base": {
            "rank": base.rank,
            "estimator": "wls" if ls.weights is not None else "ols",
            "parameters": [
                {
                    "name": n,
                    "value": float(ls.phi[k]),
                    "std": float(ls.std[k]),
                    "relative_std_percent": float(ls.relative_std[k]),
                    "terms": base.terms(k, names),
                }
                for k, n in enumerate(base.names)
            ],
            "covariance": f"batch-means sandwich (HAC), blocks of {ls.block} samples"
            if ls.block > 1
            else "white residuals (too few blocks for the batch-means sandwich)",
            "condition_number": ls.condition_number,
            "condition_number_scaled": ls.condition_number_scaled,
            "residual_sigma": dict(zip(robot.joint_names, ls.sigma.tolist())),
            "weights": None if ls.weights is None else dict(zip(robot.joint_names, ls.weights.tolist())),
        },
        "estimates": estimates,
        "bodies": bodies,
        "friction": friction,
        "relative_error": result.relative_error,
        "residuals": [
            {
                "log": str(f.processed.log.path),
                "role": f.role,
                "least_squares": f.stats("least_squares"),
                **({"consistent": f.stats("consistent")} if f.tau_consistent is not None else {}),
            }
            for f in result.fits
        ],
        "mass_matrix_positive_definite": result.pd_counts,
        "timings_s": result.timings,
        "model": model,
    }
    if consistent is not None:
        out["consistent_fit"] = {
            "solver": consistent.solver,
            "status": consistent.status,
            "seconds": consistent.seconds,
            "options": consistent.options,
            "min_pseudo_inertia_eigenvalues": dict(zip(problem.body_labels, consistent.min_eigenvalues.tolist())),
        }
    if problem.payload_frame is not None:
        out["payload"] = {"frame": problem.payload_frame, "estimate": best, **body_summary(x[:10])}
    return _finite(out)


def _rpy(R: np.ndarray) -> list[float]:
    return [float(v) for v in pin.rpy.matrixToRpy(R)]


def _set_inertial(link: ET.Element, theta_link: np.ndarray) -> None:
    for old in link.findall("inertial"):
        link.remove(old)
    s = body_summary(theta_link)
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz=" ".join(f"{v:.12g}" for v in s["com"]), rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=f"{s['mass']:.12g}")
    Ic = np.array(s["inertia_com"])
    ET.SubElement(
        inertial,
        "inertia",
        ixx=f"{Ic[0, 0]:.12g}",
        ixy=f"{Ic[0, 1]:.12g}",
        ixz=f"{Ic[0, 2]:.12g}",
        iyy=f"{Ic[1, 1]:.12g}",
        iyz=f"{Ic[1, 2]:.12g}",
        izz=f"{Ic[2, 2]:.12g}",
    )


def identified_urdf(result) -> bytes:
    """The robot's URDF with the identified inertials (see the module docstring)."""
    robot, problem = result.robot, result.problem
    tree = ET.parse(robot.urdf_path)
    root = tree.getroot()
    links = {link.get("name"): link for link in root.iter("link")}
    model = robot.model
    x = result.x
    if problem.payload_frame is not None:
        frame = model.frames[robot.frame_id(problem.payload_frame)]
        parent = robot.body_names[frame.parentJoint - 1]
        body = model.frames[robot.frame_id(parent)]
        placement = body.placement.inverse() * frame.placement  # the frame in the parent link's frame
        link = ET.SubElement(root, "link", name="identified_payload")
        _set_inertial(link, x[:10])
        joint = ET.SubElement(root, "joint", name="identified_payload_joint", type="fixed")
        ET.SubElement(joint, "parent", link=parent)
        ET.SubElement(joint, "child", link="identified_payload")
        ET.SubElement(
            joint,
            "origin",
            xyz=" ".join(f"{v:.12g}" for v in placement.translation),
            rpy=" ".join(f"{v:.12g}" for v in _rpy(placement.rotation)),
        )
    else:
        theta = result.theta()
        for b in problem.unknown_bodies:
            j = b + 1
            name = robot.body_names[b]
            H = np.linalg.inv(model.frames[robot.frame_id(name)].placement.homogeneous)
            from adaptrack.model.physical import from_pseudo_inertia

            theta_link = from_pseudo_inertia(H @ pseudo_inertia(theta[10 * b : 10 * b + 10]) @ H.T)
            _set_inertial(links[name], theta_link)
            for f in model.frames:  # fixed links merged into this body lose their own inertials
                if f.type == pin.FrameType.BODY and f.parentJoint == j and f.name != name and f.name in links:
                    for old in links[f.name].findall("inertial"):
                        links[f.name].remove(old)
    ET.indent(tree)
    return b'<?xml version="1.0"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


def _yaml_matrix(M) -> str:
    return "[" + ", ".join("[" + ", ".join(f"{v:.9g}" for v in row) + "]" for row in M) + "]"


def scenario_block(result, data: dict) -> str:
    """A scenario's ``payloads:`` entry (payload-only) or ``model:`` entry."""
    if result.problem.payload_frame is not None:
        p = data["payload"]
        return (
            f"# identified by adaptrack identify ({p['estimate']} estimate); paste under a scenario's top level\n"
            f"payloads:\n  - name: identified_payload\n    frame: {p['frame']}\n    mass: {p['mass']:.9g}\n"
            f"    com: [{', '.join(f'{v:.9g}' for v in p['com'])}]\n"
            f"    inertia: {_yaml_matrix(p['inertia_com'])}\n"
        )
    return (
        "# identified by adaptrack identify; a controller (or compare entry) that believes the identified model:\n"
        "#   model: {identified: path/to/identification.json}\n"
        "# the adaptive controller started from it:\n"
        "#   initial_estimates: {from: path/to/identification.json}\n"
        "controller:\n  model: {identified: identification.json}\n"
        "  initial_estimates: {from: identification.json}\n"
    )


def vendor_load(data: dict) -> dict:
    """The payload as robot vendors take a tool load (mass, CoM, inertia about the CoM)."""
    p = data["payload"]
    Ic = np.array(p["inertia_com"])
    return {
        "frame": p["frame"],
        "note": "CoM in the frame's coordinates [m], inertia about the CoM in the frame's axes [kg m^2]; give the "
        "frame the controller calls the flange (Franka: F_x_Cload in the flange frame; UR: tool flange)",
        "mass_kg": p["mass"],
        "com_m": p["com"],
        "inertia_kgm2": {
            "Ixx": Ic[0, 0],
            "Iyy": Ic[1, 1],
            "Izz": Ic[2, 2],
            "Ixy": Ic[0, 1],
            "Ixz": Ic[0, 2],
            "Iyz": Ic[1, 2],
        },
        "franka_setLoad": {
            "load_mass": p["mass"],
            "F_x_Cload": p["com"],
            "load_inertia_column_major": Ic.T.reshape(-1).tolist(),
        },
        "ur_set_target_payload": {
            "mass": p["mass"],
            "cog": p["com"],
            "inertia": [Ic[0, 0], Ic[1, 1], Ic[2, 2], Ic[0, 1], Ic[0, 2], Ic[1, 2]],
        },
        "physical": p["physical"],
    }


def open_folder(out: Path) -> RunFolder:
    """The output folder, opened (checked writable) before any work.

    See :class:`~adaptrack.outputs.run_folder.RunFolder`.
    """
    return RunFolder(out, estimate=1 << 22, what="--out")


def write_outputs(result, out: Path, *, plots: bool = True, folder: RunFolder | None = None) -> Path:
    """Write the folder ``out`` as one transaction (in ``folder`` when already opened); returns it."""
    data = identification_dict(result)
    with folder or open_folder(out) as folder:
        folder.path("identification.json").write_text(json.dumps(data, indent=1) + "\n")
        folder.path("identified.urdf").write_bytes(identified_urdf(result))
        folder.path("scenario_block.yaml").write_text(scenario_block(result, data))
        if result.problem.payload_frame is not None:
            folder.path("load.json").write_text(json.dumps(_finite(vendor_load(data)), indent=1) + "\n")
        joints = result.robot.joint_names
        for i, fit in enumerate(result.fits):
            header = ["time"] + [f"tau_{j}" for j in joints] + [f"tau_ls_{j}" for j in joints]
            blocks = [fit.processed.time[:, None], fit.tau, fit.tau_ls]
            if fit.tau_consistent is not None:
                header += [f"tau_consistent_{j}" for j in joints]
                blocks.append(fit.tau_consistent)
            write_table_file(folder.path(f"fit_{_stem(fit, i)}.csv"), header, np.hstack(blocks), "csv")
        if plots:
            from adaptrack.identify.report import write_figures, write_report

            figures = write_figures(result, folder, [_stem(f, i) for i, f in enumerate(result.fits)])
            write_report(result, data, folder, figures)
        summary = {
            "kind": "identification",
            "format": FORMAT,
            "robot": result.robot.name,
            "relative_error": data["relative_error"],
            "files": folder.manifest(),
        }
        folder.path("summary.json").write_text(json.dumps(summary, indent=1) + "\n")
        folder.commit()
    return out
