"""Result tables written as CSV, Markdown and (for the paper's tables) LaTeX."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from xdmap import io


def _cell(value: object, digits: int) -> str:
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def markdown(table: pd.DataFrame, digits: int = 3) -> str:
    """A GitHub Markdown table; floats with ``digits`` decimals."""
    lines = ["| " + " | ".join(map(str, table.columns)) + " |", "|" + "---|" * len(table.columns)]
    for row in table.itertuples(index=False):
        lines.append("| " + " | ".join(_cell(v, digits) for v in row) + " |")
    return "\n".join(lines) + "\n"


def write(table: pd.DataFrame, csv: str | Path, md: str | Path, digits: int = 3) -> None:
    with io.atomic_path(csv) as tmp:
        table.to_csv(tmp, index=False)
    with io.atomic_path(md) as tmp:
        tmp.write_text(markdown(table, digits))
