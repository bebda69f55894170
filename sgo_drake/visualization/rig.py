"""Meshcat 3-D view of the SGO rig: geometry from the parameters, and an animation of a run.

Nothing else in ``sgo_drake`` imports this module at import time, so Meshcat stays
optional: ``import sgo_drake`` never starts a server.

Scene (world frame, metres, z up; the rig is drawn in the x-z plane):

- a ground plane at z = 0, the landing support standing on it: a pad whose uncompressed
  height is ``support_height`` (the support top, x2 = 0, is at z = ``support_height``);
- the load, a box whose bottom sits at ``z = support_height + load_offset(x2)``;
- the PAM, a cylinder from the load top up, of drawn length ``pam_length(x_p)``;
- the cable, a thin cylinder from the PAM top up to the drum, which sits at a fixed height
  above the highest PAM top of the run; the drum, a cylinder of radius R with its axis
  horizontal (y), turns by ``(x1 - x1(0)) / R`` (a spoke shows it).

**Scales.** Heights above the support (x2 >= 0) are drawn 1:1, so a 1 m drop is 1 m. The
stroke quantities are millimetres, so they are magnified by ``stroke_scale`` (default 5):
the support compression ``max(0, -x2)`` (a 40 mm compression is drawn 0.2 m; the load's
offset below the support top is ``stroke_scale * x2`` there, so the load stays on the
pad) and the PAM's deviation from its operating length (drawn length
``x_p0 + stroke_scale (x_p - x_p0)``). The HTML carries a legend saying so.

**Colours.** The load is green while ``|F_p - F_s|`` (landing and mission runs;
``|F_p - F_ref|`` in a descent-only run, which has no F_s) is below ``error_threshold``
(30 N, the paper's landing claim) and red at or above it. A lamp beside the support
lights orange from touchdown on (the ``phase`` signal of a mission; a landing run is in
the landing phase from t = 0; a descent-only run never touches down).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: |F_p - F_s| at or above which the load is drawn red (N): the paper's 30 N landing claim.
ERROR_THRESHOLD = 30.0
#: Magnification of the support compression and of the PAM length deviation.
STROKE_SCALE = 5.0
#: Frames per second of the animation (played back in real time).
FRAMES_PER_SECOND = 64.0

GREEN = (0.15, 0.75, 0.25, 1.0)
RED = (0.9, 0.12, 0.1, 1.0)
LAMP_ON = (1.0, 0.55, 0.0, 1.0)

ROOT = "/sgo_rig"
PATHS = {
    "ground": f"{ROOT}/ground",
    "support": f"{ROOT}/support",          # scaled in z to the drawn support height
    "support_top": f"{ROOT}/support_top",  # the pad's top plate
    "load": f"{ROOT}/load",
    "load_ok": f"{ROOT}/load/ok",          # green box, visible while |error| < threshold
    "load_bad": f"{ROOT}/load/bad",        # red box
    "pam": f"{ROOT}/pam",                  # scaled in z to the drawn PAM length
    "cable": f"{ROOT}/cable",              # scaled in z to the drawn cable length
    "drum": f"{ROOT}/drum",                # rotates about y by the drum angle
    "frame": f"{ROOT}/frame",
    "lamp": f"{ROOT}/touchdown_lamp",      # visible from touchdown on
}

# ----------------------------------------------------------------------------------------
# Run data


@dataclass
class RigRun:
    """The signals an animation needs, by name (1-D arrays on ``t``), and the run facts."""

    signals: dict
    R: float = 0.08
    x_p0: float = 0.25
    stroke: float = 0.08
    phase_kind: str = "mission"  # "descent", "landing" or "mission"
    source: str = ""

    @property
    def t(self) -> np.ndarray:
        return self.signals["t"]


def _phase_kind(signals: dict, scenario_phase: str | None) -> str:
    if scenario_phase is not None:
        return scenario_phase
    if "phase" in signals:
        return "mission"
    return "landing" if "F_s" in signals else "descent"


def run_from_result(result, params=None, phase: str | None = None) -> RigRun:
    """A :class:`RigRun` of a ``SimulationResult`` (``params``: its SgoParams, default the
    defaults; ``phase``: the loop's phase, guessed from the signals if None)."""
    from sgo_drake.params import SgoParams

    params = SgoParams() if params is None else params
    signals = {name: np.asarray(result[name], dtype=float) for name in result.names}
    return RigRun(signals, R=params.rig.R, x_p0=params.pam.x_p0, stroke=_stroke(params),
                  phase_kind=_phase_kind(signals, phase), source="SimulationResult")


def _stroke(params) -> float:
    return float(params.specs.stroke)


def read_signals_csv(path) -> dict:
    """Columns of a ``signals.csv`` (header ``name [unit]``) as float arrays by name."""
    from sgo_drake.analysis.simulate import SimulationResult

    signals = SimulationResult.read_csv(path).signals
    if len(signals["t"]) < 2:
        raise ValueError(f"{Path(path)} has {len(signals['t'])} data rows: an animation "
                         "needs at least 2")
    return signals


def run_from_folder(run_dir) -> RigRun:
    """A :class:`RigRun` of a run folder written by ``sgo-drake simulate`` (or a
    ``reproduce`` run): ``signals.csv`` and, for the parameters, ``params.yaml``."""
    from sgo_drake.params import SgoParams

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ValueError(f"run folder {run_dir} does not exist or is not a folder")
    csv_path = run_dir / "signals.csv"
    if not csv_path.is_file():
        raise ValueError(f"{run_dir} has no signals.csv: give a folder written by "
                         "'sgo-drake simulate --out DIR'")
    signals = read_signals_csv(csv_path)
    params, phase = SgoParams(), None
    yaml_path = run_dir / "params.yaml"
    if yaml_path.is_file():
        from sgo_drake.params import load_yaml
        from sgo_drake.scenarios import SCENARIOS, RunConfig

        config = load_yaml(RunConfig, filename=yaml_path)
        params, phase = config.params, SCENARIOS[config.scenario_name].phase
    for name in ("x2",):
        if name not in signals:
            raise ValueError(f"{csv_path} has no column {name!r}: cannot place the load")
    return RigRun(signals, R=params.rig.R, x_p0=params.pam.x_p0, stroke=_stroke(params),
                  phase_kind=_phase_kind(signals, phase), source=str(run_dir))


# ----------------------------------------------------------------------------------------
# Geometry and the frame-by-frame pose table


@dataclass(frozen=True)
class RigGeometry:
    """Sizes of the drawn rig (m) and the display scales. See the module docstring."""

    R: float = 0.08
    x_p0: float = 0.25
    stroke_scale: float = STROKE_SCALE
    support_height: float = 0.45   # drawn uncompressed pad: holds 80 mm x 5 plus a base
    support_radius: float = 0.14
    load_size: tuple = (0.30, 0.30, 0.20)
    pam_radius: float = 0.035
    cable_radius: float = 0.004
    drum_width: float = 0.10
    drum_clearance: float = 0.25   # drum centre above the highest PAM top of the run
    error_threshold: float = ERROR_THRESHOLD

    def load_offset(self, x2):
        """Drawn height of the load bottom above the support top: x2 (1:1) above it,
        ``stroke_scale * x2`` in compression."""
        x2 = np.asarray(x2, dtype=float)
        return np.where(x2 >= 0.0, x2, self.stroke_scale * x2)

    def support_drawn_height(self, compression):
        c = np.asarray(compression, dtype=float)
        return np.maximum(self.support_height - self.stroke_scale * c, 0.01)

    def pam_drawn_length(self, x_p):
        x_p = np.asarray(x_p, dtype=float)
        return np.maximum(self.x_p0 + self.stroke_scale * (x_p - self.x_p0), 0.02)


@dataclass
class PoseTable:
    """One row per animation frame: the signals at the frame time and what is drawn.

    Physical columns: ``t``, ``x1``, ``x2``, ``x_p``, ``compression`` (``max(0, -x2)``),
    ``force_error`` (``|F_p - F_s|``, or ``|F_p - F_ref|`` in a descent), ``landing``
    (bool, touched down), ``drum_angle`` (rad). Drawn columns (world z, m):
    ``load_bottom_z``, ``load_center_z``, ``support_z`` (drawn support height),
    ``pam_bottom_z``, ``pam_top_z``, ``pam_drawn_length``, ``cable_length``,
    ``error_bad`` (bool, red). ``drum_center_z`` is one number.
    """

    columns: dict
    geometry: RigGeometry
    drum_center_z: float
    fps: float
    error_label: str
    phase_kind: str
    calls: dict = field(default_factory=dict)  # what add_animation set, for checking

    def __len__(self) -> int:
        return len(self.columns["t"])

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]


