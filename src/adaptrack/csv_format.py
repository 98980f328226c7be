"""CSV text of a numeric table: shortest round-trip floats, missing values as empty cells.

The formatting is separate from writing (which :func:`adaptrack.results.atomic_write_bytes`
or an output-folder transaction does), so whoever owns the files decides how they land.

Every float is written with the fewest decimal digits that read back as the same double
(``0.1``, ``-0``, ``1e+22``, ``0.6666666666666666``): Python's ``float()``, NumPy's
``loadtxt`` and pandas all return the logged value bit for bit. The formatting is Apache
Arrow's C++ CSV writer (pyarrow), about twice as fast as ``np.savetxt`` with ``%.17g`` and a
quarter smaller. NaN (a value that does not apply, such as ``V`` for a non-adaptive
controller) is an empty cell; ``inf`` is written as ``inf``.
"""

from __future__ import annotations

import io
from collections.abc import Sequence

import numpy as np

__all__ = ["csv_bytes"]

_FORBIDDEN = set(',"\n\r')


def csv_bytes(header: Sequence[str], data: np.ndarray) -> bytes:
    """The CSV file of a float table.

    Args:
        header: Column names, shape (n_columns,); plain names (no comma, quote or newline).
        data: Values, shape (n_rows, n_columns); converted to float64.

    Returns:
        UTF-8 bytes: the header line, then one line per row, each ending in ``\\n``.

    Raises:
        ValueError: Shapes that disagree, or a column name that would need quoting.
    """
    data = np.asarray(data, dtype=np.float64)
    header = [str(name) for name in header]
    if data.ndim != 2 or data.shape[1] != len(header):
        raise ValueError(f"data must have shape (rows, {len(header)}), got {data.shape}")
    for name in header:
        if _FORBIDDEN & set(name):
            raise ValueError(f"column name {name!r} would need quoting in CSV")
    head = (",".join(header) + "\n").encode("utf-8")
    if data.shape[0] == 0:
        return head
    import pyarrow as pa
    import pyarrow.csv as pa_csv

    columns = [pa.array(data[:, j], type=pa.float64(), from_pandas=True) for j in range(data.shape[1])]
    table = pa.Table.from_arrays(columns, names=[f"c{j}" for j in range(len(columns))])
    buffer = io.BytesIO()
    pa_csv.write_csv(table, buffer, pa_csv.WriteOptions(include_header=False, quoting_style="none"))
    return head + buffer.getvalue()
