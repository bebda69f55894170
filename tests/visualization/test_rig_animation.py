"""The Meshcat rig view: pose table against the signals, what Meshcat was given, the HTML,
``sgo-drake animate``, and (with Debian's chromium) that the page renders from disk."""

from __future__ import annotations

import base64
import re
import shutil
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from sgo_drake import Scenario, SgoParams, simulate
from sgo_drake.cli import main
from sgo_drake.diagrams.mission import build_mission
from sgo_drake.scenarios import RunConfig, dump_run_config
from sgo_drake.visualization.rig import (ERROR_THRESHOLD, PATHS, STROKE_SCALE, RigGeometry,
                                         animate_run, pose_table, render_html, run_from_folder,
                                         run_from_result)

SCENARIO = Scenario(target="moon", t_final=1.4)
TIMES = (0.0, 0.25, 0.5, 1.0, 1.125, 1.25, 1.375)  # frame times at 64 fps


@pytest.fixture(scope="module")
def mission():
    params = SgoParams()
    result = simulate(build_mission(params, SCENARIO, "pdtrc", "full"))
    return params, result


@pytest.fixture(scope="module")
def animated(mission):
    params, result = mission
    run = run_from_result(result, params, phase="mission")
    meshcat, table = animate_run(run)
    return run, meshcat, table


@pytest.fixture(scope="module")
def run_dir(mission, tmp_path_factory):
    params, result = mission
    folder = tmp_path_factory.mktemp("mission_run")
    result.write_csv(folder / "signals.csv")
    config = RunConfig(scenario_name="mission-moon", controller="pdtrc", plant="full",
                       scenario=SCENARIO, params=params)
    (folder / "params.yaml").write_text(dump_run_config(config))
    return folder


def _sig(result, name, t):
    return float(np.interp(t, result.t, result[name]))


def _frame(table, t):
    i = int(round(t * table.fps))
    assert table["t"][i] == pytest.approx(t, abs=1e-12)
    return i


def test_import_sgo_drake_does_not_import_visualization():
    code = ("import sys, sgo_drake\n"
            "[getattr(sgo_drake, n) for n in sgo_drake.__all__]\n"
            "bad = [m for m in sys.modules if m.startswith('sgo_drake.visualization')]\n"
            "assert not bad, bad\n")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_pose_table_follows_the_signals(mission, animated):
    params, result = mission
    _, _, table = animated
    g = table.geometry
    assert g.R == params.rig.R and g.x_p0 == params.pam.x_p0
    assert len(table) == int(1.399 * 64) + 1
    for t in TIMES:
        i = _frame(table, t)
        x2, x_p = _sig(result, "x2", t), _sig(result, "x_p", t)
        assert table["x2"][i] == pytest.approx(x2, abs=1e-12)
        assert table["x_p"][i] == pytest.approx(x_p, abs=1e-12)
        c = max(0.0, -x2)
        assert table["compression"][i] == pytest.approx(c, abs=1e-12)
        # drawn: 1:1 above the support, stroke_scale in compression and for the PAM
        offset = x2 if x2 >= 0 else STROKE_SCALE * x2
        assert table["load_bottom_z"][i] == pytest.approx(g.support_height + offset, abs=1e-12)
        assert table["support_z"][i] == pytest.approx(g.support_height - STROKE_SCALE * c,
                                                      abs=1e-12)
        drawn = g.x_p0 + STROKE_SCALE * (x_p - g.x_p0)
        assert table["pam_drawn_length"][i] == pytest.approx(drawn, abs=1e-12)
        assert table["pam_top_z"][i] - table["pam_bottom_z"][i] == pytest.approx(drawn)
        assert table["pam_top_z"][i] + table["cable_length"][i] == \
            pytest.approx(table.drum_center_z)
        err = abs(_sig(result, "F_p", t) - _sig(result, "F_s", t))
        assert table["force_error"][i] == pytest.approx(err, abs=1e-9)
        assert bool(table["error_bad"][i]) == (err >= ERROR_THRESHOLD)
    # the load rests on the support top when it touches: load bottom = drawn support top
    touching = table["x2"] < 0
    assert touching.any()
    np.testing.assert_allclose(table["load_bottom_z"][touching],
                               table["support_z"][touching], atol=1e-12)
    # the drop is drawn 1:1 (1 m) and the compression visibly (tens of mm x 5)
    assert table["load_bottom_z"][0] - g.support_height == pytest.approx(1.0)
    assert g.support_height - table["support_z"].min() > 0.1
    # touchdown from the phase signal (the supervisor's witness at about 1.107 s)
    t_td = float(result.t[np.argmax(result["phase"] >= 0.5)])
    assert 1.0 < t_td < 1.2
    np.testing.assert_array_equal(table["landing"], table["t"] >= t_td - 1e-12)


