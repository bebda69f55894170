"""Studies at scale: Monte Carlo draws or grids of runs of one scenario, as a table.

A spec (YAML, :func:`load_spec`) names a scenario and controller, fixed ``--set``
overrides, what varies and how, the metrics to keep, the run count and seed;
:func:`run_study` runs it in a local spawn process pool or on a Dask cluster, writing
``results.csv`` row by row; :func:`load_results` reads it as a pandas DataFrame.
"""

from sgo_drake.studies.report import load_results, summarize
from sgo_drake.studies.runner import execute_run, run_study
from sgo_drake.studies.spec import SpecError, StudySpec, load_spec

__all__ = ["SpecError", "StudySpec", "execute_run", "load_results", "load_spec",
           "run_study", "summarize"]
