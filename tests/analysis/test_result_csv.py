"""SimulationResult's signals.csv: written and read back exactly; bad files named."""

import re

import numpy as np
import pytest

from sgo_drake.analysis.simulate import SimulationResult


def _result():
    t = np.linspace(0.0, 0.3, 4)
    return SimulationResult({"t": t, "F_p": 367.5 + np.sin(7.0 * t) / 3.0,
                             "phase": np.array([0.0, 0.0, 1.0, 1.0])},
                            {"t": "s", "F_p": "N"}, {"controller": "pdtrc"})


def test_read_csv_gives_back_every_value_bit_for_bit(tmp_path):
    written = _result()
    written.write_csv(tmp_path / "signals.csv")
    back = SimulationResult.read_csv(tmp_path / "signals.csv", {"target": "moon"})
    assert back.names == written.names
    for name in written.names:
        assert back[name].tobytes() == written[name].tobytes()
    assert back.units == {"t": "s", "F_p": "N"}  # "phase [-]" has no unit
    assert back.info == {"target": "moon"}


@pytest.mark.parametrize("text, message", [
    ("", "is empty: expected a header row"),
    ("F_p [N]\n1.0\n", "has no column 't [s]'"),
    ("t [s],F_p [N]\n0.0,1.0\n0.1\n", "has a row that is not 2 numbers"),
    ("t [s],F_p [N]\n0.0,abc\n", "has a row that is not 2 numbers"),
])
def test_a_bad_signals_csv_is_refused_naming_the_file(tmp_path, text, message):
    path = tmp_path / "signals.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=re.escape(message)) as info:
        SimulationResult.read_csv(path)
    assert str(path) in str(info.value)


def test_an_animation_needs_two_rows(tmp_path):
    from sgo_drake.visualization import read_signals_csv

    (tmp_path / "signals.csv").write_text("t [s],x2 [m]\n0.0,1.0\n")
    with pytest.raises(ValueError, match="has 1 data rows: an animation needs at least 2"):
        read_signals_csv(tmp_path / "signals.csv")
