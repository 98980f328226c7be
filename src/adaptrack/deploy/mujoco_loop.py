"""The exported library in a C++ loop on MuJoCo's C API: the plant's files and the build.

:func:`write_plant` writes a scenario's MuJoCo plant (:class:`adaptrack.engines.mujoco_plant.MujocoPlant`,
one compiled model per payload phase, as ``phase_<i>.mjb``) and ``plant.txt`` (sizes, steps,
the joint / dof / actuator indices, the initial state, the phase switches) for
``examples/mujoco_1khz/mujoco_loop.cpp``; :func:`build_loop` compiles that program against an
exported package's library and the ``mujoco`` wheel's headers and ``libmujoco``.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np

from adaptrack.errors import InvalidParameter

__all__ = ["build_loop", "mujoco_library", "write_plant"]


def mujoco_library() -> tuple[Path, Path]:
    """``(include folder, libmujoco)`` of the installed ``mujoco`` wheel."""
    import mujoco

    root = Path(mujoco.__file__).parent
    libraries = sorted(root.glob("libmujoco.so*")) + sorted(root.glob("libmujoco*.dylib"))
    libraries = [p for p in libraries if "filament" not in p.name]
    if not (root / "include" / "mujoco" / "mujoco.h").is_file() or not libraries:
        raise InvalidParameter(f"{root}: the mujoco wheel has no include/mujoco/mujoco.h or libmujoco")
    return root / "include", libraries[0]


def write_plant(sim, folder: str | Path) -> Path:
    """The MuJoCo plant of ``sim`` (a sampled :class:`~adaptrack.sim.simulation.Simulation`).

    ``sim`` runs on ``plant.engine: mujoco``.

    Returns:
        The folder (``plant.txt``, ``phase_<i>.mjb``).

    """
    import mujoco

    plant = sim.external_plant
    if plant is None or plant.engine != "mujoco":
        raise InvalidParameter("write_plant: the simulation's plant is Pinocchio's (plant.engine: mujoco)")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for i, model in enumerate(plant.models):
        mujoco.mj_saveModel(model, str(folder / f"phase_{i}.mjb"))
    problem = sim.problem()
    rows = {
        "nv": [len(problem.q0)],
        "dt": [sim.dt],
        "substeps": [int(round(sim.dt / plant.settings.timestep))],
        "control_steps": [sim.control_steps],
        "samples": [problem.n_samples],
        "q0": problem.q0,
        "dq0": problem.dq0,
        "qpos_index": plant.qpos_index,
        "dof_index": plant.dof_index,
        "actuator_index": plant.actuator_index,
        "phase_steps": list(sim.plant.phase_steps) or [0],
        "torque_limits": plant.torque_limits,
    }
    lines = ["adaptrack-mujoco-plant 1"]
    for key, values in rows.items():
        values = np.asarray(values, dtype=float).reshape(-1)
        lines.append(" ".join([key, str(values.size), *(repr(float(v)) for v in values)]))
    (folder / "plant.txt").write_text("\n".join(lines) + "\n")
    return folder


def build_loop(source: str | Path, package: str | Path, output: str | Path, library: str | Path | None = None) -> Path:
    """Compile the loop ``source`` (examples/mujoco_1khz/mujoco_loop.cpp) against ``package``'s library and MuJoCo."""
    from adaptrack.engines.native import toolchain

    package = Path(package)
    library = Path(library) if library is not None else package / "build" / "libadaptrack_controller.so"
    include, libmujoco = mujoco_library()
    chain = toolchain()
    output = Path(output)
    command = [
        chain.compiler,
        "-O2",
        "-std=c++17",
        f"-I{package / 'include'}",
        f"-I{include}",
        str(source),
        "-o",
        str(output),
        str(library),
        str(libmujoco),
        f"-Wl,-rpath,{library.parent}",
        f"-Wl,-rpath,{libmujoco.parent}",
        f"-Wl,-rpath,{chain.libdir}",
    ]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise InvalidParameter(f"{source}: did not compile: {done.stderr[-400:]}")
    return output
