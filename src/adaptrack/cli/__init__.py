"""The ``adaptrack`` command line: argument parsing, one line per user error, exit codes.

The top layer: imports every package below it; nothing imports it (but ``__main__``).
"""
