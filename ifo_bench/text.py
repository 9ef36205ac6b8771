"""Plain-text pieces that the command, the tables and the web page share: counts with their
nouns and score cells."""

from __future__ import annotations


def plural(count: int, noun: str) -> str:
    """``1 run``, ``3 runs``."""
    return f"{int(count)} {noun}{'' if int(count) == 1 else 's'}"


def demos_text(n_demos: int) -> str:
    """``1 demo``, ``10 demos`` (table titles and labels)."""
    return plural(n_demos, "demo")


def score_cell(mean: float, std: float, seeds: int, digits: int = 2) -> str:
    """``mean ± std`` over seeds; one seed has no spread, so it shows the mean alone (no fake ``± 0``)."""
    return f"{mean:.{digits}f} ± {std:.{digits}f}" if seeds > 1 else f"{mean:.{digits}f}"
