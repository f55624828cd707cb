"""The source of the one module :func:`nfblocks.engine.compiled.compile_loop`
generates per loop (``backend='compiled-inline'``).

:class:`_Layout` places the blocks' params, the workspace and the input grid
in the ``args`` vector; :class:`_Codegen` writes the module: the blocks'
named-tuple classes and constants, the interpolation of the external
inputs, each leaf's outputs and updates in schedule order (a StateSpace
leaf as literal sums over its nonzero entries) in ``rhs_impl`` and
``out_impl``, the ``rhs`` cfunc, ``out`` and ``outputs_all`` (see
:mod:`nfblocks.engine.compiled`, which compiles and loads it; the source
imports its helpers from there).
"""

from __future__ import annotations

import math

import numpy as np

from ._cyrk_backend import NotCompilable, _ERR, _ERRT, _NFEV, _NT, _TCAP

_HEADER = 5                        # nfev, tcap, nt, error flag, error time


# ---------------------------------------------------------------------------
# Code generation
# ---------------------------------------------------------------------------

def _literal(value, where):
    """Source of a constant number (or None, str, tuple of those)."""
    if isinstance(value, np.generic):
        value = value.item()
    if value is None or isinstance(value, (bool, str)):
        return repr(value)
    if isinstance(value, int):
        return repr(value)
    if isinstance(value, float):
        if math.isfinite(value):
            return repr(value)
        return f"float({repr(value)!r})"
    if isinstance(value, tuple):
        inner = ', '.join(_literal(v, where) for v in value)
        return f"({inner},)" if value else '()'
    raise NotCompilable(f"{where} is a {type(value).__name__}, which the "
                        f"compiled backend cannot bake into code")


def _term(gain, ref):
    if gain == 1.0:
        return ref
    if gain == -1.0:
        return f"-{ref}"
    return f"{float(gain)!r} * {ref}"


def _v(base, off, size):
    """Source of the vector view ``base[off:off + size]`` (see
    :func:`_view`)."""
    return f"_view({base}, {off}, ({size},))"


def _sum_expr(row, NY, xrow=None, xs=0):
    """Literal expression of ``xrow . x[xs:] + row . [Y, u]`` (W holds
    Y)."""
    terms = []
    if xrow is not None:
        for j in np.flatnonzero(xrow):
            terms.append(_term(xrow[j], f"x[{xs + j}]"))
    for j in np.flatnonzero(row):
        ref = f"W[{j}]" if j < NY else f"u[{j - NY}]"
        terms.append(_term(row[j], ref))
    if not terms:
        return '0.0'
    expr = terms[0]
    for t in terms[1:]:
        expr += f" - {t[1:]}" if t.startswith('-') else f" + {t}"
    return expr


class _Layout:
    """Offsets of the ``args`` vector."""

    def __init__(self, graph, specs):
        off = _HEADER
        for sp in specs:
            sp.offsets = []
            for name, shape in sp.params:
                size = int(np.prod(shape)) if shape else 1
                sp.offsets.append((name, off, shape))
                off += size
        self.params_end = off
        self.W = off
        off += graph.NY
        self.L = off
        off += graph.NUL
        self.Z = off
        off += max([lf.ni for lf in graph.leaves] + [0])
        self.U = off
        off += graph.NU
        self.G = off                         # grid starts here
        self.NU = graph.NU

    def size(self, nt):
        return self.G + nt * (1 + self.NU)


