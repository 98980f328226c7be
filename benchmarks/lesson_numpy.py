"""The lesson's program (Chapter 18, Lesson 4, section 9) in plain NumPy (its plots optional).

Same equations, gains, step and horizon as ``scenarios/lesson.yaml``:
``J q'' + b q' + h sin q = tau``, ``tau = Y theta_hat - k_s s``, ``theta_hat' = -Gamma Y s``,
fixed-step RK4 at 1 ms for 20 s. Used by ``bench.py`` as the reference for the lesson's end-to-end
time; ``python benchmarks/lesson_numpy.py [OUT_DIR [--plots]]`` prints the lesson's numbers
(and writes its CSV, and its two PNGs with ``--plots``, as the seed program does).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

TRUE_THETA = np.array([2.5, 0.8, 5.0], dtype=float)  # [J, b, h]
LAMBDA = 3.0
K_S = 8.0
GAMMA = np.diag([2.0, 1.0, 1.5])
DT = 0.001
T_FINAL = 20.0


def desired_motion(t: float) -> tuple[float, float, float]:
    q_d = 0.6 * math.sin(0.5 * t) + 0.2 * math.sin(1.2 * t)
    q_d_dot = 0.3 * math.cos(0.5 * t) + 0.24 * math.cos(1.2 * t)
    q_d_ddot = -0.15 * math.sin(0.5 * t) - 0.288 * math.sin(1.2 * t)
    return q_d, q_d_dot, q_d_ddot


def closed_loop_rhs(t: float, x: np.ndarray) -> np.ndarray:
    q, q_dot = x[0], x[1]
    theta_hat = x[2:5]
    j_true, b_true, h_true = TRUE_THETA
    q_d, q_d_dot, q_d_ddot = desired_motion(t)
    e = q - q_d
    e_dot = q_dot - q_d_dot
    s = e_dot + LAMBDA * e
    q_r_ddot = q_d_ddot - LAMBDA * e_dot
    regressor = np.array([q_r_ddot, q_dot, math.sin(q)], dtype=float)
    torque = float(regressor @ theta_hat - K_S * s)
    q_ddot = (torque - b_true * q_dot - h_true * math.sin(q)) / j_true
    theta_hat_dot = -GAMMA @ regressor * s
    return np.concatenate(([q_dot, q_ddot], theta_hat_dot))


def rk4_step(t: float, x: np.ndarray, dt: float) -> np.ndarray:
    k1 = closed_loop_rhs(t, x)
    k2 = closed_loop_rhs(t + 0.5 * dt, x + 0.5 * dt * k1)
    k3 = closed_loop_rhs(t + 0.5 * dt, x + 0.5 * dt * k2)
    k4 = closed_loop_rhs(t + dt, x + dt * k3)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def simulate() -> dict[str, np.ndarray]:
    steps = int(round(T_FINAL / DT)) + 1
    time = np.linspace(0.0, T_FINAL, steps)
    state = np.zeros((steps, 5), dtype=float)
    state[0] = np.array([0.0, 0.0, 1.2, 0.2, 2.0], dtype=float)
    q_d = np.zeros(steps)
    s_history = np.zeros(steps)
    torque = np.zeros(steps)
    for index, t in enumerate(time):
        q, q_dot = state[index, 0], state[index, 1]
        theta_hat = state[index, 2:5]
        q_d[index], q_d_dot, q_d_ddot = desired_motion(float(t))
        e = q - q_d[index]
        e_dot = q_dot - q_d_dot
        s_history[index] = e_dot + LAMBDA * e
        q_r_ddot = q_d_ddot - LAMBDA * e_dot
        regressor = np.array([q_r_ddot, q_dot, math.sin(q)])
        torque[index] = regressor @ theta_hat - K_S * s_history[index]
        if index + 1 < steps:
            state[index + 1] = rk4_step(float(t), state[index], DT)
    return {"time": time, "state": state, "q_d": q_d, "s": s_history, "torque": torque}


def plot(out_dir: str | Path, result: dict[str, np.ndarray]) -> None:
    """The seed program's two figures: tracking and estimates, 9 x 5 in at 180 dpi, as it saves them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    time, state = result["time"], result["state"]
    fig, ax = plt.subplots(figsize=(9, 5))
    ax.plot(time, result["q_d"], label="desired")
    ax.plot(time, state[:, 0], "--", label="actual")
    ax.set(xlabel="time [s]", ylabel="angle [rad]")
    ax.grid(True)
    ax.legend()
    fig.tight_layout()
    fig.savefig(Path(out_dir) / "Chapter18_Lesson4_tracking.png", dpi=180)
    fig, ax = plt.subplots(figsize=(9, 5))
    for column, label in zip(range(2, 5), ["J_hat", "b_hat", "h_hat"]):
        ax.plot(time, state[:, column], label=label)
    ax.set(xlabel="time [s]", ylabel="parameter estimate")
    ax.grid(True)
    ax.legend()
    fig.tight_layout()
    fig.savefig(Path(out_dir) / "Chapter18_Lesson4_parameters.png", dpi=180)


def run(out_dir: str | Path | None = None, plots: bool = False) -> tuple[float, np.ndarray]:
    """Simulate, compute the RMSE and (with ``out_dir``) write the lesson's CSV (and, with
    ``plots``, its two figures): the seed program's job end to end."""
    result = simulate()
    time, state, q_d = result["time"], result["state"], result["q_d"]
    tracking_error = state[:, 0] - q_d
    rmse = float(np.sqrt(np.mean(tracking_error**2)))
    if out_dir is not None:
        output = np.column_stack((time, state[:, 0], q_d, tracking_error, result["s"], result["torque"], state[:, 2:5]))
        header = "time,q,q_d,error,s,torque,J_hat,b_hat,h_hat"
        np.savetxt(Path(out_dir) / "Chapter18_Lesson4_results.csv", output, delimiter=",", header=header, comments="")
        if plots:
            plot(out_dir, result)
    return rmse, state[-1, 2:5]


if __name__ == "__main__":  # python lesson_numpy.py [OUT_DIR [--plots]]
    args = [a for a in sys.argv[1:] if a != "--plots"]
    rmse, final = run(args[0] if args else None, plots="--plots" in sys.argv[1:])
    print(f"Tracking RMSE: {rmse:.6f} rad")
    print("Final estimates:", final)
