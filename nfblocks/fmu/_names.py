"""Name mapping between FMU variables and nfblocks loop signals (not public API)."""

from __future__ import annotations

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
            raise ValueError(
                f"mapping: the FMU {lib.md.modelName!r} has no variable {k!r}; its inputs are "
                f"{[v.name for v in lib.md.modelVariables if v.causality == 'input']}, outputs "
                f"{[v.name for v in lib.md.modelVariables if v.causality == 'output']}")
        if val is not None and not isinstance(val, str):
            raise TypeError(f"mapping[{k!r}] must be a str or None, got {val!r}")
    names.update(mapping)
    return names


def loop_name(names, fmu_name):
    return names.get(fmu_name, fmu_name)


def settable(lib, values, names, what):
    """Turn a dict keyed by FMU or loop names into (ModelVariable, value) pairs."""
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
            raise ValueError(
                f"{what}: the FMU {lib.md.modelName!r} has no variable {key!r}; "
                f"its parameters are {params}")
        var = lib.variables[fmu_name]
        # FMI 2.0: before initialization, parameters, inputs and variables with
        # initial="exact"/"approx" may be set
        if var.causality in ('parameter', 'input') or var.initial in ('exact', 'approx'):
            out.append((var, value))
        else:
            raise ValueError(
                f"{what}: variable {key!r} (causality {var.causality!r}, initial "
                f"{var.initial!r}) cannot be set before initialization")
    return out
