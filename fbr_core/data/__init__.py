"""Plant data: a bed's log, the model driven by it, and the model fitted to it.

* :mod:`~fbr_core.data.log`: the log read from CSV through a column map
  (:func:`parse_columns`, or :func:`guess_columns` from the headers), checked
  row by row, and its inputs (:func:`log_inputs`).
* :mod:`~fbr_core.data.driven`: a run driven by the log's flow and inlet, with
  the model's values where the log measured.
* :mod:`~fbr_core.data.fit`: weighted least squares of model keys, with
  intervals and an identifiability verdict per key.
* :mod:`~fbr_core.data.synthetic`: the log a simulated bed with known
  parameters would write.
"""

from fbr_core.data.log import (
    INTERPOLATIONS,
    MAX_LOG_BYTES,
    MAX_LOG_ROWS,
    TIME_UNITS,
    ColumnMap,
    PlantLog,
    guess_columns,
    log_headers,
    log_inputs,
    parse_columns,
    read_log,
    read_log_bytes,
    read_log_file,
)

__all__ = ["TIME_UNITS", "MAX_LOG_BYTES", "MAX_LOG_ROWS", "INTERPOLATIONS", "ColumnMap", "parse_columns",
           "guess_columns", "PlantLog", "read_log", "read_log_bytes", "read_log_file", "log_headers", "log_inputs"]
