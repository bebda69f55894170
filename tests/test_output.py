"""sgo_drake.output: atomic folders and files with umask-following modes; the JSON rule."""

import json
import math
import os
import stat

import numpy as np
import pytest

from sgo_drake.output import (OutputExistsError, atomic_output_dir, atomic_write_bytes,
                              atomic_write_text, dumps_json, from_json_value, json_value)


@pytest.fixture(params=[0o022, 0o027], ids=["umask022", "umask027"])
def umask(request):
    old = os.umask(request.param)
    try:
        yield request.param
    finally:
        os.umask(old)


def mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def test_atomic_output_dir_folders_and_files_follow_the_umask(tmp_path, umask):
    out = tmp_path / "new" / "run"
    with atomic_output_dir(out) as tmp:
        (tmp / "metrics.json").write_text("{}\n")
        (tmp / "runs" / "a").mkdir(parents=True)
        (tmp / "runs" / "a" / "signals.csv").write_text("t\n0\n")
    assert mode(out) == 0o777 & ~umask
    assert mode(out.parent) == 0o777 & ~umask
    assert mode(out / "runs") == mode(out / "runs" / "a") == 0o777 & ~umask
    assert mode(out / "metrics.json") == mode(out / "runs" / "a" / "signals.csv") == \
        0o666 & ~umask
    assert [p.name for p in tmp_path.joinpath("new").iterdir()] == ["run"]  # no temporaries


def test_atomic_write_follows_the_umask_also_when_replacing(tmp_path, umask):
    out = tmp_path / "sub" / "diagram.svg"
    assert atomic_write_bytes(out, b"<svg/>") == out
    assert out.read_bytes() == b"<svg/>"
    assert mode(out) == 0o666 & ~umask and mode(out.parent) == 0o777 & ~umask
    os.chmod(out, 0o600)
    atomic_write_text(out, "<svg></svg>", force=True)
    assert out.read_text() == "<svg></svg>" and mode(out) == 0o666 & ~umask
    assert [p.name for p in out.parent.iterdir()] == ["diagram.svg"]


def test_atomic_write_refuses_an_existing_file_without_force(tmp_path):
    out = tmp_path / "f.txt"
    out.write_text("old")
    with pytest.raises(OutputExistsError, match=r"f\.txt exists: .*--force"):
        atomic_write_text(out, "new")
    assert out.read_text() == "old"
    with pytest.raises(OutputExistsError, match="is a folder"):
        atomic_write_text(tmp_path, "new", force=True)
    assert [p.name for p in tmp_path.iterdir()] == ["f.txt"]


def test_atomic_write_leaves_nothing_when_writing_fails(tmp_path):
    out = tmp_path / "f.txt"
    with pytest.raises(TypeError):
        atomic_write_bytes(out, "not bytes")
    assert list(tmp_path.iterdir()) == []


def test_atomic_output_dir_failure_keeps_the_old_folder(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "old.txt").write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_output_dir(out, force=True) as tmp:
            (tmp / "new.txt").write_text("new")
            raise RuntimeError("boom")
    assert [p.name for p in tmp_path.iterdir()] == ["run"]
    assert [p.name for p in out.iterdir()] == ["old.txt"]


@pytest.mark.parametrize("value, encoded", [
    (1.5, 1.5), (0, 0), (True, True), (None, None), ("inf", "inf"), (math.inf, "inf"),
    (-math.inf, "-inf"), (math.nan, None), (np.float64(2.0), 2.0), (np.float32(np.inf), "inf"),
    (np.int64(3), 3), (np.bool_(False), False), (np.float64(np.nan), None),
    (np.array([1.0, np.inf, np.nan]), [1.0, "inf", None]),
    ({"a": (1, -np.inf), "b": {"c": np.nan}}, {"a": [1, "-inf"], "b": {"c": None}}),
])
def test_json_value_numbers_inf_as_strings_nan_as_null(value, encoded):
    got = json_value(value)
    assert got == encoded and type(got) is type(encoded)


def test_dumps_json_round_trip_keeps_inf_and_nan_apart():
    doc = {"gm": math.inf, "pm": 45.0, "w_pc": math.nan, "low": -math.inf,
           "n": np.int32(7), "info": {"notes": ["x"], "dt": np.float64(0.0)}}
    text = dumps_json(doc)
    assert "NaN" not in text and "Infinity" not in text
    back = json.loads(text)
    assert back == {"gm": "inf", "pm": 45.0, "w_pc": None, "low": "-inf", "n": 7,
                    "info": {"notes": ["x"], "dt": 0.0}}
    assert from_json_value(back["gm"]) == math.inf
    assert from_json_value(back["low"]) == -math.inf
    assert math.isnan(from_json_value(back["w_pc"]))
    assert from_json_value(back["pm"]) == 45.0
    assert json.loads(dumps_json(back)) == back  # stable


def test_cli_and_reproduce_json_safe_follow_the_rule():
    import importlib

    cli = importlib.import_module("sgo_drake.cli")
    reproduce = importlib.import_module("sgo_drake.reproduction")  # the module, not the function
    for f in (cli._json_safe, reproduce._json_safe):
        assert f(math.inf) == "inf" and f(-math.inf) == "-inf"
        assert f(math.nan) is None and f(np.float64(1.25)) == 1.25 and f(3) == 3
