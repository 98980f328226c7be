"""The quick start's job written as a user would write it without adaptrack: the peer script.

Panda (example-robot-data's URDF, fingers locked) carries an unknown 2 kg box (0.08 m cube,
centre 0.04 m along the hand TCP's z) from t = 0. The plant is MuJoCo, loaded from the same URDF
(visuals and collisions dropped, the box a fixed link at the TCP), stepped with MuJoCo's RK4 at
1 ms; the controller is Slotine–Li in Python on Pinocchio, evaluated once per step (the torque
held over the step):

    s = ė + Λ e,  q̇_r = q̇_d − Λ e,  τ = Y(q, q̇, q̇_r, q̈_r) θ̂ − K_D s,  θ̂̇ = −Γ Y₇ᵀ s,

Y from two calls of Pinocchio's joint-torque regressor (the polarization
Y = 2 Y_s(q, (q̇ + q̇_r/4)/√2, q̈_r) − Y_s(q, q̇ − q̇_r/4, q̈_r), which gives the C for which
Ṁ − 2C is skew), θ̂ the ten inertial parameters of panda_link7 (hand included) from their
nominal values, the other links' at their nominal values; Euler adaptation. The same gains and
trajectory as scenarios/panda_payload.yaml: Λ = 8, K_D = 20 rad/s · M(q0), Γ = 20 (mass),
2 (first moments), 0.05 (inertia); q_d sines about [0, −0.3, 0, −2, 0, 1.8, 0.8]. It runs the
adaptive controller and the fixed model (the same law with Γ = 0), prints the RMSE of each and
the mass estimate, and saves the logs (``numpy.savez``); ``--plot`` also draws one figure of the
tracking error (matplotlib, PNG).

Written for benchmarks/quickstart_vs_peer.py; it imports nothing of adaptrack. Run:
``python benchmarks/peer_panda_payload.py [--out DIR] [--plot] [--duration S]``.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

URDF = Path(pin.__file__).parents[4] / "share/example-robot-data/robots/panda_description/urdf/panda.urdf"
OFFSETS = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
SINES = [
    (0.5, 0.9, 0.0),
    (0.4, 1.1, 0.5),
    (0.4, 0.7, 1.0),
    (0.4, 1.3, 1.5),
    (0.5, 1.0, 2.0),
    (0.4, 1.2, 2.5),
    (0.5, 1.5, 3.0),
]  # (amplitude [rad], omega [rad/s], phase [rad]) per joint
BOX_MASS, BOX_SIDE, BOX_Z = 2.0, 0.08, 0.04


def urdf_text() -> str:
    """Panda's URDF with the fingers fixed (0 m) and the box as a fixed link at the hand TCP."""
    text = URDF.read_text()
    text = re.sub(r'(<joint name="panda_finger_joint[12]" type=")prismatic', r"\1fixed", text)
    inertia = BOX_MASS * 2 * BOX_SIDE**2 / 12
    box = (
        f'<link name="box"><inertial><origin xyz="0 0 0"/><mass value="{BOX_MASS}"/>'
        f'<inertia ixx="{inertia}" iyy="{inertia}" izz="{inertia}" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        f'<joint name="box_joint" type="fixed"><parent link="panda_hand_tcp"/><child link="box"/>'
        f'<origin xyz="0 0 {BOX_Z}" rpy="0 0 0"/></joint>'
    )
    return text.replace("</robot>", box + "</robot>")


def mujoco_plant() -> tuple[mujoco.MjModel, mujoco.MjData]:
    """MuJoCo's model of the URDF (meshes, visuals and collisions removed), RK4 at 1 ms, no contacts."""
    text = re.sub(r"<visual>.*?</visual>|<collision>.*?</collision>", "", urdf_text(), flags=re.S)
    text = text.replace("</robot>", '<mujoco><compiler discardvisual="true" fusestatic="true"/></mujoco></robot>')
    model = mujoco.MjModel.from_xml_string(text)
    model.opt.timestep = 1e-3
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    return model, mujoco.MjData(model)


def controller_model() -> pin.Model:
    """Pinocchio's nominal model: the URDF without the box, fingers locked at 0."""
    full = pin.buildModelFromXML(URDF.read_text())
    locked = [full.getJointId(n) for n in ("panda_finger_joint1", "panda_finger_joint2")]
    return pin.buildReducedModel(full, locked, pin.neutral(full))


