"""The README's API example runs verbatim, and the numbers its comments quote are what it
computes."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def _api_example() -> str:
    text = README.read_text()
    section = text.split("## API example", 1)[1]
    match = re.search(r"```python\n(.*?)```", section, re.S)
    assert match, "README has no python block under '## API example'"
    return match.group(1)


def test_the_api_example_uses_only_the_flat_api():
    imports = re.findall(r"^\s*from (\S+) import", _api_example(), re.M)
    assert imports and set(imports) == {"sgo_drake"}, imports


@pytest.mark.slow
def test_the_api_example_runs_verbatim_and_prints_what_its_comments_say(tmp_path, capsys):
    code = _api_example()
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        namespace = {"__name__": "__readme__"}
        exec(compile(code, str(README), "exec"), namespace)
    finally:
        os.chdir(cwd)
    assert (tmp_path / "descent.png").stat().st_size > 10_000
    # the poles quoted in the comment
    quoted = re.search(r"print\(model\.poles\(\)\)\s*#\s*\[([^\]]*)\]", code).group(1)
    quoted = sorted(float(v) for v in quoted.split(",")[:3])
    poles = sorted(np.real(namespace["model"].poles()))
    assert poles == pytest.approx(quoted, abs=0.1)
    # the margins quoted in the comment
    analysis = namespace["analysis"]
    assert analysis.margins["phase_margin_deg"] == pytest.approx(90.0, abs=0.1)
    assert namespace["metrics"]["force_error_max_after_Tp"] < 1.0
