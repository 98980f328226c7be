r"""The exported controller library loaded from Python (ctypes): the step API of adaptrack.

.. code-block:: python

    ctrl = adaptrack.deploy.load("out/panda_export")      # the controller under test
    for each sample:  tau = ctrl.step(t, q, dq)             # as StepController.step

:class:`DeployedController` has :class:`~adaptrack.control.step.StepController`'s
``step(t, q, dq)``, ``update(q, dq, q_d, dq_d, ddq_d)``, ``reset()``, ``estimates`` and
``parameter_names``, so a Python loop can swap one for the other and compare; :attr:`status`
is the last step's status word (``adaptrack_controller.h``).
"""

from __future__ import annotations

import ctypes
import json
from pathlib import Path

import numpy as np

from adaptrack.errors import InvalidParameter

__all__ = ["DeployedController", "STATUS", "load", "status_names"]

#: The status flags of ``adaptrack_controller.h`` by name.
STATUS = {
    "first_call": 0x1,
    "effort_clamped": 0x2,
    "rate_limited": 0x4,
    "first_zero": 0x8,
    "nonfinite_input": 0x100,
    "out_of_range": 0x200,
    "nonfinite_torque": 0x400,
    "no_trajectory": 0x800,
    "bad_argument": 0x1000,
}
ERROR = 0x100


def status_names(status: int) -> tuple[str, ...]:
    """The flags set in a status word, by name."""
    return tuple(name for name, bit in STATUS.items() if status & bit)


class DeployedController:
    """One controller of an exported package, through its C interface.

    Args:
        folder: The package (``adaptrack export``), built (``build/libadaptrack_controller.so``).
        name: The controller (``None``: the package's controller under test).
        library: Another build of the library to load (default: the package's).

    Raises:
        InvalidParameter: No manifest, no built library, or ``adaptrack_create`` refused the data.

    """

    def __init__(self, folder: str | Path, name: str | None = None, library: str | Path | None = None):
        folder = Path(folder)
        manifest_path = folder / "manifest.json"
        if not manifest_path.is_file():
            raise InvalidParameter(f"{folder}: not an adaptrack export (no manifest.json)")
        self.manifest = json.loads(manifest_path.read_text())
        path = Path(library) if library is not None else folder / self.manifest["library"]
        if not path.is_file():
            raise InvalidParameter(f"{path}: not built (adaptrack.deploy.build({str(folder)!r}) or `make -C {folder}`)")
        lib = ctypes.CDLL(str(path))
        d, i, p, c = ctypes.c_double, ctypes.c_int, ctypes.c_void_p, ctypes.c_char_p
        dp = ctypes.POINTER(ctypes.c_double)
        lib.adaptrack_create.restype, lib.adaptrack_create.argtypes = p, [c, c, c, ctypes.c_size_t]
        lib.adaptrack_step.restype, lib.adaptrack_step.argtypes = i, [p, d, dp, dp, dp]
        lib.adaptrack_step_desired.restype, lib.adaptrack_step_desired.argtypes = i, [p, d, dp, dp, dp, dp, dp, dp]
        lib.adaptrack_estimates.restype, lib.adaptrack_estimates.argtypes = i, [p, dp, i]
        for fn in ("adaptrack_nv", "adaptrack_n_estimates"):
            getattr(lib, fn).restype, getattr(lib, fn).argtypes = i, [p]
        lib.adaptrack_period.restype, lib.adaptrack_period.argtypes = d, [p]
        lib.adaptrack_reset.restype, lib.adaptrack_reset.argtypes = None, [p]
        lib.adaptrack_destroy.restype, lib.adaptrack_destroy.argtypes = None, [p]
        lib.adaptrack_set_safety.restype, lib.adaptrack_set_safety.argtypes = None, [p, i, d, i, i]
        self._lib = lib
        error = ctypes.create_string_buffer(1024)
        data = str(folder / self.manifest["data"]).encode()
        handle = lib.adaptrack_create(data, (name or "").encode(), error, len(error))
        if not handle:
            raise InvalidParameter(f"adaptrack_create: {error.value.decode(errors='replace')}")
        self._handle = ctypes.c_void_p(handle)
        self.name = name or self.manifest["controllers"][0]["name"]
        info = next(c for c in self.manifest["controllers"] if c["name"] == self.name)
        self.form = info["form"]
        self._names = tuple(info.get("estimates", ()))
        self.nv = lib.adaptrack_nv(self._handle)
        self.period = lib.adaptrack_period(self._handle)
        self._p = lib.adaptrack_n_estimates(self._handle)
        self._q, self._dq, self._tau = (np.zeros(self.nv) for _ in range(3))
        self._qd, self._dqd, self._ddqd = (np.zeros(self.nv) for _ in range(3))
        self._est = np.zeros(self._p)
        ptr = lambda a: a.ctypes.data_as(dp)  # noqa: E731
        self._pq, self._pdq, self._ptau = ptr(self._q), ptr(self._dq), ptr(self._tau)
        self._pqd, self._pdqd, self._pddqd = ptr(self._qd), ptr(self._dqd), ptr(self._ddqd)
        self._pest = ptr(self._est)
        self.status = 0

    def __del__(self):
        handle = getattr(self, "_handle", None)
        if handle is not None and handle.value:
            self._lib.adaptrack_destroy(handle)
            self._handle = None

    def step(self, t: float, q, dq) -> np.ndarray:
        """One control sample (``adaptrack_step``): the torque [N m] to hold, shape (nv,) (a new array).

        The status word is :attr:`status`; on an error status the torque is the safe one.
        """
        self._q[...] = q
        self._dq[...] = dq
        self.status = self._lib.adaptrack_step(self._handle, float(t), self._pq, self._pdq, self._ptau)
        return self._tau.copy()

    def update(self, q, dq, q_d, dq_d, ddq_d, t: float = 0.0) -> np.ndarray:
        """:meth:`step` with the desired motion given (``adaptrack_step_desired``); a new array."""
        self._q[...], self._dq[...] = q, dq
        self._qd[...], self._dqd[...], self._ddqd[...] = q_d, dq_d, ddq_d
        self.status = self._lib.adaptrack_step_desired(
            self._handle, float(t), self._pq, self._pdq, self._pqd, self._pdqd, self._pddqd, self._ptau
        )
        return self._tau.copy()

    def reset(self) -> None:
        """Back to the initial estimates; the next step is a first call."""
        self._lib.adaptrack_reset(self._handle)

    def set_safety(
        self,
        clamp_effort: bool = False,
        torque_rate_limit: float = 0.0,
        first_command_zero: bool = False,
        safe_last: bool = False,
    ) -> None:
        """The run-time safety options (``adaptrack_set_safety``; docs/deploy.md)."""
        self._lib.adaptrack_set_safety(
            self._handle, int(clamp_effort), float(torque_rate_limit), int(first_command_zero), int(safe_last)
        )

    @property
    def estimates(self) -> np.ndarray:
        r"""The adapted parameters :math:`\hat\phi` now, shape (p,) (a copy; empty for fixed controllers)."""
        self._lib.adaptrack_estimates(self._handle, self._pest, self._p)
        return self._est.copy()

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of :attr:`estimates`."""
        return self._names

    @property
    def error(self) -> bool:
        """Whether the last step was refused (an error bit in :attr:`status`)."""
        return bool(self.status & ~(ERROR - 1))


def load(folder: str | Path, name: str | None = None) -> DeployedController:
    """The exported controller ``name`` (default: the controller under test) of the package ``folder``."""
    return DeployedController(folder, name)
