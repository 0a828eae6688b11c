"""Everything that reads or writes results: the SQLite store (``store``), what
stands at a results file's path and its SQLite connections (``files``), how a
row's values are packed and decoded (``rows``), runs
brought back with their instance, solution and ledger (``stored``), the pandas
frame every summary aggregates through (``frame``), what plugins declare about
their numbers (``declarations``), tables (``tables``, ``render``), the run
summary (``summary``), figures (``plots``), animations (``animate``) and
solution file formats (``formats``).

For notebooks: ``harness.read_results(path)`` (``frame.read_results``).
"""
