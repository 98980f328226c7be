"""Files: atomic writes and the table encodings (CSV with shortest round-trip floats, Parquet).

The bottom layer beside :mod:`adaptrack.errors`: imports nothing else of adaptrack.
"""