def desired(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    a, w, p = np.array(SINES).T
    phase = w * t + p
    return OFFSETS + a * np.sin(phase), a * w * np.cos(phase), -a * w * w * np.sin(phase)


def run(model: pin.Model, adapt: bool, duration: float) -> dict:
    """One closed loop of ``duration`` s at 1 kHz; the log of q, q_d, τ and θ̂."""
    data = model.createData()
    plant, state = mujoco_plant()
    n, dt = model.nv, 1e-3
    steps = int(round(duration / dt))
    theta = np.concatenate([model.inertias[j].toDynamicParameters() for j in range(1, model.njoints)])
    block = slice(10 * (n - 1), 10 * n)  # panda_link7's ten parameters (hand merged into it)
    gamma = np.array([20.0] + [2.0] * 3 + [0.05] * 6) if adapt else np.zeros(10)
    q0, _, _ = desired(0.0)
    lam, kd = 8.0, 20.0 * pin.crba(model, data, q0)
    kd = 0.5 * (kd + kd.T)
    state.qpos[:] = q0
    state.qvel[:] = 0.0
    log_q, log_qd, log_tau = (np.empty((steps + 1, n)) for _ in range(3))
    log_theta = np.empty((steps + 1, 10))
    for k in range(steps + 1):
        t = k * dt
        q, dq = state.qpos.copy(), state.qvel.copy()
        q_d, dq_d, ddq_d = desired(t)
        e, de = q - q_d, dq - dq_d
        s = de + lam * e
        dq_r, ddq_r = dq_d - lam * e, ddq_d - lam * de
        y = 2.0 * pin.computeJointTorqueRegressor(
            model, data, q, (dq + dq_r / 4) / np.sqrt(2.0), ddq_r
        ) - pin.computeJointTorqueRegressor(model, data, q, dq - dq_r / 4, ddq_r)
        tau = y @ theta - kd @ s
        log_q[k], log_qd[k], log_tau[k], log_theta[k] = q, q_d, tau, theta[block]
        if k == steps:
            break
        theta[block] -= dt * gamma * (y[:, block].T @ s)
        state.qfrc_applied[:] = tau
        mujoco.mj_step(plant, state)
        if k == 0:
            _mark_first_step()
    return {"q": log_q, "q_d": log_qd, "tau": log_tau, "theta": log_theta}


def _mark_first_step() -> None:
    """The benchmark's hook: ``time.time()`` into ``$ADAPTRACK_FIRST_STEP_FILE`` after the process's first step, once.

    (The same protocol as adaptrack's runs, so that benchmarks/quickstart_vs_peer.py times both
    processes to their first simulated step alike.)
    """
    import os

    path = os.environ.get("ADAPTRACK_FIRST_STEP_FILE")
    if path and not _MARKED:
        _MARKED.append(True)
        with open(path, "a") as handle:
            handle.write(f"{time.time():.6f}\n")


_MARKED: list[bool] = []


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path("out/peer_panda_payload"))
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--plot", action="store_true", help="also draw the tracking error (tracking_error.png)")
    args = parser.parse_args(argv)
    first_step = time.perf_counter()
    model = controller_model()
    logs = {"slotine_li": run(model, True, args.duration), "fixed_model": run(model, False, args.duration)}
    args.out.mkdir(parents=True, exist_ok=True)
    print(
        f"peer: Panda + 2 kg box, {args.duration:g} s at 1 kHz on MuJoCo RK4 "
        f"({time.perf_counter() - first_step:.2f} s for both loops)"
    )
    for name, log in logs.items():
        error = log["q"] - log["q_d"]
        print(
            f"{name:<12} RMSE {np.sqrt(np.mean(error**2)):.6f} rad, last 5 s "
            f"{np.sqrt(np.mean(error[-5000:] ** 2)):.6f} rad, final mass estimate {log['theta'][-1, 0]:.4f} kg"
        )
        np.savez(args.out / f"{name}.npz", **log)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        figure, axis = plt.subplots(figsize=(8, 4))
        t = np.arange(len(logs["slotine_li"]["q"])) * 1e-3
        for name, log in logs.items():
            axis.semilogy(t, np.linalg.norm(log["q"] - log["q_d"], axis=1), label=name)
        axis.set(xlabel="time [s]", ylabel="|e| [rad]", title="Panda + 2 kg box: tracking error")
        axis.legend()
        figure.savefig(args.out / "tracking_error.png", dpi=100)
    return 0


if __name__ == "__main__":
    sys.exit(main())
