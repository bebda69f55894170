"""Studies at scale: Monte Carlo draws or grids of runs of one scenario, as a table.

A spec (YAML, :func:`load_spec`) names a scenario and controller, fixed ``--set``
overrides, what varies and how, the metrics to keep, the run count and seed;
:func:`run_study` runs it in a local spawn process pool or on a Dask cluster, writing
``results.csv`` row by row; :func:`load_results` reads it as a pandas DataFrame.
"""

from sgo_drake.lazy import lazy_names

__all__ = ["SpecError", "StudySpec", "execute_run", "load_results", "load_spec",
           "run_study", "summarize"]

# from their modules on first use (``sgo_drake.lazy``): the CLI's parser imports
# ``studies.command``, and ``report`` loads numpy
__getattr__, __dir__ = lazy_names(__name__, {
    **dict.fromkeys(["load_results", "summarize"], f"{__name__}.report"),
    **dict.fromkeys(["execute_run", "run_study"], f"{__name__}.runner"),
    **dict.fromkeys(["SpecError", "StudySpec", "load_spec"], f"{__name__}.spec")})
