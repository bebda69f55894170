"""Live view: a LeafSystem that poses the rig in a Meshcat during a simulation.

:class:`RigMeshcatPublisher` has one vector input, ``signals``, in the layout of the
builders' signal multiplexer (one element per name of ``signal_names``, the order of
``ClosedLoop.signal_names``), and a periodic publish event that poses the rig drawn by
:func:`sgo_drake.visualization.rig.add_rig_geometry` (same scales and colours as the
recorded animation). Wire it with :func:`add_rig_publisher` into a ``DiagramBuilder``
before ``Build()``: a built ``ClosedLoop`` has no exported ports to connect to.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

from sgo_drake.visualization.rig import (PoseTable, RigGeometry, RigRun, add_rig_geometry,
                                         pose_table, set_pose, set_camera)

REQUIRED = ("x2",)


class RigMeshcatPublisher(LeafSystem):
    """Publish the rig's pose to ``meshcat`` every ``period`` s of simulated time.

    ``drop_height``: the highest x2 of the run (the scenario's ``h``), which fixes the
    drum's drawn height. ``phase_kind``: "descent", "landing" or "mission" (the touchdown
    lamp: the ``phase`` input if there is one). ``poses`` keeps the last published row
    (t, x2, x_p, load_center_z, ...) for checks.
    """

    def __init__(self, meshcat, signal_names, geometry: RigGeometry | None = None,
                 drop_height: float = 1.0, period: float = 1.0 / 32,
                 phase_kind: str = "mission"):
        super().__init__()
        self._arguments = dict(meshcat=meshcat, signal_names=signal_names, geometry=geometry,
                               drop_height=drop_height, period=period, phase_kind=phase_kind)
        names = list(signal_names)
        missing = [n for n in REQUIRED if n not in names]
        if missing:
            raise ValueError(f"signal_names lack {', '.join(missing)}: cannot place the load")
        if not period > 0:
            raise ValueError(f"period = {period!r} is invalid: expected a number > 0 s")
        self._meshcat = meshcat
        self._names = names
        self._geometry = RigGeometry() if geometry is None else geometry
        self._phase_kind = phase_kind
        self.DeclareVectorInputPort("signals", len(names))
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)
        # the drum height of a drop from drop_height with the PAM at its operating length
        top = self._table(np.array([[0.0, float(drop_height)], [1.0, float(drop_height)]]),
                          ["t", "x2"], drum=None)
        self.drum_center_z = top.drum_center_z
        add_rig_geometry(meshcat, self._geometry, self.drum_center_z)
        set_pose(meshcat, top, 0)
        set_camera(meshcat, top)
        self.poses = []

    def fresh_copy(self):
        """The same publisher for another diagram (the compiled backend's copy), sharing
        ``poses`` with this one."""
        copy = RigMeshcatPublisher(**self._arguments)
        copy.set_name(self.get_name())
        copy.poses = self.poses
        return copy

    def _table(self, rows, names, drum) -> PoseTable:
        signals = {n: rows[:, i] for i, n in enumerate(names)}
        run = RigRun(signals, R=self._geometry.R, x_p0=self._geometry.x_p0,
                     phase_kind=self._phase_kind)
        table = pose_table(run, self._geometry, fps=1.0 / max(rows[1, 0] - rows[0, 0], 1e-9))
        if drum is not None:
            table.columns["cable_length"] = drum - table.columns["pam_top_z"]
            table.drum_center_z = drum
        return table

    def _publish(self, context):
        u = np.asarray(self.get_input_port(0).Eval(context), dtype=float)
        t = context.get_time()
        # a two-row run (the same sample twice, 1 s apart) reuses the recorded mapping
        rows = np.vstack([np.r_[t, u], np.r_[t + 1.0, u]])
        table = self._table(rows, ["t"] + self._names, drum=self.drum_center_z)
        set_pose(self._meshcat, table, 0)
        self.poses.append({k: float(v[0]) for k, v in table.columns.items()})
        return EventStatus.Succeeded()


def add_rig_publisher(builder, signals_port, signal_names, meshcat, **kwargs):
    """Add a :class:`RigMeshcatPublisher` to ``builder`` fed by ``signals_port`` (a vector
    output in the layout of ``signal_names``, e.g. the ``signals`` output of the builders'
    ``signal_logger`` block)."""
    publisher = builder.AddNamedSystem("rig_meshcat_publisher",
                                       RigMeshcatPublisher(meshcat, signal_names, **kwargs))
    builder.Connect(signals_port, publisher.get_input_port(0))
    return publisher
