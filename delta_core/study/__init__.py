"""Robustness studies and gain tuning over many perturbed plants (issue: studies).

    spec = load_spec("examples/study_small.yaml")
    out = run_study(spec, "out/")              # table.csv (+ .parquet), summary.*, PNGs

See docs/studies.md.  Modules: ``spec`` (what to run), ``sampling`` (rows and
their seeds), ``plant`` (the uncertain plant of a row), ``execution``
(serial or Dask), ``table`` (table and summary), ``figures`` (PNGs),
``tune`` (gain search).
"""
from .execution import StudyResult, execute, rerun_row  # noqa: F401
from .run import StudyOutput, run_study  # noqa: F401
from .sampling import RunParams, all_rows, run_params  # noqa: F401
from .spec import SpecError, StudySpec, Uncertainty, load_spec, spec_from_mapping  # noqa: F401
from .table import Table, make_table, read_csv, summarize  # noqa: F401
