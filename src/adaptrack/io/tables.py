"""A run's tables as files: CSV (shortest round-trip floats) or Parquet, and decimation.

The formatting is separate from writing (which :func:`adaptrack.io.atomic.atomic_write_bytes`
or an output-folder transaction does), so whoever owns the files decides how they land.

Every float is written with the fewest decimal digits that read back as the same double
(``0.1``, ``-0``, ``1e+22``, ``0.6666666666666666``): Python's ``float()``, NumPy's
``loadtxt`` and pandas all return the logged value bit for bit. The formatting is Apache
Arrow's C++ CSV writer (pyarrow), about twice as fast as ``np.savetxt`` with ``%.17g`` (the
files are barely smaller: a simulation's values mostly need 16 or 17 digits anyway). NaN (a
value that does not apply, such as ``V`` for a non-adaptive controller) is an empty cell;
``inf`` is written as ``inf``.

:func:`parquet_bytes` writes the same table as Apache Parquet (``outputs.format: parquet``):
one ``double`` column per CSV column, same names and order, NaN stored as null, zstd
compressed; ``pyarrow.parquet.read_table`` or ``pandas.read_parquet`` give the values back
bit for bit. :func:`decimation` picks the rows that ``outputs.every`` keeps.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["TABLE_FORMATS", "csv_bytes", "decimation", "encode_table", "parquet_bytes", "write_table_file"]

#: Rows formatted at a time by :func:`write_table_file` (bounds the memory of writing a table).
CHUNK_ROWS = 16384

#: ``outputs.format`` values and their file suffixes.
TABLE_FORMATS = {"csv": ".csv", "parquet": ".parquet"}

_FORBIDDEN = set(',"\n\r')


def _checked(header: Sequence[str], data: np.ndarray) -> tuple[list[str], np.ndarray]:
    data = np.asarray(data, dtype=np.float64)
    header = [str(name) for name in header]
    if data.ndim != 2 or data.shape[1] != len(header):
        raise ValueError(f"data must have shape (rows, {len(header)}), got {data.shape}")
    for name in header:
        if _FORBIDDEN & set(name):
            raise ValueError(f"column name {name!r} would need quoting in CSV")
    return header, data


def _float_column(pa, values: np.ndarray):
    """One float64 Arrow column over ``values`` (shape (rows,)), NaN as null (an empty CSV cell).

    Built from the buffers themselves: ``pa.array`` on a NumPy array asks pandas' shim whether
    it is a pandas object, which imports pandas wherever it is installed (0.2-0.4 s a run).
    """
    values = np.ascontiguousarray(values, dtype=np.float64)
    missing = np.isnan(values)
    count = int(np.count_nonzero(missing))
    validity = pa.py_buffer(np.packbits(~missing, bitorder="little")) if count else None
    return pa.Array.from_buffers(pa.float64(), values.size, [validity, pa.py_buffer(values)], null_count=count)


def _arrow_table(header: list[str], data: np.ndarray, names: list[str] | None = None):
    import pyarrow as pa

    columns = [_float_column(pa, data[:, j]) for j in range(data.shape[1])]
    return pa.Table.from_arrays(columns, names=names or header)


def csv_bytes(header: Sequence[str], data: np.ndarray) -> bytes:
    r"""Encode a float table as CSV.

    Args:
        header: Column names, shape (n_columns,); plain names (no comma, quote or newline).
        data: Values, shape (n_rows, n_columns); converted to float64.

    Returns:
        UTF-8 bytes: the header line, then one line per row, each ending in ``\\n``.

    Raises:
        ValueError: Shapes that disagree, or a column name that would need quoting.
    """
    header, data = _checked(header, data)
    head = (",".join(header) + "\n").encode("utf-8")
    if data.shape[0] == 0:
        return head
    import pyarrow.csv as pa_csv

    table = _arrow_table(header, data, names=[f"c{j}" for j in range(len(header))])
    buffer = io.BytesIO()
    pa_csv.write_csv(table, buffer, pa_csv.WriteOptions(include_header=False, quoting_style="none"))
    return head + buffer.getvalue()


def write_table_file(
    path,
    header: Sequence[str],
    data: np.ndarray,
    fmt: str,
    metadata: Mapping[str, Any] | None = None,
    rows: np.ndarray | None = None,
) -> None:
    """Write a table to ``path`` as :func:`encode_table` would, a chunk of rows at a time.

    The CSV is formatted :data:`CHUNK_ROWS` rows at a time straight into the file, so writing
    costs memory for one chunk, not for the whole text (the bytes are the same as
    :func:`csv_bytes`'s: each row is formatted on its own). Parquet is encoded whole.

    Args:
        path: The file (written in place: the caller provides atomicity, e.g. a staging folder).
        header: Column names, shape (n_columns,).
        data: Values, shape (n_rows, n_columns).
        fmt: A key of :data:`TABLE_FORMATS`.
        metadata: Parquet schema metadata.
        rows: Row indices to write (``outputs.every``), default all.
    """
    if fmt != "csv":
        with open(path, "wb") as handle:
            handle.write(encode_table(header, data if rows is None else data[rows], fmt, metadata))
        return
    import pyarrow.csv as pa_csv

    header = [str(name) for name in header]
    _checked(header, data[:0])
    index = np.arange(len(data)) if rows is None else np.asarray(rows)
    options = pa_csv.WriteOptions(include_header=False, quoting_style="none")
    names = [f"c{j}" for j in range(len(header))]
    with open(path, "wb") as handle:
        handle.write((",".join(header) + "\n").encode("utf-8"))
        for start in range(0, len(index), CHUNK_ROWS):
            part = index[start : start + CHUNK_ROWS]
            chunk = np.asarray(data[part[0] : part[-1] + 1] if rows is None else data[part], dtype=np.float64)
            pa_csv.write_csv(_arrow_table(header, chunk, names=names), handle, options)


def parquet_bytes(header: Sequence[str], data: np.ndarray, metadata: Mapping[str, Any] | None = None) -> bytes:
    """Encode a float table as Parquet: ``double`` columns named as in the CSV, NaN as null, zstd.

    Args:
        header: Column names, shape (n_columns,).
        data: Values, shape (n_rows, n_columns); converted to float64.
        metadata: Key-value pairs stored in the file's schema metadata (e.g. units, ``every``).

    Returns:
        The Parquet file's bytes.
    """
    import pyarrow.parquet as pq

    header, data = _checked(header, data)
    table = _arrow_table(header, data)
    if metadata:
        table = table.replace_schema_metadata({str(k): str(v) for k, v in metadata.items()})
    buffer = io.BytesIO()
    pq.write_table(table, buffer, compression="zstd")
    return buffer.getvalue()


def encode_table(header: Sequence[str], data: np.ndarray, fmt: str, metadata: Mapping[str, Any] | None = None) -> bytes:
    """``csv_bytes`` or ``parquet_bytes`` by ``fmt`` (a key of :data:`TABLE_FORMATS`)."""
    if fmt == "csv":
        return csv_bytes(header, data)
    if fmt == "parquet":
        return parquet_bytes(header, data, metadata)
    raise ValueError(f"format {fmt!r}: allowed values are {', '.join(TABLE_FORMATS)}")


def decimation(n_rows: int, every: int) -> np.ndarray:
    """Rows kept by ``outputs.every``: 0, every, 2 every, ..., and always the last one.

    The last sample is kept so that the final state and estimates are in every file.

    Args:
        n_rows: Number of logged samples.
        every: Keep one sample in ``every`` (>= 1).

    Returns:
        Row indices, increasing, shape (ceil(n_rows / every) [+ 1],).
    """
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    rows = np.arange(0, n_rows, every)
    if n_rows and rows[-1] != n_rows - 1:
        rows = np.append(rows, n_rows - 1)
    return rows
