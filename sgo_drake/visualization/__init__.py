"""Meshcat 3-D views of the SGO rig (optional: ``import sgo_drake`` never imports this).

:mod:`sgo_drake.visualization.rig` builds the rig's geometry from the parameters and a
Meshcat animation of a finished run (a ``SimulationResult`` or a run folder's
``signals.csv``); :mod:`sgo_drake.visualization.live` publishes the pose during a
simulation; ``sgo-drake animate RUN_DIR --out rig.html`` writes a self-contained page.
"""

from sgo_drake.lazy import lazy_names

__all__ = ["ERROR_THRESHOLD", "STROKE_SCALE", "PoseTable", "RigGeometry", "RigRun",
           "add_animation", "add_rig_geometry", "animate_run", "pose_table",
           "read_signals_csv", "render_html", "run_from_folder", "run_from_result",
           "set_pose", "start_meshcat", "write_animation_html"]

# from ``rig`` on first use (``sgo_drake.lazy``)
__getattr__, __dir__ = lazy_names(__name__, dict.fromkeys(__all__, f"{__name__}.rig"))
