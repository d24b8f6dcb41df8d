"""Native execution of a compiled filter step: CasADi's C code generation plus a small C loop.

CasADi generates C for the SX step function of :mod:`drise_opt.filters.compiled`; a driver written
here loops over trials and steps and calls it with pointers into numpy buffers, so a run costs the
step's arithmetic and nothing else (no per-step Python, no conversion of inputs and outputs).
The shared library is built once per step structure with the system's C compiler (``gcc`` or
``cc``, ``-O2``) and cached on disk (``$DRISE_OPT_CACHE`` or ``~/.cache/drise_opt``), keyed by a
hash of the generated source. Without a compiler :func:`native_available` is False and the
estimators use CasADi's own evaluation of the same function (slower, same numbers).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..errors import NumericalError

__all__ = ["native_available", "NativeStep", "cache_dir"]

_DRIVER = r"""
#include <stdlib.h>
#include <string.h>

/* Run B trials of N steps of the generated step function STEP.
   Inputs (row-major numpy buffers):
     x0 (B, n); P0 (.., n*n) with trial stride sP0; Y (B, N, l); U (B, N, m) or NULL;
     mats[6] = A, B, G, Q, C, R column-major per step with step strides smat[6];
     theta (.., 4) with trial stride sth.
   Outputs: outs[10] of sizes osz[10] per (trial, step), NULL = not kept. Returns 0. */
