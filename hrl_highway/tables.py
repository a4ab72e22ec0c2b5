"""Tables: the one formatter of every table the project prints or writes.

- :func:`layout_table` lays out cells in fixed-width columns for a terminal, split to a width, and
  :func:`format_table` formats rows of figures into it (rates as percentages): ``eval``, ``train``, ``sweep``,
  ``curves``;
- :func:`markdown_table` writes cells as a Markdown table (the report, the benchmarks), and
  :func:`markdown_from_text` turns a :func:`format_table` table into one.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any


def layout_table(table: list[list[str]], width: int | None = None, keys: int = 1) -> str:
    """Lay out a table of cells (the header first) in fixed-width columns, the first left-aligned.

    :param table: rows of cells, the header first
    :param width: the widest line allowed: a wider table is split into several, one under the other, each
        repeating the first ``keys`` columns; ``None``: one table however wide
    :param keys: the columns that name a row
    """
    widths = [max(len(line[i]) for line in table) for i in range(len(table[0]))]

    def lay(indices: list[int]) -> str:
        return "\n".join("  ".join(line[i].ljust(widths[i]) if i == 0 else line[i].rjust(widths[i]) for i in indices)
                         for line in table)

    if width is None or sum(widths) + 2 * (len(widths) - 1) <= width:
        return lay(list(range(len(widths))))
    parts, chunk = [], list(range(keys))
    for i in range(keys, len(widths)):
        if len(chunk) > keys and sum(widths[j] + 2 for j in chunk) + widths[i] > width:
            parts.append(lay(chunk))
            chunk = list(range(keys))
        chunk.append(i)
    parts.append(lay(chunk))
    return "\n\n".join(parts)


def format_table(rows: list[dict[str, Any]], columns: Sequence[str], width: int | None = None, keys: int = 1) -> str:
    """A fixed-width text table of ``rows`` (floats with 3 significant decimals, rates as percentages), split
    into tables of at most ``width`` characters per line that repeat the first ``keys`` columns (see
    :func:`layout_table`)."""
    def cell(column: str, value: Any) -> str:
        if isinstance(value, bool) or not isinstance(value, float):
            return str(value)
        if value != value:  # NaN
            return "-"
        if column.endswith("_rate") or column.endswith("_share") or column == "time_saving":
            return f"{100 * value:.0f}%"
        if column.endswith("offset_m"):
            return f"{value:.2f}"
        return f"{value:.1f}"

    table = [list(columns)] + [[cell(c, row[c]) for c in columns] for row in rows]
    return layout_table(table, width, keys)


def markdown_table(header: Sequence[Any], rows: Iterable[Sequence[Any]], align: Sequence[str] | None = None) -> list[str]:
    """The lines of a Markdown table.

    :param header: the column names
    :param rows: the rows of cells (each turned into text with ``str``)
    :param align: each column's separator (``"---"``, ``"---:"`` right-aligned); ``None``: ``"---"`` for every column
    """
    align = ["---"] * len(header) if align is None else list(align)
    if len(align) != len(header):
        raise ValueError(f"{len(align)} alignments for {len(header)} columns")
    lines = ["| " + " | ".join(str(cell) for cell in header) + " |", "|" + "".join(f"{a}|" for a in align)]
    lines += ["| " + " | ".join(str(cell) for cell in row) + " |" for row in rows]
    return lines


def markdown_from_text(text_table: str) -> str:
    """A fixed-width table of :func:`format_table` (cells without spaces) as a Markdown table."""
    lines = [line.split() for line in text_table.splitlines()]
    return "\n".join(markdown_table(lines[0], lines[1:]))
