"""The one table formatter: fixed-width text tables and Markdown tables."""

from __future__ import annotations

import pytest

from hrl_highway.tables import format_table, markdown_from_text, markdown_table


def test_markdown_table_aligns_each_column_and_checks_the_alignments():
    assert markdown_table(["stage", "steps/s"], [["lk", 12], ["lc", 3.5]], ["---", "---:"]) == [
        "| stage | steps/s |", "|---|---:|", "| lk | 12 |", "| lc | 3.5 |"]
    assert markdown_table(["a"], [])[1] == "|---|"
    with pytest.raises(ValueError, match="1 alignments for 2 columns"):
        markdown_table(["a", "b"], [], ["---"])


def test_a_text_table_becomes_the_same_markdown_table():
    rows = [{"policy": "hrl", "reached_rate": 0.99, "mean_speed_kmh": 93.5},
            {"policy": "flat", "reached_rate": 0.0, "mean_speed_kmh": float("nan")}]
    text = format_table(rows, ("policy", "reached_rate", "mean_speed_kmh"))
    assert markdown_from_text(text).splitlines() == [
        "| policy | reached_rate | mean_speed_kmh |", "|---|---|---|", "| hrl | 99% | 93.5 |", "| flat | 0% | - |"]