def _interp(t_frames, t, y):
    return np.interp(t_frames, t, y)


def pose_table(run: RigRun, geometry: RigGeometry | None = None,
               fps: float = FRAMES_PER_SECOND) -> PoseTable:
    """The frame-by-frame pose table of ``run`` at ``fps`` frames per simulated second."""
    if not fps > 0:
        raise ValueError(f"fps = {fps!r} is invalid: expected a number > 0")
    geometry = RigGeometry(R=run.R, x_p0=run.x_p0) if geometry is None else geometry
    s = run.signals
    t = s["t"]
    n = int(math.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    tf = t[0] + np.arange(n) / fps
    x2 = _interp(tf, t, s["x2"])
    x1 = _interp(tf, t, s["x1"]) if "x1" in s else x2.copy()
    if "x_p" in s:
        x_p = _interp(tf, t, s["x_p"])
    else:  # docs/model.md section 1: x_p = x_p0 + (x1 - x2); the reduced plant has x1 = x2
        x_p = run.x_p0 + (x1 - x2)
    if "F_s" in s:
        err = np.abs(_interp(tf, t, s["F_p"] - s["F_s"]))
        label = "|F_p - F_s|"
    elif "F_ref" in s and "F_p" in s:
        err = np.abs(_interp(tf, t, s["F_p"] - s["F_ref"]))
        label = "|F_p - F_ref|"
    else:
        err = np.zeros(n)
        label = "no force error signal"
    if "phase" in s:  # a step signal: the value at the last sample at or before the frame
        idx = np.clip(np.searchsorted(t, tf + 1e-12, side="right") - 1, 0, len(t) - 1)
        landing = s["phase"][idx] >= 0.5
    elif run.phase_kind == "landing":
        landing = np.ones(n, dtype=bool)
    elif run.phase_kind == "descent":
        landing = np.zeros(n, dtype=bool)
    else:
        landing = np.maximum.accumulate(x2 < 0.0)
    compression = np.maximum(0.0, -x2)
    support_z = geometry.support_drawn_height(compression)
    load_bottom = geometry.support_height + geometry.load_offset(x2)
    load_center = load_bottom + 0.5 * geometry.load_size[2]
    pam_bottom = load_bottom + geometry.load_size[2]
    pam_len = geometry.pam_drawn_length(x_p)
    pam_top = pam_bottom + pam_len
    drum_center_z = float(np.max(pam_top)) + geometry.drum_clearance
    cable_length = drum_center_z - pam_top
    columns = {
        "t": tf, "x1": x1, "x2": x2, "x_p": x_p, "compression": compression,
        "force_error": err, "landing": landing, "drum_angle": (x1 - x1[0]) / run.R,
        "load_bottom_z": load_bottom, "load_center_z": load_center, "support_z": support_z,
        "pam_bottom_z": pam_bottom, "pam_top_z": pam_top, "pam_drawn_length": pam_len,
        "cable_length": cable_length, "error_bad": err >= geometry.error_threshold,
    }
    return PoseTable(columns, geometry, drum_center_z, fps, label, run.phase_kind)


# ----------------------------------------------------------------------------------------
# Meshcat


def start_meshcat():
    """A Meshcat server on the loopback interface only (127.0.0.1, a free port)."""
    import logging

    from pydrake.geometry import Meshcat, MeshcatParams

    logger = logging.getLogger("drake")
    level = logger.level
    logger.setLevel(logging.WARNING)  # not the "Meshcat listening ..." line on stderr
    try:
        return Meshcat(MeshcatParams(host="127.0.0.1", show_stats_plot=False))
    finally:
        logger.setLevel(level)


def _rgba(c):
    from pydrake.geometry import Rgba

    return Rgba(*c)


def add_rig_geometry(meshcat, geometry: RigGeometry, drum_center_z: float) -> None:
    """Set the rig's fixed and moving objects in ``meshcat`` (poses: :func:`set_pose`)."""
    from pydrake.geometry import Box, Cylinder, Sphere
    from pydrake.math import RigidTransform, RollPitchYaw

    g = geometry
    meshcat.Delete(ROOT)
    meshcat.SetObject(PATHS["ground"], Box(1.6, 1.0, 0.02), _rgba((0.55, 0.55, 0.5, 1.0)))
    meshcat.SetTransform(PATHS["ground"], RigidTransform([0.0, 0.0, -0.01]))
    # the support pad: a unit-length cylinder under a node scaled to the drawn height
    meshcat.SetObject(f"{PATHS['support']}/pad", Cylinder(g.support_radius, 1.0),
                      _rgba((0.25, 0.35, 0.8, 1.0)))
    meshcat.SetTransform(f"{PATHS['support']}/pad", RigidTransform([0.0, 0.0, 0.5]))
    meshcat.SetObject(PATHS["support_top"], Box(2.2 * g.support_radius,
                                                2.2 * g.support_radius, 0.02),
                      _rgba((0.1, 0.15, 0.45, 1.0)))
    # an unscaled ruler beside the pad: its height is the drawn full stroke
    meshcat.SetObject(f"{ROOT}/stroke_ruler", Box(0.015, 0.015, g.support_height),
                      _rgba((0.95, 0.85, 0.2, 1.0)))
    meshcat.SetTransform(f"{ROOT}/stroke_ruler", RigidTransform(
        [g.support_radius + 0.06, 0.0, 0.5 * g.support_height]))
    lx, ly, lz = g.load_size
    meshcat.SetObject(PATHS["load_ok"], Box(lx, ly, lz), _rgba(GREEN))
    meshcat.SetObject(PATHS["load_bad"], Box(lx, ly, lz), _rgba(RED))
    meshcat.SetProperty(PATHS["load_bad"], "visible", False)
    meshcat.SetObject(f"{PATHS['pam']}/body", Cylinder(g.pam_radius, 1.0),
                      _rgba((0.95, 0.6, 0.1, 1.0)))
    meshcat.SetTransform(f"{PATHS['pam']}/body", RigidTransform([0.0, 0.0, 0.5]))
    meshcat.SetObject(f"{PATHS['cable']}/wire", Cylinder(g.cable_radius, 1.0),
                      _rgba((0.1, 0.1, 0.1, 1.0)))
    meshcat.SetTransform(f"{PATHS['cable']}/wire", RigidTransform([0.0, 0.0, 0.5]))
    # the drum: axis along y (Cylinder's axis is its z: roll it by 90 degrees); the cable
    # leaves its rim tangentially at x = 0, so the drum centre is at x = -R
    roll = RigidTransform(RollPitchYaw(math.pi / 2, 0.0, 0.0), [0.0, 0.0, 0.0])
    meshcat.SetObject(f"{PATHS['drum']}/body", Cylinder(g.R, g.drum_width),
                      _rgba((0.6, 0.6, 0.65, 1.0)))
    meshcat.SetTransform(f"{PATHS['drum']}/body", roll)
    meshcat.SetObject(f"{PATHS['drum']}/spoke", Box(1.8 * g.R, g.drum_width + 0.01, 0.012),
                      _rgba((0.15, 0.15, 0.15, 1.0)))
    # a frame: a column from the ground to the drum axle
    meshcat.SetObject(PATHS["frame"], Box(0.05, 0.05, drum_center_z + 0.1),
                      _rgba((0.4, 0.4, 0.45, 1.0)))
    meshcat.SetTransform(PATHS["frame"], RigidTransform(
        [-g.R, 0.5 * g.drum_width + 0.06, 0.5 * (drum_center_z + 0.1)]))
    meshcat.SetObject(PATHS["lamp"], Sphere(0.05), _rgba(LAMP_ON))
    meshcat.SetTransform(PATHS["lamp"], RigidTransform(
        [-(g.support_radius + 0.15), 0.0, 0.1]))
    meshcat.SetProperty(PATHS["lamp"], "visible", False)


def frame_transforms(table: PoseTable, i: int) -> dict:
    """``{path: RigidTransform}`` and ``{path: scale}`` of frame ``i`` (world frame)."""
    from pydrake.math import RigidTransform, RollPitchYaw

    c, g = table.columns, table.geometry
    transforms = {
        PATHS["support"]: RigidTransform([0.0, 0.0, 0.0]),
        PATHS["support_top"]: RigidTransform([0.0, 0.0, float(c["support_z"][i]) + 0.01]),
        PATHS["load"]: RigidTransform([0.0, 0.0, float(c["load_center_z"][i])]),
        PATHS["pam"]: RigidTransform([0.0, 0.0, float(c["pam_bottom_z"][i])]),
        PATHS["cable"]: RigidTransform([0.0, 0.0, float(c["pam_top_z"][i])]),
        # positive drum angle hoists (x1 up): the rim at x = 0 moves up, a turn about -y
        PATHS["drum"]: RigidTransform(RollPitchYaw(0.0, -float(c["drum_angle"][i]), 0.0),
                                      [-g.R, 0.0, table.drum_center_z]),
    }
    scales = {
        PATHS["support"]: [1.0, 1.0, float(c["support_z"][i])],
        PATHS["pam"]: [1.0, 1.0, float(c["pam_drawn_length"][i])],
        PATHS["cable"]: [1.0, 1.0, float(max(c["cable_length"][i], 1e-3))],
    }
    visible = {
        PATHS["load_ok"]: not bool(c["error_bad"][i]),
        PATHS["load_bad"]: bool(c["error_bad"][i]),
        PATHS["lamp"]: bool(c["landing"][i]),
    }
    return {"transforms": transforms, "scales": scales, "visible": visible}


def set_pose(meshcat, table: PoseTable, i: int) -> None:
    """Pose the rig in ``meshcat`` at frame ``i`` of ``table`` (no animation)."""
    f = frame_transforms(table, i)
    for path, X in f["transforms"].items():
        meshcat.SetTransform(path, X)
    for path, scale in f["scales"].items():
        meshcat.SetProperty(path, "scale", scale)
    for path, on in f["visible"].items():
        meshcat.SetProperty(path, "visible", on)


def add_animation(meshcat, table: PoseTable, autoplay: bool = True, loop: bool = True):
    """Give ``meshcat`` a :class:`MeshcatAnimation` of every frame of ``table``; record the
    number of key frames set per path and property in ``table.calls``; return it."""
    from pydrake.geometry import MeshcatAnimation

    animation = MeshcatAnimation(frames_per_second=table.fps)
    animation.set_autoplay(autoplay)
    animation.set_loop_mode(MeshcatAnimation.LoopMode.kLoopRepeat if loop
                            else MeshcatAnimation.LoopMode.kLoopOnce)
    calls = {}
    for i in range(len(table)):
        f = frame_transforms(table, i)
        for path, X in f["transforms"].items():
            animation.SetTransform(i, path, X)
            calls[(path, "transform")] = calls.get((path, "transform"), 0) + 1
        for path, scale in f["scales"].items():
            animation.SetProperty(i, path, "scale", scale)
            calls[(path, "scale")] = calls.get((path, "scale"), 0) + 1
        for path, on in f["visible"].items():
            animation.SetProperty(i, path, "visible", on)
            calls[(path, "visible")] = calls.get((path, "visible"), 0) + 1
    meshcat.SetAnimation(animation)
    table.calls = calls
    return animation


def set_camera(meshcat, table: PoseTable) -> None:
    """Look at the rig from the front (-y), framing ground to drum."""
    z_mid = 0.5 * table.drum_center_z
    meshcat.SetProperty("/Grid", "visible", False)
    meshcat.SetProperty("/Axes", "visible", False)
    meshcat.SetCameraPose(camera_in_world=[0.7, -2.6, z_mid + 0.25],
                          target_in_world=[0.0, 0.0, z_mid - 0.05])


def legend_html(table: PoseTable) -> str:
    g = table.geometry
    phase = {"mission": "lamp lights at touchdown (phase signal)",
             "landing": "landing run: touched down from t = 0 (lamp on)",
             "descent": "descent-only run: no touchdown, no landing laws"}[table.phase_kind]
    return (
        '<div id="sgo-legend" style="position:fixed;left:8px;top:8px;z-index:10;'
        'background:rgba(255,255,255,0.85);font:13px sans-serif;padding:6px 8px;'
        'border-radius:4px;max-width:360px">'
        "<b>SGO rig</b> (z up; heights above the support 1:1)<br>"
        f"support compression max(0, -x2) and PAM x_p - x_p0 drawn &times;{g.stroke_scale:g} "
        f"(yellow ruler = {g.support_height / g.stroke_scale * 1000:.0f} mm of stroke)<br>"
        f'load <span style="color:#26bf40">green</span>: {table.error_label} &lt; '
        f'{g.error_threshold:g} N, <span style="color:#e61f1a">red</span>: &ge; '
        f"{g.error_threshold:g} N<br>"
        f'<span style="color:#ff8c00">&#9679;</span> {phase}<br>'
        f"{len(table)} frames at {table.fps:g} fps, t = {table['t'][0]:g}..{table['t'][-1]:.4g}"
        " s (real time)</div>")


def render_html(meshcat, table: PoseTable) -> str:
    """``meshcat.StaticHtml()`` with the legend inserted: a self-contained page."""
    html = meshcat.StaticHtml()
    legend = legend_html(table)
    if "</body>" in html:
        return html.replace("</body>", legend + "\n</body>", 1)
    return html + legend


def animate_run(run: RigRun, meshcat=None, fps: float = FRAMES_PER_SECOND,
                geometry: RigGeometry | None = None):
    """Build the rig and its animation for ``run`` in ``meshcat`` (a new loopback server if
    None). Return ``(meshcat, table)``."""
    table = pose_table(run, geometry, fps)
    meshcat = start_meshcat() if meshcat is None else meshcat
    add_rig_geometry(meshcat, table.geometry, table.drum_center_z)
    set_pose(meshcat, table, 0)
    add_animation(meshcat, table)
    set_camera(meshcat, table)
    return meshcat, table


def write_animation_html(run: RigRun, out, force: bool = False,
                         fps: float = FRAMES_PER_SECOND) -> tuple:
    """Write the self-contained animation page of ``run`` to ``out`` atomically (an
    existing file needs ``force``). Return ``(path, table)``."""
    from sgo_drake.output import atomic_write_text, check_output_file

    check_output_file(out, force)
    meshcat, table = animate_run(run, fps=fps)
    html = render_html(meshcat, table)
    return atomic_write_text(out, html, force=force), table
