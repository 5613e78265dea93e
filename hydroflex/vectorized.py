"""Evaluate a CasADi SX function on whole time series at once with numpy.

Results need every variable at every output time. CasADi's ``map`` runs the SX virtual machine
once per time point; here each SX instruction runs once, as a numpy operation on the whole row,
which is several times faster for long series. Functions with an operation that has no numpy
counterpart fall back to ``Function.map``.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

_UNARY = {
    ca.OP_NEG: np.negative, ca.OP_EXP: np.exp, ca.OP_LOG: np.log, ca.OP_SQRT: np.sqrt,
    ca.OP_SQ: np.square, ca.OP_TWICE: lambda a: 2.0 * a, ca.OP_SIN: np.sin, ca.OP_COS: np.cos,
    ca.OP_TAN: np.tan, ca.OP_ASIN: np.arcsin, ca.OP_ACOS: np.arccos, ca.OP_ATAN: np.arctan,
    ca.OP_SINH: np.sinh, ca.OP_COSH: np.cosh, ca.OP_TANH: np.tanh, ca.OP_ASINH: np.arcsinh,
    ca.OP_ACOSH: np.arccosh, ca.OP_ATANH: np.arctanh, ca.OP_FABS: np.abs, ca.OP_SIGN: np.sign,
    ca.OP_FLOOR: np.floor, ca.OP_CEIL: np.ceil, ca.OP_INV: lambda a: 1.0 / a,
    ca.OP_NOT: lambda a: (a == 0).astype(float), ca.OP_ASSIGN: lambda a: a,
    ca.OP_LOG1P: np.log1p, ca.OP_EXPM1: np.expm1,
}
_BINARY = {
    ca.OP_ADD: np.add, ca.OP_SUB: np.subtract, ca.OP_MUL: np.multiply, ca.OP_DIV: np.divide,
    ca.OP_POW: np.power, ca.OP_CONSTPOW: np.power, ca.OP_FMIN: np.fmin, ca.OP_FMAX: np.fmax,
    ca.OP_ATAN2: np.arctan2, ca.OP_HYPOT: np.hypot, ca.OP_COPYSIGN: np.copysign,
    ca.OP_FMOD: np.fmod, ca.OP_LT: lambda a, b: (a < b).astype(float),
    ca.OP_LE: lambda a, b: (a <= b).astype(float), ca.OP_EQ: lambda a, b: (a == b).astype(float),
    ca.OP_NE: lambda a, b: (a != b).astype(float),
    ca.OP_AND: lambda a, b: ((a != 0) & (b != 0)).astype(float),
    ca.OP_OR: lambda a, b: ((a != 0) | (b != 0)).astype(float),
    ca.OP_IF_ELSE_ZERO: lambda c, a: np.where(c != 0, a, 0.0),
}


class VectorFunction:
    """``VectorFunction(f)(*arrays)``: inputs of shape (size_i, n), dense outputs (size_o, n)."""

    def __init__(self, f: ca.Function):
        self.f = f
        self.program = []
        self.supported = True
        for k in range(f.n_instructions()):
            op = f.instruction_id(k)
            ins, outs = f.instruction_input(k), f.instruction_output(k)
            if op == ca.OP_CONST:
                self.program.append(("const", outs[0], f.instruction_constant(k)))
            elif op == ca.OP_INPUT:
                self.program.append(("in", outs[0], ins))
            elif op == ca.OP_OUTPUT:
                self.program.append(("out", outs, ins[0]))
            elif op in _UNARY:
                self.program.append(("u", outs[0], _UNARY[op], ins[0]))
            elif op in _BINARY:
                self.program.append(("b", outs[0], _BINARY[op], ins[0], ins[1]))
            else:
                self.supported = False
                break
        self._map = {}
        self._nnz_in = [f.sparsity_in(i) for i in range(f.n_in())]

    def __call__(self, *args):
        n = args[0].shape[1] if args else 1
        if not self.supported:
            if n not in self._map:
                self._map[n] = self.f.map(n)
            return [np.asarray(r).reshape(self.f.size1_out(i), n)
                    for i, r in enumerate(self._map[n](*args))]
        # one preallocated row per slot of CasADi's work vector (it already reuses slots), so
        # each instruction is one numpy call writing in place: no array allocated per step
        W = np.empty((max(self.f.sz_w(), 1), n))
        outs = [np.zeros((self.f.size1_out(i) * self.f.size2_out(i), n))
                for i in range(self.f.n_out())]
        rows = [self.f.sparsity_out(i).row() for i in range(self.f.n_out())]
        with np.errstate(all="ignore"):
            for ins in self.program:
                kind = ins[0]
                if kind == "const":
                    W[ins[1]].fill(ins[2])
                elif kind == "in":
                    i, nz = ins[2]
                    W[ins[1]] = np.asarray(args[i], float)[nz]
                elif kind == "u":
                    fn = ins[2]
                    if isinstance(fn, np.ufunc):
                        fn(W[ins[3]], out=W[ins[1]])
                    else:
                        W[ins[1]] = fn(W[ins[3]])
                elif kind == "b":
                    fn = ins[2]
                    if isinstance(fn, np.ufunc):
                        fn(W[ins[3]], W[ins[4]], out=W[ins[1]])
                    else:
                        W[ins[1]] = fn(W[ins[3]], W[ins[4]])
                else:
                    (i, nz), src = ins[1], ins[2]
                    outs[i][rows[i][nz]] = W[src]
        return outs
