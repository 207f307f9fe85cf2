"""The local observation's table, rendered from ``etc_marl.core.observation`` (FIELDS, SLICES, MEANINGS).

``FIELDS`` (names and widths) and ``SLICES`` (positions) are the layout and ``MEANINGS`` a meaning per field;
:func:`observation_table` renders the three as the Markdown table of docs/ENVIRONMENT.md
(``tests/test_docs_observation.py`` checks that the two agree). The env docstrings point here rather than
copying the table.
"""

from __future__ import annotations

from etc_marl.core.observation import FIELDS, HISTORY_FIELDS, HISTORY_MEANINGS, MEANINGS, OBS_DIM, SLICES

__all__ = ["MEANINGS", "history_table", "observation_table", "slice_text"]


def slice_text(name: str) -> str:
    """``0:3`` for a vector field, ``18`` for a scalar one."""
    s = SLICES[name]
    return str(s.start) if s.stop - s.start == 1 else f"{s.start}:{s.stop}"


def observation_table() -> str:
    """The observation table (Markdown): slice, field, meaning, one row per field of FIELDS (OBS_DIM
    entries in all)."""
    rows = ["| slice | field | meaning |", "|---|---|---|"]
    rows += [f"| {slice_text(name)} | `{name}` | {MEANINGS[name]} |" for name, _ in FIELDS]
    return "\n".join(rows)


def history_table() -> str:
    """The table of layout 3's appended fields (D64; scalars from OBS_DIM on), as docs/ENVIRONMENT.md shows it."""
    rows = ["| slice | history field | meaning |", "|---|---|---|"]
    o = OBS_DIM
    for name, w in HISTORY_FIELDS:
        rows.append(f"| {o if w == 1 else f'{o}:{o + w}'} | `{name}` | {HISTORY_MEANINGS[name]} |")
        o += w
    return "\n".join(rows)
