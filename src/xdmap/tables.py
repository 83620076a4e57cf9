"""Result tables as text, GitHub Markdown and (for the paper's tables) LaTeX, and their writers
(:func:`save_table`, :func:`save_table_tex`)."""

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


def latex(table: pd.DataFrame, digits: int = 2, caption: str = "") -> str:
    """A booktabs tabular of the table (floats with ``digits`` decimals)."""
    cols = " ".join("l" if table[c].dtype == object else "r" for c in table.columns)
    escape = str.maketrans({"_": r"\_", "%": r"\%", "&": r"\&"})
    lines = [r"\begin{table}[t]", r"\centering"]
    if caption:
        lines.append(rf"\caption{{{caption.translate(escape)}}}")
    lines += [rf"\begin{{tabular}}{{{cols}}}", r"\toprule",
              " & ".join(str(c).translate(escape) for c in table.columns) + r" \\", r"\midrule"]
    for row in table.itertuples(index=False):
        lines.append(" & ".join(_cell(v, digits).translate(escape) for v in row) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
    return "\n".join(lines) + "\n"


def save_table(table: pd.DataFrame, csv: str | Path, md: str | Path, digits: int = 3) -> None:
    """A result table as CSV and GitHub Markdown (floats with ``digits`` decimals), atomically."""
    with io.atomic_path(csv) as tmp:
        table.to_csv(tmp, index=False)
    with io.atomic_path(md) as tmp:
        tmp.write_text(markdown(table, digits))


def save_table_tex(table: pd.DataFrame, tex: str | Path, digits: int = 2, caption: str = "") -> None:
    """A paper table as a booktabs LaTeX table, atomically."""
    with io.atomic_path(tex) as tmp:
        tmp.write_text(latex(table, digits, caption))