def _unpack_floats(blob: bytes, key: bytes, n: int) -> list:
    """``n`` msgpack float64s after ``key`` and an array header in ``blob``."""
    i = blob.index(key) + len(key)
    i += 3 if blob[i] == 0xDC else 1  # array16 or fixarray header
    values = []
    for _ in range(n):
        assert blob[i] == 0xCB
        values.append(struct.unpack(">d", blob[i + 1:i + 9])[0])
        i += 9
    return values


def test_meshcat_holds_the_last_set_pose(animated):
    """Read back what was set (frame 0: the rig's pose before the animation plays)."""
    _, meshcat, table = animated
    packed = meshcat._GetPackedTransform(PATHS["load"])
    matrix = _unpack_floats(packed, b"matrix", 16)  # column-major: translation at 12..14
    assert matrix[14] == pytest.approx(table["load_center_z"][0])
    scale = _unpack_floats(meshcat._GetPackedProperty(PATHS["pam"], "scale"), b"value", 3)
    assert scale == pytest.approx([1.0, 1.0, table["pam_drawn_length"][0]])
    scale = _unpack_floats(meshcat._GetPackedProperty(PATHS["support"], "scale"), b"value", 3)
    assert scale == pytest.approx([1.0, 1.0, table.geometry.support_height])


def _animation_blob(html: str) -> bytes:
    for b64 in re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html):
        blob = base64.b64decode(b64)
        if b"set_animation" in blob:
            return blob
    raise AssertionError("no set_animation command in the HTML")


def test_animation_was_given_every_frame(animated):
    _, meshcat, table = animated
    n = len(table)
    assert table.calls, "add_animation recorded no calls"
    for (path, prop), count in table.calls.items():
        assert count == n, (path, prop)
    for path in ("load", "pam", "cable", "drum", "support"):
        assert (PATHS[path], "transform") in table.calls
    for path in ("pam", "cable", "support"):
        assert (PATHS[path], "scale") in table.calls
    for path in ("load_ok", "load_bad", "lamp"):
        assert (PATHS[path], "visible") in table.calls
    blob = _animation_blob(meshcat.StaticHtml())
    # a transform is two tracks (position, quaternion), a property one; one key per frame
    tracks = sum(2 if prop == "transform" else 1 for _, prop in table.calls)
    assert blob.count(b"\xa4time") == tracks * n
    assert PATHS["load_bad"].encode() in blob and b"scale" in blob


def test_html_is_self_contained(animated):
    _, meshcat, table = animated
    html = render_html(meshcat, table)
    assert len(html) > 1_000_000  # the viewer's JavaScript and the scene, about 2.3 MB
    assert 'id="sgo-legend"' in html and "|F_p - F_s|" in html
    assert "http://" not in html.split('id="embedded-json"')[0][-2000:]
    assert html.count("viewer.handle_command_bytearray") > 10  # the scene's commands


def test_animate_command(run_dir, tmp_path, capsys):
    out = tmp_path / "rig.html"
    assert main(["animate", str(run_dir), "--out", str(out)]) == 0
    assert out.stat().st_size > 1_000_000
    assert "mission run" in capsys.readouterr().out
    before = out.read_bytes()
    assert main(["animate", str(run_dir), "--out", str(out)]) == 2  # exists, no --force
    assert "--force" in capsys.readouterr().err
    assert out.read_bytes() == before
    assert main(["animate", str(run_dir), "--out", str(out), "--force", "--fps", "20"]) == 0
    # the run folder round trip gives the same table as the result
    table = pose_table(run_from_folder(run_dir))
    assert table.phase_kind == "mission" and table.geometry == RigGeometry()


def test_animate_errors(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["animate", str(empty), "--out", str(tmp_path / "a.html")]) == 2
    err = capsys.readouterr().err.strip()
    assert "no signals.csv" in err and len(err.splitlines()) == 1
    assert main(["animate", str(tmp_path / "missing"), "--out", str(tmp_path / "a.html")]) == 2
    assert not (tmp_path / "a.html").exists()
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "signals.csv").write_text("t [s],x2 [m]\n0.0,1.0\n")
    assert main(["animate", str(bad), "--out", str(tmp_path / "b.html")]) == 2
    assert "at least 2" in capsys.readouterr().err