int drise_run(long long B, long long N, long long n, long long l, long long m,
              const double* x0, const double* P0, long long sP0,
              const double* Y, const double* U,
              const double** mats, const long long* smat,
              const double* theta, long long sth,
              double** outs, const long long* osz) {
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    STEP_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    const casadi_real** arg = (const casadi_real**) malloc(sizeof(casadi_real*) * (sz_arg > 11 ? sz_arg : 11));
    casadi_real** res = (casadi_real**) malloc(sizeof(casadi_real*) * (sz_res > 10 ? sz_res : 10));
    casadi_int* iw = (casadi_int*) malloc(sizeof(casadi_int) * (sz_iw > 0 ? sz_iw : 1));
    casadi_real* w = (casadi_real*) malloc(sizeof(casadi_real) * (sz_w > 0 ? sz_w : 1));
    long long total = 0;
    for (int k = 0; k < 10; ++k) total += osz[k];
    double* scratch = (double*) malloc(sizeof(double) * (total > 0 ? total : 1));
    double* xs = (double*) malloc(sizeof(double) * (n + n * n));
    double* Ps = xs + n;
    for (long long b = 0; b < B; ++b) {
        memcpy(xs, x0 + b * n, sizeof(double) * n);
        memcpy(Ps, P0 + b * sP0, sizeof(double) * n * n);
        for (long long i = 0; i < N; ++i) {
            long long row = b * N + i;
            arg[0] = xs; arg[1] = Ps;
            arg[2] = Y + row * l;
            arg[3] = U ? U + row * m : 0;
            for (int k = 0; k < 6; ++k) arg[4 + k] = mats[k] + i * smat[k];
            arg[10] = theta + b * sth;
            double* sp = scratch;
            for (int k = 0; k < 10; ++k) {
                res[k] = outs[k] ? outs[k] + row * osz[k] : sp;
                sp += osz[k];
            }
            STEP(arg, res, iw, w, 0);
            memcpy(xs, res[0], sizeof(double) * n);
            memcpy(Ps, res[1], sizeof(double) * n * n);
        }
    }
    free(arg); free(res); free(iw); free(w); free(scratch); free(xs);
    return 0;
}
"""

_LIBS: dict[str, NativeStep] = {}
#: Compiler flags (portable: no -march, so a cache shared by different machines stays valid).
CFLAGS = ("-O2", "-shared", "-fPIC")


def cache_dir() -> Path:
    """Where built libraries are kept (``$DRISE_OPT_CACHE`` or ``~/.cache/drise_opt/native``)."""
    root = os.environ.get("DRISE_OPT_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "drise_opt" / "native"


def _compiler() -> str | None:
    return shutil.which("gcc") or shutil.which("cc")


def native_available() -> bool:
    """True when a C compiler is on the PATH (the native path can be built)."""
    return _compiler() is not None


class NativeStep:
    """A step function built into a shared library, with its batched loop.

    Parameters
    ----------
    f : casadi.Function
        The step ``(x, P, y, u, A, B, G, Q, C, R, theta) -> 10 outputs`` with dense outputs.
    """

    def __init__(self, f: ca.Function) -> None:
        cg = ca.CodeGenerator("drise_step.c", {"with_header": False, "casadi_int": "long long int"})
        cg.add(f)
        source = cg.dump() + _DRIVER.replace("STEP", f.name())
        digest = hashlib.sha256((source + " ".join(CFLAGS)).encode()).hexdigest()[:20]
        self.sizes = [f.size1_out(k) * f.size2_out(k) for k in range(f.n_out())]
        lib = self._build(source, digest)
        fn = lib.drise_run
        fn.restype = ctypes.c_int
        self._lib, self._fn = lib, fn

    @staticmethod
    def _build(source: str, digest: str) -> ctypes.CDLL:
        cc = _compiler()
        if cc is None:
            raise NumericalError("no C compiler (gcc or cc) on the PATH: the native filter path is unavailable")
        d = cache_dir()
        d.mkdir(parents=True, exist_ok=True)
        so = d / f"drise_step_{digest}.so"
        if not so.exists():
            with tempfile.TemporaryDirectory() as tmp:
                c = Path(tmp) / "step.c"
                c.write_text(source)
                out = Path(tmp) / so.name
                proc = subprocess.run([cc, *CFLAGS, str(c), "-o", str(out), "-lm"], capture_output=True, text=True)
                if proc.returncode != 0:
                    raise NumericalError(f"building the native filter step failed ({cc}): {proc.stderr[-2000:]}")
                os.replace(out, so)  # atomic: concurrent builders do not see half a file
        return ctypes.CDLL(str(so))

    def run(
        self,
        x0: np.ndarray,
        P0: np.ndarray,
        Y: np.ndarray,
        U: np.ndarray | None,
        mats: Sequence[np.ndarray],
        theta: np.ndarray,
        keep_mask: Sequence[bool],
    ) -> list[np.ndarray | None]:
        """Run the loop. ``x0`` (B, n), ``P0`` (1|B, n*n), ``Y`` (B, N, l), ``U`` (B, N, m) or None,
        ``mats`` six arrays (1|N, size) (column-major per step), ``theta`` (1|B, 4); returns the
        kept outputs as (B, N, size) arrays (None where not kept)."""
        B, N, l = Y.shape
        n = x0.shape[1]
        m = 0 if U is None else U.shape[2]
        dbl = ctypes.POINTER(ctypes.c_double)

        def ptr(a: np.ndarray | None) -> Any:
            return None if a is None else a.ctypes.data_as(dbl)

        x0 = np.ascontiguousarray(x0, dtype=float)
        P0 = np.ascontiguousarray(P0, dtype=float)
        Y = np.ascontiguousarray(Y, dtype=float)
        U = None if U is None or m == 0 else np.ascontiguousarray(U, dtype=float)
        mats_c = [np.ascontiguousarray(M, dtype=float) for M in mats]
        theta = np.ascontiguousarray(theta, dtype=float)
        outs = [
            np.empty((B, N, s)) if k and s else (np.empty((B, N, 0)) if k else None)
            for k, s in zip(keep_mask, self.sizes, strict=True)
        ]
        mat_ptrs = (dbl * 6)(*[ptr(M) for M in mats_c])
        smat = (ctypes.c_longlong * 6)(*[0 if M.shape[0] == 1 else M.shape[1] for M in mats_c])
        out_ptrs = (dbl * 10)(*[ptr(o if o is not None and o.size else None) for o in outs])
        osz = (ctypes.c_longlong * 10)(*self.sizes)
        self._fn(
            ctypes.c_longlong(B),
            ctypes.c_longlong(N),
            ctypes.c_longlong(n),
            ctypes.c_longlong(l),
            ctypes.c_longlong(m),
            ptr(x0),
            ptr(P0),
            ctypes.c_longlong(0 if P0.shape[0] == 1 else n * n),
            ptr(Y),
            ptr(U),
            mat_ptrs,
            smat,
            ptr(theta),
            ctypes.c_longlong(0 if theta.shape[0] == 1 else 4),
            out_ptrs,
            osz,
        )
        return outs


def native_step(key: str, f: ca.Function) -> NativeStep:
    """The :class:`NativeStep` of ``f``, built once per process and structure ``key``."""
    lib = _LIBS.get(key)
    if lib is None:
        lib = NativeStep(f)
        _LIBS[key] = lib
    return lib
