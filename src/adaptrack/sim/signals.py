r"""A run's derived signals, computed from its logged state on access (never held at full length).

A :class:`~adaptrack.sim.results.Result` holds what the loop logged — the state
:math:`[q, \dot q, \xi]` and the torques, one preallocated array each — and the sample times
and payload phases. Everything else is a function of those and of the run's data (the desired
trajectory, the gains, the truth per payload phase):

* :math:`q_d, \dot q_d` — the trajectory at the sample times ``k dt`` (the same doubles the
  loop used, sampled row by row, so the same bits);
* :math:`e = q - q_d` and :math:`s = \dot e + \Lambda e`;
* the true adapted parameters per sample (the truth of each sample's payload phase).

Each is a :class:`Signal`: an array-like of the full shape that computes only the rows it is
asked for (``result.e[k]``, ``result.e[a:b]``, ``result.e[index]``, ``result.s[:, 0]``) and
the whole array when NumPy needs one (``np.asarray(result.e)``, ``result.e ** 2``,
``result.e.max()``). The outputs of a run read them a block of rows at a time
(:meth:`Signal.blocks`), so writing a 200 s run costs the memory of its log plus one block.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.mixins import NDArrayOperatorsMixin

__all__ = ["BLOCK_ROWS", "Derivation", "Signal", "Table"]

#: Rows computed at a time when a derived signal is read in blocks.
BLOCK_ROWS = 16384


class Derivation:
    r"""How a run's derived signals follow from its log.

    Args:
        dt: Integration step [s] (sample k is at ``k dt``).
        q, dq: Logged positions [rad] and velocities [rad/s], shape (N, nv) (views of the log).
        trajectory: The desired motion (:class:`~adaptrack.control.trajectories.Trajectory`).
        Lambda: :math:`\Lambda` of :math:`s = \dot e + \Lambda e`, shape (nv, nv).
        phase: Payload phase per sample, shape (N,).
        truth_by_phase: True adapted parameters per payload phase, shape (phases, p), or ``None``.
    """

    def __init__(self, dt, q, dq, trajectory, Lambda, phase, truth_by_phase=None):
        self.dt, self.q, self.dq, self.trajectory = float(dt), q, dq, trajectory
        self.Lambda = np.asarray(Lambda, float)
        self.diagonal = not np.any(self.Lambda - np.diag(np.diag(self.Lambda)))
        self.phase, self.truth_by_phase = phase, truth_by_phase
        self._last = None  # (rows, (q_d, dq_d)) of the last block sampled

    def desired(self, rows) -> tuple[np.ndarray, np.ndarray]:
        """``(q_d, dq_d)`` at the rows (a slice with step 1, or an index array), each (rows, nv).

        The last block of rows is kept, so that reading ``q_d``, ``e`` and ``s`` of the same
        rows (a table's columns) samples the trajectory once.
        """
        key = (rows.start, rows.stop) if isinstance(rows, slice) else None
        if key is not None and self._last is not None and self._last[0] == key:
            return self._last[1]
        steps = np.arange(rows.start, rows.stop) if isinstance(rows, slice) else rows
        q_d, dq_d, _ = self.trajectory.sample(steps * self.dt)
        if key is not None:
            self._last = (key, (q_d, dq_d))
        return q_d, dq_d

    def filtered_error(self, e: np.ndarray, de: np.ndarray) -> np.ndarray:
        r""":math:`s = \dot e + \Lambda e` row by row (the same bits however many rows at once)."""
        if self.diagonal:  # the controllers' own product: exact zeros off the diagonal, row-independent
            return de + e @ self.Lambda.T
        s = de.copy()  # a general Lambda: the sum written out (a matrix product rounds by row count)
        for j in range(e.shape[1]):
            s += e[:, j : j + 1] * self.Lambda[:, j]
        return s

    def block(self, name: str, rows) -> np.ndarray:
        """Signal ``name`` (``q_d``, ``dq_d``, ``e``, ``s``, ``theta_true``) at ``rows``, shape (rows, width)."""
        if name == "theta_true":
            return self.truth_by_phase[self.phase[rows]]
        q_d, dq_d = self.desired(rows)
        if name == "q_d":
            return q_d.copy()  # (the block is kept for the next call: the caller gets its own)
        if name == "dq_d":
            return dq_d.copy()
        e = self.q[rows] - q_d
        if name == "e":
            return e
        if name == "s":
            return self.filtered_error(e, self.dq[rows] - dq_d)
        raise KeyError(name)


class Signal(NDArrayOperatorsMixin):
    """A derived signal of a run: shape (N, width), rows computed on access from the logged state.

    Indexing computes only the rows asked for; anything else (arithmetic, NumPy functions,
    array methods such as ``.max()`` or ``.T``) works on the whole array, computed then and
    not kept.

    Args:
        derivation: The run's :class:`Derivation`.
        name: Which signal.
        rows: N, the number of samples.
        width: Columns (nv, or p for ``theta_true``).
    """

    __array_priority__ = 20

    def __init__(self, derivation: Derivation, name: str, rows: int, width: int):
        self._derivation, self.name = derivation, name
        self.shape = (int(rows), int(width))

    ndim = 2
    dtype = np.dtype(np.float64)

    @property
    def size(self) -> int:
        """Number of elements."""
        return self.shape[0] * self.shape[1]

    def __len__(self) -> int:
        return self.shape[0]

    def rows(self, start: int, stop: int) -> np.ndarray:
        """Rows ``start:stop`` (clipped to the run), shape (rows, width).

        Computed :data:`BLOCK_ROWS` rows at a time into the result, so that asking for many rows
        costs their own memory and no more (every row is a function of its own sample alone).
        """
        start, stop, _ = slice(start, stop).indices(self.shape[0])
        stop = max(start, stop)
        if stop - start <= BLOCK_ROWS:
            return self._derivation.block(self.name, slice(start, stop))
        out = np.empty((stop - start, self.shape[1]))
        for a in range(start, stop, BLOCK_ROWS):
            b = min(a + BLOCK_ROWS, stop)
            out[a - start : b - start] = self._derivation.block(self.name, slice(a, b))
        return out

    def blocks(self, size: int = BLOCK_ROWS):
        """``(start, rows)`` for consecutive blocks of at most ``size`` rows, in order."""
        for start in range(0, self.shape[0], size):
            yield start, self.rows(start, start + size)

    def __getitem__(self, key):
        key = key if isinstance(key, tuple) else (key,)
        first, rest = key[0], key[1:]
        n = self.shape[0]
        if first is Ellipsis:
            first, rest = slice(None), (Ellipsis, *rest)
        if isinstance(first, (int, np.integer)):
            k = int(first) + n if first < 0 else int(first)
            if not 0 <= k < n:
                raise IndexError(f"index {int(first)} is out of bounds for a signal of {n} samples")
            return self.rows(k, k + 1)[0][rest] if rest else self.rows(k, k + 1)[0]
        if isinstance(first, slice):
            start, stop, step = first.indices(n)
            block = self.rows(start, stop) if step == 1 else self._take(np.arange(start, stop, step))
        else:
            index = np.asarray(first)
            if index.dtype == bool:
                if index.shape != (n,):
                    raise IndexError(f"boolean index of shape {index.shape} for a signal of {n} samples")
                index = np.flatnonzero(index)
            block = self._take(index)
        return block[tuple((slice(None), *rest))] if rest else block

    def _take(self, index: np.ndarray) -> np.ndarray:
        index = np.asarray(index, dtype=np.int64)
        flat = index.reshape(-1)
        if flat.size and (flat.min() < -self.shape[0] or flat.max() >= self.shape[0]):
            raise IndexError(f"index out of bounds for a signal of {self.shape[0]} samples")
        flat = np.where(flat < 0, flat + self.shape[0], flat)
        return self._derivation.block(self.name, flat).reshape(*index.shape, self.shape[1])

    def __array__(self, dtype=None, copy=None):
        whole = self.rows(0, self.shape[0])
        return whole if dtype is None else whole.astype(dtype)

    def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
        inputs = tuple(np.asarray(x) if isinstance(x, Signal) else x for x in inputs)
        if "out" in kwargs:
            kwargs["out"] = tuple(np.asarray(x) if isinstance(x, Signal) else x for x in kwargs["out"])
        return getattr(ufunc, method)(*inputs, **kwargs)

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(np.asarray(self), name)  # .max(), .T, .copy(), ...: on the whole array

    def __repr__(self) -> str:
        return f"Signal({self.name!r}, shape={self.shape}, computed on access)"


class Table:
    """A table whose rows are computed as they are read: the CSV / Parquet writers' view of a run.

    Args:
        columns: Functions of a row selection (a slice with step 1, or an index array), each
            returning a block of columns, shape (rows, k); the table is their side-by-side union.
        rows: Number of rows.
        width: Number of columns.
    """

    def __init__(self, columns, rows: int, width: int):
        self._columns, self.shape = list(columns), (int(rows), int(width))

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, key) -> np.ndarray:
        n = self.shape[0]
        if isinstance(key, slice):
            start, stop, step = key.indices(n)
            rows = slice(start, max(start, stop)) if step == 1 else np.arange(start, stop, step)
        else:
            rows = np.asarray(key, dtype=np.int64)
            rows = np.where(rows < 0, rows + n, rows)
        blocks = [np.asarray(column(rows), dtype=np.float64) for column in self._columns]
        count = rows.stop - rows.start if isinstance(rows, slice) else len(rows)
        return np.hstack(blocks) if blocks else np.empty((count, 0))

    def __array__(self, dtype=None, copy=None):
        whole = self[0 : self.shape[0]]
        return whole if dtype is None else whole.astype(dtype)
