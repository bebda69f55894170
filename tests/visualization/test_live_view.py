"""The live view wired by the builders: ``build_*(..., meshcat=...)`` adds a publisher fed
by the logged signals, and its poses follow the simulated load."""

from __future__ import annotations

import numpy as np
import pytest

from sgo_drake import Scenario, SgoParams, build_descent, build_mission, simulate
from sgo_drake.visualization.rig import start_meshcat


@pytest.fixture(scope="module")
def meshcat():
    return start_meshcat()


@pytest.mark.parametrize("build, phase, t_final", [(build_mission, "mission", 0.4),
                                                    (build_descent, "descent", 0.2)])
def test_the_builders_pose_the_rig_live_from_the_logged_signals(meshcat, build, phase,
                                                                t_final):
    params = SgoParams()
    plant = "full"
    loop = build(params, Scenario(target="moon", t_final=t_final), "pdtrc", plant,
                 meshcat=meshcat)
    publisher = loop.diagram.GetSubsystemByName("rig_meshcat_publisher")
    result = simulate(loop)
    poses = publisher.poses
    assert len(poses) == pytest.approx(t_final * 32 + 1, abs=2)  # 32 Hz publishing
    for pose in poses[1:]:
        k = int(np.argmin(np.abs(result.t - pose["t"])))
        assert pose["x2"] == pytest.approx(result["x2"][k], abs=2e-3)


def test_without_meshcat_the_loop_has_no_publisher():
    loop = build_descent(SgoParams(), Scenario(target="moon", t_final=0.1), "pdtrc", "reduced")
    names = [s.get_name() for s in loop.diagram.GetSystems()]
    assert "rig_meshcat_publisher" not in names and "signal_logger" in names
