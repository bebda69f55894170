"""Markdown tables of the default parameters and the derived quantities (docs/model.md §10).

Generated from the code's own metadata (:func:`sgo_drake.params.parameter_table`) and
functions, so the document cannot drift from the defaults: ``tests/test_docs.py`` compares
the block between the markers in ``docs/model.md`` with :func:`markdown_tables`.

Usage::

    python docs/make_parameter_table.py            # print the block
    python docs/make_parameter_table.py --write    # replace it in docs/model.md
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

START_MARKER = "<!-- parameter-table:start -->"
END_MARKER = "<!-- parameter-table:end -->"
MODEL_MD = Path(__file__).resolve().parent / "model.md"

#: Drop height of the reference numbers (the paper's h = 1 m).
DROP_HEIGHT = 1.0


def _cell(text) -> str:
    """Text safe inside a Markdown table cell."""
    return str(text).replace("|", "\\|").replace("\n", " ")


def _value(value) -> str:
    if isinstance(value, bool) or isinstance(value, str):
        return f"`{value}`"
    if isinstance(value, float):
        return f"{value:.10g}"
    return str(value)


def parameter_table_markdown(params=None, scenario=None) -> str:
    """One row per parameter field of ``SgoParams`` then ``Scenario`` (prefix ``scenario.``):
    key, default, unit, source, meaning."""
    from sgo_drake.params import Scenario, SgoParams, parameter_table

    params = SgoParams() if params is None else params
    scenario = Scenario() if scenario is None else scenario
    rows = parameter_table(params) + parameter_table(scenario, prefix="scenario.")
    lines = ["| key | default | unit | source | meaning |",
             "|---|---|---|---|---|"]
    for row in rows:
        lines.append(f"| `{row['key']}` | {_value(row['value'])} | {_cell(row['unit'])} | "
                     f"{_cell(row['source'])} | {_cell(row['doc'])} |")
    return "\n".join(lines)


def _fmt(x: float) -> str:
    return f"{x:.5g}"


def derived_rows(params=None) -> list:
    """(quantity, formula, moon value, mars value, unit) of the derived quantities."""
    from sgo_drake.params import GRAVITY_TARGETS, Scenario, SgoParams, operating_point
    from sgo_drake.systems.pdt_descent_controller import boundary_layer_gain, closed_loop_pole
    from sgo_drake.systems.pdt_landing_pam_controller import landing_gain, static_sag
    from sgo_drake.systems.pdt_observer import linear_gain

    p = SgoParams() if params is None else params
    rig = p.rig
    targets = [t for t in ("moon", "mars") if t in GRAVITY_TARGETS]
    a_r = {t: Scenario(target=t).a_r for t in targets}
    op = {t: operating_point(p, a_r[t]) for t in targets}

    def same(name, formula, value, unit):
        return (name, formula, *[_fmt(value)] * len(targets), unit)

    def per(name, formula, fn, unit):
        return (name, formula, *[_fmt(fn(t)) for t in targets], unit)

    h = DROP_HEIGHT
    return [
        same("M", "m_l + m_s", rig.M, "kg"),
        same("J_L", "(J_r + J_m) n^2 + (m_c + m_p) r R", rig.J_L, "kg m^2"),
        same("J", "J_L + M r R", rig.J, "kg m^2"),
        same("tau_w", "(m_c + m_p) g r if include_cable_weight else 0",
             rig.drum_weight_torque, "N m"),
        per("a_r", "(1/6 Moon, 0.38 Mars) * 9.8", lambda t: a_r[t], "m/s^2"),
        per("F_s = F_r", "M (g - a_r)", lambda t: op[t].F_s, "N"),
        same("K_c", "f2 + k12 x_p0 + k22 x_p0^2", op[targets[0]].K_c, "N/bar"),
        per("u0", "(F_s - f1 - k11 x_p0 - k21 x_p0^2) / K_c", lambda t: op[t].u0, "bar"),
        per("K_a", "(k11 + k12 u0) + 2 (k21 + k22 u0) x_p0", lambda t: op[t].K_a, "N/m"),
        per("K_b", "b11 + b12 u0", lambda t: op[t].K_b, "N s/m"),
        per("x2_star", "-M a_r / k_l (static sag)",
            lambda t: static_sag(rig, p.support, a_r[t]), "m"),
        per("t_td", f"sqrt(2 h / a_r), h = {h:g} m (descent duration)",
            lambda t: math.sqrt(2 * h / a_r[t]), "s"),
        per("v_td", f"sqrt(2 a_r h), h = {h:g} m (touchdown speed)",
            lambda t: math.sqrt(2 * a_r[t] * h), "m/s"),
        same("G", "pi / (2 delta_o T_o) (1/eps_o + eps_o)", p.observer.gain, "N m/s"),
        same("p_o", "G / eps_o (observer pole near e = 0, literal gain)",
             linear_gain(p.observer), "1/s"),
        same("c_p", "pi / (delta T_p sqrt(alpha beta))", p.descent.c_p, "1/s"),
        same("K_bl", "c_p (alpha lam^(1-delta/2) eta_bl^-delta "
             "+ beta lam^(1+delta/2) eta_bl^delta) + k / eta_bl",
             boundary_layer_gain(rig, p.descent), "N m s/rad"),
        same("p_bl", "-(K_bl + c_r) / J (descent closed-loop pole, reduced model)",
             closed_loop_pole(rig, p.descent), "1/s"),
        same("c_L", "pi / (eta_L T_d sqrt(alpha beta))", landing_gain(p.landing), "1/s"),
    ]


def derived_table_markdown(params=None) -> str:
    """The derived quantities with their formulas, for the Moon and Mars targets."""
    lines = ["| quantity | formula | Moon | Mars | unit |",
             "|---|---|---|---|---|"]
    for name, formula, moon, mars, unit in derived_rows(params):
        lines.append(f"| `{name}` | `{_cell(formula)}` | {moon} | {mars} | {unit} |")
    return "\n".join(lines)


def markdown_tables(params=None) -> str:
    """The whole generated block (without the markers)."""
    return "\n".join([
        "Generated by `python docs/make_parameter_table.py` from `sgo_drake.params`; do not "
        "edit by hand.",
        "",
        "#### Parameters (`SgoParams()` and `Scenario()` defaults)",
        "",
        parameter_table_markdown(params),
        "",
        "#### Derived quantities (defaults)",
        "",
        derived_table_markdown(params),
    ])


def block_in(text: str) -> str:
    """The text between the markers of ``text`` (stripped); ValueError without markers."""
    start, end = text.find(START_MARKER), text.find(END_MARKER)
    if start < 0 or end < start:
        raise ValueError(f"no {START_MARKER} ... {END_MARKER} block found")
    return text[start + len(START_MARKER):end].strip()


def replace_block(text: str, block: str) -> str:
    """``text`` with the block between the markers replaced by ``block``."""
    block_in(text)  # checks the markers
    start = text.find(START_MARKER) + len(START_MARKER)
    end = text.find(END_MARKER)
    return text[:start] + "\n" + block + "\n" + text[end:]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true",
                        help=f"replace the block in {MODEL_MD} instead of printing it")
    args = parser.parse_args(argv)
    block = markdown_tables()
    if args.write:
        MODEL_MD.write_text(replace_block(MODEL_MD.read_text(), block))
    else:
        print(block)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
