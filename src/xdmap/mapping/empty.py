"""An empty map stops the run unless the config accepts it (mapping.allow_empty).

A map without elements makes every XD-MAP label background: a model trained on it learns
nothing of the classes. That is an error by default, raised where the map is fitted (the city
map, or a sequence's in scope sequence) and again where labels are rendered from a map file.
"""

from __future__ import annotations

import logging

import pandas as pd

log = logging.getLogger(__name__)


class EmptyMapError(ValueError):
    """A map without any element, which the config does not allow (mapping.allow_empty)."""


def refuse_empty(table: pd.DataFrame, where: str, allow: bool) -> None:
    """Stop on a map (artifacts.MAP or CITY_MAP rows) without elements unless ``allow``; an allowed
    empty map is logged: every XD-MAP label it renders is background."""
    if len(table):
        return
    if not allow:
        raise EmptyMapError(f"{where}: the map has no element, so every XD-MAP label would be background (expected "
                            "at least one mapped pole, light or sign; set mapping.allow_empty: true to accept it)")
    log.warning("%s: the map has no element (mapping.allow_empty): every XD-MAP label it renders is background", where)
