"""Physical units as SSP 1.0 and FMI 2.0 define them: exponents of the SI base units and an
affine map to them (value in base units = factor * value + offset). Used to convert parameter
values given in one unit into the unit of the FMU variable, and to refuse values whose
dimension does not match."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

__all__ = ["BASE_UNITS", "Unit", "UnitError", "convert", "dimension_text"]

#: The exponent attributes of an SSP/FMI BaseUnit, in the order the standards list them.
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


class UnitError(ValueError):
    """Two units of different dimensions, or a unit that cannot be read."""


@dataclass(frozen=True)
class Unit:
    """A named unit: its base-unit exponents (zeros left out; None: not given, as for an FMU
    unit without a BaseUnit) and its factor and offset."""
    name: str
    exponents: Mapping[str, int] | None = field(default_factory=dict)
    factor: float = 1.0
    offset: float = 0.0

    @classmethod
    def from_attributes(cls, name: str, attributes: Mapping[str, str]) -> "Unit":
        """From the attributes of an `ssc:BaseUnit` element (text); raises UnitError."""
        exponents: dict[str, int] = {}
        factor, offset = 1.0, 0.0
        for key, text in attributes.items():
            if key not in BASE_UNITS and key not in ("factor", "offset"):
                raise UnitError(f"unit '{name}': unknown base unit attribute '{key}'")
            try:
                if key == "factor":
                    factor = float(text)
                elif key == "offset":
                    offset = float(text)
                elif int(text):
                    exponents[key] = int(text)
            except ValueError:
                raise UnitError(f"unit '{name}': {key}={text!r} is not a number") from None
        if not (factor != 0 and abs(factor) < float("inf") and abs(offset) < float("inf")):
            raise UnitError(f"unit '{name}': factor {factor:g} and offset {offset:g} must be "
                            "finite, the factor non-zero")
        return cls(name, exponents, factor, offset)

    @classmethod
    def from_fmi(cls, name: str, base: object | None) -> "Unit":
        """From an fmpy BaseUnit (None: a unit without a base unit, such as m/s1.75)."""
        if base is None:
            return cls(name, None)
        exponents = {k: int(getattr(base, k)) for k in BASE_UNITS if getattr(base, k)}
        return cls(name, exponents, float(base.factor), float(base.offset))


def dimension_text(unit: Unit) -> str:
    """The dimension as base-unit exponents, e.g. 'kg m s-2'; '1' when dimensionless."""
    if unit.exponents is None:
        return "no base unit given"
    return " ".join(f"{k}{'' if e == 1 else e}" for k, e in sorted(unit.exponents.items())) or "1"


def convert(value: float, given: Unit, target: Unit) -> float:
    """`value` in `given` expressed in `target`; raises UnitError if the dimensions differ.
    A unit without base-unit exponents converts only to a unit of the same name."""
    if given == target or (given.name == target.name
                           and None in (given.exponents, target.exponents)):
        return value
    if (given.exponents is None or target.exponents is None
            or dict(given.exponents) != dict(target.exponents)):
        raise UnitError(f"unit '{given.name}' ({dimension_text(given)}) is not a unit of the "
                        f"variable's dimension ('{target.name}', {dimension_text(target)})")
    base = given.factor * value + given.offset
    return (base - target.offset) / target.factor
