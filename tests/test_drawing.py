"""`sgo-drake draw`: the format follows --out's extension; overwrite needs --force."""

import os
import shutil
import stat

import pytest

from sgo_drake.cli import main

needs_dot = pytest.mark.skipif(
    shutil.which("dot") is None,
    reason="Graphviz `dot` is not installed (apt-get install graphviz)")


@pytest.fixture
def no_build(monkeypatch):
    """Fail the test if the diagram is built (the refusals must come before building)."""
    import sgo_drake.scenarios

    def build(*args, **kwargs):
        raise AssertionError("the diagram was built")

    monkeypatch.setattr(sgo_drake.scenarios, "build", build)


@needs_dot
@pytest.mark.parametrize("ext, signature", [
    (".png", (b"\x89PNG\r\n\x1a\n",)), (".pdf", (b"%PDF",)), (".svg", (b"<svg", b"<?xml")),
    (".SVG", (b"<svg", b"<?xml"))])
def test_draw_writes_the_format_of_the_extension(tmp_path, ext, signature, capsys):
    out = tmp_path / f"diagram{ext}"
    assert main(["draw", "descent-moon", "--out", str(out)]) == 0
    assert out.read_bytes().lstrip().startswith(signature)
    assert capsys.readouterr().out.strip() == f"wrote {out}"
    assert [p.name for p in tmp_path.iterdir()] == [out.name]  # no temporaries


@pytest.mark.parametrize("name", ["diagram.jpg", "diagram.dot", "diagram"])
def test_draw_refuses_another_extension_before_building(tmp_path, name, capsys, no_build):
    out = tmp_path / name
    assert main(["draw", "descent-moon", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--out" in err[0] and ".svg, .png, .pdf" in err[0]
    suffix = os.path.splitext(name)[1]
    assert (f"extension '{suffix}'" if suffix else "no extension") in err[0]
    assert not out.exists()


def test_draw_refuses_a_negative_depth(tmp_path, capsys, no_build):
    out = tmp_path / "d.svg"
    assert main(["draw", "descent-moon", "--max-depth", "-5", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["sgo-drake draw: error: --max-depth = -5 is invalid: allowed range is "
                   "[0, inf)"]
    assert not out.exists()


def test_draw_refuses_an_existing_file_without_force(tmp_path, capsys, no_build):
    out = tmp_path / "d.svg"
    out.write_text("mine")
    assert main(["draw", "descent-moon", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(out) in err[0] and "--force" in err[0]
    assert out.read_text() == "mine"


@needs_dot
def test_draw_force_replaces_the_file_with_a_umask_mode(tmp_path):
    out = tmp_path / "d.png"
    out.write_text("mine")
    os.chmod(out, 0o600)
    old = os.umask(0o027)
    try:
        assert main(["draw", "descent-moon", "--max-depth", "0", "--out", str(out),
                     "--force"]) == 0
    finally:
        os.umask(old)
    assert out.read_bytes().startswith(b"\x89PNG")
    assert stat.S_IMODE(out.stat().st_mode) == 0o640
    assert [p.name for p in tmp_path.iterdir()] == ["d.png"]


def test_the_drawing_names_are_public():
    import sgo_drake
    from sgo_drake import drawing

    assert sgo_drake.draw_diagram is drawing.draw_diagram


@pytest.mark.parametrize("scenario", ["descent-moon", "mission-moon"])
def test_depth_1_draws_the_rig_and_the_logger_as_one_block_each_and_depth_2_opens_them(
        scenario):
    """Graphviz strings (no `dot` needed): at depth 1 the rig and the logger are boxes
    (their parts absent), at depth 2 the rig's parts and the logger's mux appear."""
    from sgo_drake.scenarios import build, resolve_run

    diagram = build(resolve_run(scenario)).diagram
    shallow, deep = (diagram.GetGraphvizString(max_depth=d) for d in (1, 2))
    assert shallow != deep
    assert "rig" in shallow and "signal_logger" in shallow
    for part in ("motor_drum", "signal_mux", "log_sink"):
        assert part not in shallow and part in deep
    top = [s.get_name() for s in diagram.GetSystems()]
    assert top[0] == "rig" and "motor_drum" not in top and "signal_mux" not in top
