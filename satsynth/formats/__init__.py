"""The file-format floor: every file satsynth reads or writes, each format in one module.

* :mod:`.runs` — the run directory, composed of the formats beneath it: :mod:`.run_arrays`
  (sets, controller, abstraction), :mod:`.certificate`, :mod:`.probability`,
  :mod:`.geometry_file`, all on :mod:`.npz` (checked npz reading and writing);
* :mod:`.abstraction_json` — the abstraction as one JSON document;
* :mod:`.scots` — SCOTS v0.2 ``.scs`` grids, sets and controllers;
* :mod:`.formula_files` — DIMACS, AIGER and SMT-LIB2 writers and readers;
* :mod:`.formulas` — the formula inspection API over the SAT backend's sets.

Imports the synthesis floor and those below; independent of the verification floor.
"""