class _Codegen:
    """Generates the module source for one loop."""

    def __init__(self, graph, specs, rhs_steps, updates, out_steps, layout):
        self.g, self.specs, self.lay = graph, specs, layout
        self.rhs_steps, self.updates = rhs_steps, updates
        self.out_steps = out_steps
        self.G = graph.gather_map
        self.tuple_names = {}            # fields -> class name
        self.kernels = {}                # global name -> python function

    # -- pieces -----------------------------------------------------------
    def tuple_class(self, fields):
        name = self.tuple_names.get(fields)
        if name is None:
            name = f"BP{len(self.tuple_names)}"
            self.tuple_names[fields] = name
        return name

    def kernel(self, b, kind, fn):
        name = f"K{b}_{kind}"
        self.kernels[name] = fn
        return name

    def ptuple(self, sp):
        """Expression building leaf ``sp``'s named tuple from ``a``."""
        b = sp.leaf.index
        vals = []
        for name, off, shape in sp.offsets:
            if not shape:
                vals.append(f"a[{off}]")
            else:
                vals.append(f"_view(a, {off}, "
                            f"{tuple(int(s) for s in shape)!r})")
        for name in sp.consts:
            vals.append(f"C{b}_{name}")
        cls = self.tuple_class(sp.fields)
        return f"{cls}({', '.join(vals)}{',' if len(vals) == 1 else ''})"

    def ss_lines(self, leaf, Mx, Mu, target, offset):
        """Literal sums ``target[offset + i] = (Mx x + Mu U)_i`` of a
        StateSpace leaf (``U = G [Y, u]``): its outputs (C, D) or its state
        derivative (A, B)."""
        g = self.g
        MG = Mu @ self.G[leaf.ui:leaf.ui + leaf.ni] if leaf.ni \
            else np.zeros((Mx.shape[0], self.G.shape[1]))
        return [f"{target}[{offset + i}] = "
                f"{_sum_expr(MG[i], g.NY, Mx[i], leaf.xs)}"
                for i in range(Mx.shape[0])]

    def gather(self, leaf, lines):
        """Input expression of ``leaf`` (lines appended when it gathers
        into the input workspace)."""
        if leaf.ni == 0:
            return _v('Z', 0, 0)
        run = self.g.direct_input(leaf)
        if run is not None:
            return _v('W' if run[0] == 'Y' else 'u', run[1], leaf.ni)
        NY = self.g.NY
        rows = self.G[leaf.ui:leaf.ui + leaf.ni]
        for i in range(leaf.ni):
            lines.append(f"L[{leaf.ui + i}] = {_sum_expr(rows[i], NY)}")
        return _v('L', leaf.ui, leaf.ni)

    def body(self, steps, updates, lines, dy='dy'):
        """Output steps then updates (the scheduled backend's semantics:
        each step evaluates one leaf's outputs; a leaf whose inputs were
        final at its last output step reuses them for its update)."""
        g = self.g
        specs = self.specs
        used = sorted({b for b, _ in steps} | set(updates or ()))
        for b in used:
            if specs[b].ss is not None:
                continue
            lines.append(f"p{b} = {self.ptuple(specs[b])}")
        uexpr_final = {}
        for b, gather, final in g.walk(steps):
            leaf, sp = g.leaves[b], specs[b]
            xs = _v('x', leaf.xs, leaf.nx)
            ys = _v('W', leaf.yo, leaf.no)
            if sp.ss is not None:
                # y = C x + D U, U = G [Y, u]: one literal sum per output
                lines += self.ss_lines(leaf, sp.ss[2], sp.ss[3], 'W',
                                       leaf.yo)
            elif sp.stateout:
                lines.append(f"for i in range({leaf.no}):")
                lines.append(f"    W[{leaf.yo} + i] = x[{leaf.xs} + i]")
            elif sp.output is not None:
                if gather:
                    uexpr = self.gather(leaf, lines)
                    if final:
                        uexpr_final[b] = uexpr
                    else:
                        uexpr_final.pop(b, None)
                else:
                    uexpr = _v('Z', 0, leaf.ni)
                k = self.kernel(b, 'out', sp.output)
                lines.append(f"{k}(t, {xs}, {uexpr}, p{b}, {ys})")
        for b in updates or ():
            leaf, sp = g.leaves[b], specs[b]
            if sp.ss is not None:
                # dx = A x + B U: one literal sum per state
                lines += self.ss_lines(leaf, sp.ss[0], sp.ss[1], dy, leaf.xs)
                continue
            xs = _v('x', leaf.xs, leaf.nx)
            uexpr = uexpr_final.get(b)
            if uexpr is None:
                uexpr = self.gather(leaf, lines)
            k = self.kernel(b, 'upd', sp.update)
            lines.append(f"{k}(t, {xs}, {uexpr}, p{b}, "
                         f"{_v(dy, leaf.xs, leaf.nx)})")

    # -- module -------------------------------------------------------------
    def source(self, kernel_lines_marker='#@KERNELS'):
        g, lay = self.g, self.lay
        NX, NU = g.NX, g.NU
        NYS = g.flat.Cy.shape[0]
        ws = [f"W = {_v('a', lay.W, g.NY)}",
              f"L = {_v('a', lay.L, g.NUL)}",
              f"Z = {_v('a', lay.Z, lay.U - lay.Z)}"]
        rhs = list(ws)
        self.body(self.rhs_steps, self.updates, rhs)
        out = list(ws)
        self.body(self.out_steps, None, out)
        Cyd = np.hstack([g.flat.Cy, g.flat.Dy])
        for i in range(Cyd.shape[0]):
            out.append(f"y[{i}] = {_sum_expr(Cyd[i], g.NY)}")

        consts = []
        for sp in self.specs:
            b = sp.leaf.index
            for name, value in sp.consts.items():
                where = f"constant {name!r} of block {sp.leaf.name!r}"
                if isinstance(value, np.ndarray) and value.ndim > 0:
                    if value.dtype.kind not in 'biuf':
                        raise NotCompilable(
                            f"{where} is an array of dtype {value.dtype}")
                    arr = np.ascontiguousarray(value)
                    dt = arr.dtype.newbyteorder('<').str
                    arr = arr.astype(dt)
                    consts.append(
                        f"C{b}_{name} = _const_array({arr.tobytes().hex()!r}"
                        f", {dt!r}, {tuple(arr.shape)!r})")
                else:
                    if isinstance(value, np.ndarray):
                        value = value.item()
                    consts.append(f"C{b}_{name} = {_literal(value, where)}")
        tuples = [f"{name} = _namedtuple('BlockParams', {list(fields)!r})"
                  for fields, name in self.tuple_names.items()]

        ind = '\n    '
        interp = []
        if NU:
            interp = [
                "",
                "@_inline",
                "def interp(t, a, u):",
                f"    nt = int(a[{_NT}])",
                "    if nt == 1:",
                f"        for i in range({NU}):",
                f"            u[i] = a[{lay.G + 1} + i]",
                "        return",
                f"    g = a[{lay.G}:{lay.G} + nt]",
                "    lo, hi = 0, nt",
                "    while lo < hi:",
                "        mid = (lo + hi) // 2",
                "        if g[mid] < t:",
                "            lo = mid + 1",
                "        else:",
                "            hi = mid",
                "    idx = min(max(lo, 1), nt - 1)",
                "    w = (t - g[idx - 1]) / (g[idx] - g[idx - 1])",
                f"    for i in range({NU}):",
                f"        k = {lay.G} + nt * (1 + i) + idx",
                "        u[i] = a[k - 1] * (1 - w) + a[k] * w",
            ]
        call_interp = "interp(t, a, u)" if NU else "pass"
        src = [
            '"""Generated by nfblocks.engine.compiled (do not edit)."""',
            "import numba as _numba",
            "import numpy as _np",
            "from numba import carray as _carray",
            "from collections import namedtuple as _namedtuple",
            "from math import nan as _nan",
            "from nfblocks.blocks._block import _njit as _kjit",
            "from nfblocks.engine.compiled import (_const_array, _resolve,"
            " _view, _cfunc_sig, _njit_opts)",
            "",
            "_njit = _numba.njit(**_njit_opts)",
            "_inline = _numba.njit(inline='always', **_njit_opts)",
            "",
            kernel_lines_marker,
            "",
            *tuples,
            *consts,
            *interp,
            "",
            "",
            "@_inline",
            "def rhs_impl(dy, t, x, a, u):",
            "    " + ind.join(rhs + ['return']),
            "",
            "",
            "@_inline",
            "def out_impl(t, x, u, a, y):",
            "    " + ind.join(out + ['return']),
            "",
            "",
            "@_numba.cfunc(_cfunc_sig, **_njit_opts)",
            "def rhs(dy_p, t, y_p, a_p):",
            f"    a = _carray(a_p, ({lay.G} + int(a_p[{_NT}]) * {1 + NU},))",
            f"    a[{_NFEV}] += 1.0",
            f"    if t > a[{_TCAP}]:",
            f"        t = a[{_TCAP}]",
            f"    u = {_v('a', lay.U, NU)}",
            f"    dy = _carray(dy_p, ({NX},))",
            "    try:",
            f"        {call_interp}",
            f"        rhs_impl(dy, t, _carray(y_p, ({NX},)), a, u)",
            "    except Exception:",
            "        # a kernel raised: flag it (the backend reports a",
            "        # failure) and make the step unusable",
            f"        if a[{_ERR}] == 0.0:",
            f"            a[{_ERR}] = 1.0",
            f"            a[{_ERRT}] = t",
            f"        for i in range({NX}):",
            "            dy[i] = _nan",
            "",
            "",
            "@_njit",
            "def out(t, x, a, y):",
            f"    u = {_v('a', lay.U, NU)}",
            f"    {call_interp}",
            "    out_impl(t, x, u, a, y)",
            "",
            "",
            "@_njit",
            "def outputs_all(times, X, U, a, Y):",
            f"    x = _np.empty({NX})",
            f"    u = _np.empty({NU})",
            f"    y = _np.empty({NYS})",
            "    for k in range(times.size):",
            f"        for i in range({NX}):",
            "            x[i] = X[i, k]",
            f"        for i in range({NU}):",
            "            u[i] = U[i, k]",
            "        out_impl(times[k], x, u, a, y)",
            f"        for i in range({NYS}):",
            "            Y[i, k] = y[i]",
            "",
        ]
        return '\n'.join(src)