@pytest.mark.slow
def test_descent_only_run_animates(tmp_path, capsys):
    """A descent-only run (reduced plant: no x_p, no F_s, no phase): x_p = x_p0 + x1 - x2,
    the colour from |F_p - F_ref|, never touched down."""
    run = tmp_path / "descent"
    assert main(["simulate", "descent-moon", "--t-final", "0.3", "--out", str(run)]) == 0
    out = tmp_path / "d.html"
    assert main(["animate", str(run), "--out", str(out)]) == 0
    assert "descent run" in capsys.readouterr().out
    table = pose_table(run_from_folder(run))
    assert table.error_label == "|F_p - F_ref|" and not table["landing"].any()
    np.testing.assert_allclose(table["x_p"], 0.25 + table["x1"] - table["x2"])
    assert "descent-only run" in out.read_text()


# ----------------------------------------------------------------------------------------
# The page in a real browser


def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def screenshot(html: Path, png: Path, budget_ms: int = 10000, attempts: int = 3,
               timeout: float = 60.0) -> None:
    """Open ``html`` from disk in headless chromium (software WebGL) and save a PNG.

    A shot takes 2-5 s here; about one in twenty-odd chromium starts under load never
    exits, so a start that outlives ``timeout`` is killed with its whole process group
    (renderer and GPU processes included) and tried again, up to ``attempts`` times."""
    import os
    import signal

    browser = _chromium()
    for attempt in range(1, attempts + 1):
        with tempfile.TemporaryDirectory() as profile:
            proc = subprocess.Popen(
                [browser, "--headless", "--no-sandbox", "--disable-gpu",
                 "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                 "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run", f"--user-data-dir={profile}",
                 "--window-size=1024,768", f"--virtual-time-budget={budget_ms}",
                 f"--screenshot={png}", html.resolve().as_uri()],
                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
            try:
                _, err = proc.communicate(timeout=timeout)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.stderr.close()  # not communicate(): a stray child may hold the pipe
                proc.wait()
                continue
            assert proc.returncode == 0, err.decode(errors="replace")[-2000:]
            return
    raise AssertionError(f"chromium did not exit within {timeout:g} s in {attempts} tries")


@pytest.mark.slow
def test_page_renders_in_headless_chromium(animated, tmp_path):
    if _chromium() is None:
        pytest.skip("chromium is not installed (apt-get install chromium)")
    from PIL import Image

    _, meshcat, table = animated
    html = tmp_path / "rig.html"
    html.write_text(render_html(meshcat, table))
    png = tmp_path / "rig.png"
    screenshot(html, png)
    pixels = np.asarray(Image.open(png).convert("RGB")).reshape(-1, 3)
    colours = {tuple(p) for p in pixels[::7]}
    assert len(colours) > 500, f"{len(colours)} distinct colours: a blank page?"
    # the load's green (or red) and the support's blue: WebGL drew the scene
    r, g, b = (pixels[:, k].astype(int) for k in range(3))
    green = (g > 150) & (r < 120) & (b < 120)
    red = (r > 170) & (g < 80) & (b < 80)
    blue = (b > 150) & (r < 80) & (g < 110)
    assert green.sum() + red.sum() > 500, "the load is not on the page"
    assert blue.sum() > 500, "the support is not on the page"


# ----------------------------------------------------------------------------------------
# Live: the publisher LeafSystem in a diagram


def test_live_publisher_poses_the_rig(mission, animated):
    """Replay the recorded signals through a TrajectorySource into the publisher (the
    layout of the builders' signal multiplexer) and compare with the recorded table."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from sgo_drake.visualization.live import add_rig_publisher
    from sgo_drake.visualization.rig import start_meshcat

    _, result = mission
    _, _, table = animated
    names = [n for n in result.names if n != "t"]
    values = np.vstack([result[n] for n in names])
    builder = DiagramBuilder()
    source = builder.AddSystem(TrajectorySource(
        PiecewisePolynomial.FirstOrderHold(result.t, values)))
    meshcat = start_meshcat()
    publisher = add_rig_publisher(builder, source.get_output_port(), names, meshcat,
                                  drop_height=SCENARIO.h, period=1.0 / 64)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(1.391)
    poses = publisher.poses
    assert len(poses) == len(table)  # t = 0, 1/64, ..., 1.375
    for t in TIMES:
        i = _frame(table, t)
        row = poses[i]
        assert row["t"] == pytest.approx(t)
        for key in ("x2", "x_p", "compression", "load_center_z", "support_z",
                    "pam_drawn_length", "force_error"):
            assert row[key] == pytest.approx(table[key][i], abs=1e-9), key
        assert bool(row["landing"]) == bool(table["landing"][i])
    matrix = _unpack_floats(meshcat._GetPackedTransform(PATHS["load"]), b"matrix", 16)
    assert matrix[14] == pytest.approx(poses[-1]["load_center_z"])
