"""Units in messages: the symbol of the coordinates' linear unit and an area in it squared,
the same words on every door (the unit is the CRS plan's, :attr:`~.crs.CrsPlan.unit`)."""
from __future__ import annotations

#: the symbols of the common linear units, by their length in metres
UNIT_SYMBOLS = ((1.0, "m"), (0.3048, "ft"), (1200.0 / 3937.0, "US ft"), (1000.0, "km"))


def unit_symbol(name: str, metres_per_unit: float) -> str:
    """The symbol of a linear unit for messages (``m``, ``ft``, ``US ft``, ``km``), found by its
    length in metres; a unit without one keeps its ``name``."""
    for length, symbol in UNIT_SYMBOLS:
        if abs(metres_per_unit - length) <= 1e-9 * length:
            return symbol
    return name


def area_unit(unit: str | None) -> str:
    """The coordinates' unit squared, for messages: ``m²`` (``ft²``, ...), a unit known by its
    name only as ``square <name>``, and ``square ground units`` when the unit is not known
    (``unit`` None, :attr:`~.crs.CrsPlan.unit`)."""
    if unit is None:
        return "square ground units"
    if unit in {symbol for _, symbol in UNIT_SYMBOLS}:
        return f"{unit}²"
    return f"square {unit}"


def area_words(area: float, unit: str | None) -> str:
    """An area in the coordinates' unit squared (:func:`area_unit`): ``140561 m²``."""
    return f"{area:.6g} {area_unit(unit)}"
