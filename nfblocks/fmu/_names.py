"""Name mapping between FMU variables and nfblocks loop signals (not public API)."""

from __future__ import annotations

import math
import numbers

import numpy as np

from ._fmi import FMUValueError

BUNDLED_GUID = '{5f0c2a8e-7b1d-4e3a-9c6f-2d8b4a1e0c73}'

#: Default mapping of the bundled arm FMU's variables to the loop's signal names.
BUNDLED_MAPPING = {
    'q1': 'q[0]', 'q2': 'q[1]', 'dq1': 'dq[0]', 'dq2': 'dq[1]',
    'tau1': 'tau[0]', 'tau2': 'tau[1]', 'tau_d1': 'tau_d[0]', 'tau_d2': 'tau_d[1]',
}


def resolve_mapping(lib, mapping):
    """FMU variable name -> loop signal name (None: not exposed).

    The bundled FMU starts from :data:`BUNDLED_MAPPING`; any other FMU from
    the identity.  ``mapping`` (a dict FMU name -> loop name, or a callable
    FMU name -> loop name) overrides.
    """
    names = dict(BUNDLED_MAPPING) if lib.md.guid == BUNDLED_GUID else {}
    if mapping is None:
        return names
    if callable(mapping):
        out = {}
        for v in lib.md.modelVariables:
            new = mapping(v.name)
            if new is not None and not isinstance(new, str):
                raise TypeError(
                    f"mapping must return a str or None, got {new!r} for {v.name!r}")
            out[v.name] = new
        return out
    if not isinstance(mapping, dict):
        raise TypeError(f"mapping must be a dict or a callable, got {type(mapping).__name__}")
    for k, val in mapping.items():
        if k not in lib.variables:
            raise FMUValueError(
                f"mapping: the FMU {lib.md.modelName!r} ({lib.path!r}) has no variable {k!r}; "
                f"its inputs are "
                f"{[v.name for v in lib.md.modelVariables if v.causality == 'input']}, outputs "
                f"{[v.name for v in lib.md.modelVariables if v.causality == 'output']}",
                path=lib.path)
        if val is not None and not isinstance(val, str):
            raise TypeError(f"mapping[{k!r}] must be a str or None, got {val!r}")
    names.update(mapping)
    return names


def loop_name(names, fmu_name):
    return names.get(fmu_name, fmu_name)


def article(word):
    """'a' or 'an' before ``word``."""
    return 'an' if word[:1].lower() in 'aeiou' else 'a'


def bounds(var):
    """``(min, max)`` a variable declares (``-inf``/``inf`` where it
    declares none; those of its declared type are not read)."""
    def number(v, default):
        try:
            return default if v is None else float(v)
        except (TypeError, ValueError):
            return default
    return number(var.min, -math.inf), number(var.max, math.inf)


def out_of_bounds(var, value):
    """The message's end when ``value`` is outside ``var``'s declared
    ``[min, max]``, else None."""
    lo, hi = bounds(var)
    if lo <= value <= hi:
        return None
    return (f"outside the range [{lo:g}, {hi:g}] its modelDescription.xml "
            f"declares, got {value!r}")


class BoundedParam:
    """Run-time param conversion of an FMU parameter: a finite real number
    within its declared ``[min, max]`` (a class, so the block pickles)."""

    __slots__ = ('name', 'lo', 'hi')

    def __init__(self, name, lo, hi):
        self.name, self.lo, self.hi = name, float(lo), float(hi)

    def __call__(self, value):
        from .._checks import real
        v = real(f"param {self.name!r}", value)
        if not self.lo <= v <= self.hi:
            raise ValueError(
                f"param {self.name!r} must be within [{self.lo:g}, "
                f"{self.hi:g}] (the FMU's declared min and max), got "
                f"{value!r}")
        return v

    def __getstate__(self):
        return (self.name, self.lo, self.hi)

    def __setstate__(self, state):
        self.name, self.lo, self.hi = state


def _checked_value(lib, what, key, var, value):
    """``value`` converted for ``var``'s type, or FMUValueError naming the variable."""
    label = repr(key) if key == var.name else f"{key!r} (FMU variable {var.name!r})"

    def refuse(expected):
        raise FMUValueError(
            f"{what}: {label} of the FMU {lib.path!r} is {article(var.type)} {var.type} "
            f"variable and must be {expected}, got {value!r}", path=lib.path)

    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    is_bool = isinstance(value, (bool, np.bool_))
    if var.type == 'Real':
        if is_bool or not isinstance(value, numbers.Real):
            refuse("a real number (not a bool or a string)")
        v = float(value)
        if not math.isfinite(v):
            refuse("finite")
        if out_of_bounds(var, v):
            refuse(f"within [{bounds(var)[0]:g}, {bounds(var)[1]:g}] (its "
                   f"declared min and max)")
        return v
    if var.type in ('Integer', 'Enumeration'):
        if is_bool or not isinstance(value, numbers.Real):
            refuse("an integer (not a bool or a string)")
        if isinstance(value, numbers.Integral):
            v = int(value)
        elif math.isfinite(float(value)) and float(value).is_integer():
            v = int(float(value))
        else:
            refuse("a finite integer")
        if not -2 ** 31 <= v < 2 ** 31:
            refuse("within the 32-bit integer range")
        return v
    if var.type == 'Boolean':
        if is_bool:
            return bool(value)
        if isinstance(value, numbers.Integral) and int(value) in (0, 1):
            return bool(value)
        refuse("a bool (or 0 / 1)")
    if var.type == 'String':
        if not isinstance(value, str):
            refuse("a str")
        return value
    raise FMUValueError(f"{what}: {label} of the FMU {lib.path!r} has the type {var.type}, "
                        "which cannot be set", path=lib.path)


def settable(lib, values, names, what):
    """Turn a dict keyed by FMU or loop names into (ModelVariable, value) pairs
    (values checked: finite numbers for Real variables, no bools or strings
    for numbers, integers for Integer variables)."""
    if not values:
        return []
    if not isinstance(values, dict):
        raise TypeError(f"{what} must be a dict of variable name -> value, got {values!r}")
    reverse = {v: k for k, v in names.items() if v is not None}
    out = []
    for key, value in values.items():
        fmu_name = key if key in lib.variables else reverse.get(key)
        if fmu_name is None:
            params = [v.name for v in lib.md.modelVariables if v.causality == 'parameter']
            raise FMUValueError(
                f"{what}: the FMU {lib.md.modelName!r} ({lib.path!r}) has no variable "
                f"{key!r}; its parameters are {params}", path=lib.path)
        var = lib.variables[fmu_name]
        # FMI 2.0: before initialization, parameters, inputs and variables with
        # initial="exact"/"approx" may be set
        if var.causality in ('parameter', 'input') or var.initial in ('exact', 'approx'):
            out.append((var, _checked_value(lib, what, key, var, value)))
        else:
            raise FMUValueError(
                f"{what}: variable {key!r} (causality {var.causality!r}, initial "
                f"{var.initial!r}) of the FMU {lib.path!r} cannot be set before "
                "initialization", path=lib.path)
    return out
