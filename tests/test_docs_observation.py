"""The observation table has one source: ``etc_marl.core.observation.FIELDS`` (names, widths), ``SLICES``
(positions) and ``etc_marl.envs.fields.MEANINGS``. docs/ENVIRONMENT.md holds a rendering of them that must
match exactly; the env docstrings point to them instead of copying the table and use Gymnasium's sections.
"""

import importlib
import re
from pathlib import Path

import pytest

from etc_marl.core.observation import FIELDS, OBS_DIM, SLICES
from etc_marl.envs.fields import MEANINGS, observation_table

DOC = Path(__file__).resolve().parents[1] / "docs" / "ENVIRONMENT.md"
HEADER = "| slice | field | meaning |"
SECTIONS = (
    "Description",
    "Action Space",
    "Observation Space",
    "Rewards",
    "Starting State",
    "Episode End",
    "Arguments",
    "Version History",
)


def doc_table() -> list[str]:
    """The rows of the observation table of docs/ENVIRONMENT.md (header and rule included)."""
    lines = DOC.read_text(encoding="utf-8").splitlines()
    assert lines.count(HEADER) == 1, "docs/ENVIRONMENT.md must hold exactly one observation table"
    start = lines.index(HEADER)
    rows = []
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        rows.append(line)
    return rows


def parse(rows: list[str]) -> list[tuple[str, str, str]]:
    out = []
    for row in rows[2:]:
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert len(cells) == 3, row
        out.append((cells[0], cells[1].strip("`"), cells[2]))
    return out


def test_meanings_name_exactly_the_fields_in_order():
    assert list(MEANINGS) == [name for name, _ in FIELDS]
    assert all(MEANINGS[name].strip() for name in MEANINGS)


def test_doc_table_names_and_slices_are_those_of_FIELDS():
    rows = parse(doc_table())
    assert [name for _, name, _ in rows] == [name for name, _ in FIELDS]
    for text, name, _ in rows:
        start, _, stop = text.partition(":")
        s = SLICES[name]
        assert (int(start), int(stop) if stop else int(start) + 1) == (s.start, s.stop), (name, text)
    widths = [int(t.partition(":")[2] or int(t) + 1) - int(t.partition(":")[0]) for t, _, _ in rows]
    assert widths == [w for _, w in FIELDS] and sum(widths) == OBS_DIM


def test_doc_table_is_the_rendering_of_the_one_source():
    assert doc_table() == observation_table().splitlines()
    assert [m for _, _, m in parse(doc_table())] == list(MEANINGS.values())


@pytest.mark.parametrize("module", ["etc_marl.envs.formation_v0", "etc_marl.envs.gym_env", "etc_marl.envs.sb3"])
def test_env_docstrings_have_gymnasiums_sections_and_point_to_the_fields(module):
    if module.endswith("sb3"):
        pytest.importorskip("stable_baselines3")
    doc = importlib.import_module(module).__doc__
    headings = re.findall(r"^## (.+)$", doc, flags=re.M)
    assert headings == list(SECTIONS), headings
    assert "FIELDS" in doc and "MEANINGS" in doc
    # no copy of the table: no row of slices, and not the fields' meanings one after the other
    assert not re.search(r"^\|\s*\d+(:\d+)?\s*\|", doc, flags=re.M)
    assert sum(MEANINGS[name] in doc for name in MEANINGS) <= 1


def test_doc_history_table_is_the_rendered_one():
    """Layout 3's table (D64) in docs/ENVIRONMENT.md is what etc_marl.envs.fields.history_table() renders."""
    from etc_marl.envs.fields import history_table

    assert history_table() in DOC.read_text(encoding="utf-8")
