"""docs/model.md stays in step with the code: readings, parameter table, citations."""

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MODEL_MD = ROOT / "docs" / "model.md"
TABLE_SCRIPT = ROOT / "docs" / "make_parameter_table.py"

#: A reading label as the code cites it (the same pattern as `grep -E "R-[0-9]+"`).
READING = re.compile(r"R-(\d+)")
#: A heading of docs/model.md that documents a reading.
READING_HEADING = re.compile(r"^#{2,6}\s+R-(\d+)\b", re.MULTILINE)
#: The private notes the code used to cite.
OLD_CITATION = re.compile(r"model[ -]notes", re.IGNORECASE)


def _text_files(folder: Path, suffixes):
    for path in sorted(folder.rglob("*")):
        if path.is_file() and path.suffix in suffixes and "__pycache__" not in path.parts:
            yield path


def _cited_readings() -> dict:
    """Reading number -> the files that cite it, over the code, tests, notebooks, README."""
    sources = [*_text_files(ROOT / "sgo_drake", {".py"}),
               *_text_files(ROOT / "tests", {".py"}),
               *_text_files(ROOT / "notebooks", {".ipynb"}),
               ROOT / "README.md"]
    cited: dict = {}
    for path in sources:
        if not path.is_file():
            continue
        for number in READING.findall(path.read_text(encoding="utf-8")):
            cited.setdefault(int(number), set()).add(str(path.relative_to(ROOT)))
    return cited


def _table_module():
    spec = importlib.util.spec_from_file_location("make_parameter_table", TABLE_SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def model_md() -> str:
    return MODEL_MD.read_text(encoding="utf-8")


def test_the_code_cites_readings_at_all():
    # guards the test below against a pattern that silently matches nothing
    assert len(_cited_readings()) >= 10


def test_every_cited_reading_has_a_heading_in_model_md(model_md):
    documented = {int(n) for n in READING_HEADING.findall(model_md)}
    missing = {n: sorted(files) for n, files in _cited_readings().items()
               if n not in documented}
    assert not missing, f"R-n cited but without a '### R-n: ...' heading in docs/model.md: " \
                        f"{missing}"


def test_each_reading_heading_appears_once(model_md):
    numbers = [int(n) for n in READING_HEADING.findall(model_md)]
    assert len(numbers) == len(set(numbers)), sorted(numbers)


def test_parameter_table_in_model_md_matches_the_defaults(model_md):
    tables = _table_module()
    assert model_md.count(tables.START_MARKER) == 1
    assert model_md.count(tables.END_MARKER) == 1
    in_doc = tables.block_in(model_md)
    generated = tables.markdown_tables().strip()
    assert in_doc == generated, (
        "docs/model.md's parameter table is out of date: run "
        "`python docs/make_parameter_table.py --write`")


def test_parameter_table_has_a_row_per_field_and_the_derived_quantities():
    from sgo_drake.params import Scenario, SgoParams, parameter_table

    tables = _table_module()
    text = tables.markdown_tables()
    for row in parameter_table(SgoParams()) + parameter_table(Scenario(), "scenario."):
        assert f"| `{row['key']}` |" in text, row["key"]
    for name in ("J", "J_L", "F_s = F_r", "u0", "K_a", "K_b", "K_c"):
        assert f"| `{name}` |" in text, name


def test_the_table_follows_a_changed_default():
    import dataclasses

    from sgo_drake.params import SgoParams

    tables = _table_module()
    changed = dataclasses.replace(SgoParams(), rig=dataclasses.replace(SgoParams().rig,
                                                                       m_l=50.0))
    assert tables.markdown_tables(changed) != tables.markdown_tables()
    assert "| `rig.m_l` | 50 |" in tables.parameter_table_markdown(changed)


def test_no_code_or_test_cites_the_private_notes():
    this = Path(__file__).resolve()
    offenders = []
    for folder in (ROOT / "sgo_drake", ROOT / "tests"):
        for path in sorted(folder.rglob("*")):
            if not path.is_file() or path.resolve() == this or "__pycache__" in path.parts:
                continue
            try:
                text = path.read_text(encoding="utf-8")
            except UnicodeDecodeError:
                continue  # binary files
            for i, line in enumerate(text.splitlines(), 1):
                if OLD_CITATION.search(line):
                    offenders.append(f"{path.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not offenders, "cite docs/model.md instead:\n" + "\n".join(offenders)


def test_section_citations_point_at_existing_sections(model_md):
    """Every "docs/model.md section N[.M]" in the code and tests names a heading."""
    headings = set(re.findall(r"^#{2,3}\s+(\d+(?:\.\d+)?)[.\s]", model_md, re.MULTILINE))
    cite = re.compile(r"docs/model\.md,?\s+section\s+(\d+(?:\.\d+)?)", re.IGNORECASE)
    bad = []
    for folder in (ROOT / "sgo_drake", ROOT / "tests"):
        for path in _text_files(folder, {".py"}):
            text = path.read_text(encoding="utf-8")
            for number in cite.findall(re.sub(r"\s+", " ", text)):
                if number not in headings:
                    bad.append(f"{path.relative_to(ROOT)}: section {number}")
    assert not bad, bad
