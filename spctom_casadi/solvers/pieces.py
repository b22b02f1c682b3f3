"""The transcription's per-interval Functions, compiled once per problem shape.

The NLP of :mod:`.transcription` is assembled from a few Functions of one interval
(:func:`~.nlp_derivatives.interval_pieces`) mapped over the grid, and a lookup of the row
coefficients' spline at the points' s. The interval Functions hold neither N nor the path:
they take the coefficients' values, slopes and curvatures as inputs. So their library is
keyed on the problem's shape alone (the pseudo-jerk form, the check points, the rows between
them, the row counts, which coefficients are live, which rows are state rows) and on the
source of the code that writes them, and one library serves every path and every grid of
every robot with that shape: a path never planned before runs compiled from its first plan.

The lookup is hand-written C (:data:`LOOKUP_SOURCE`), compiled into the same library: it
reads the cubic pieces of the path's coefficient spline
(:attr:`~.coefficient_spline.CoefficientSpline.table`) from a table registered at run time
(:class:`TableSlot`: its address in a slot of the library, the numpy array kept alive by the
slot object). Decision: a table given as an input instead would be copied into the CasADi
virtual machine's work memory at every call of the NLP functions (0.3-0.9 ms for a 6-axis
arm's 392 000 numbers: a tenth of an Ipopt iteration).

Without the library (its first use, which starts gcc in the background; ``compile=False``;
``SPCTOM_NO_COMPILE=1``; no compiler) the same Functions run on the virtual machine and the
lookup is the spline's CasADi B-spline with its derivatives
(:func:`~.nlp_derivatives.spline_taylor_function`): the same numbers to round-off.
"""

from __future__ import annotations

import functools
import threading
import weakref

import casadi as ca
import numpy as np

from spctom_casadi.solvers import compiled, intervals, nlp_derivatives
from spctom_casadi.solvers.coefficient_spline import CoefficientSpline
from spctom_casadi.solvers.nlp_derivatives import (
    END_PIECES,
    PIECES,
    NlpShape,
    interval_pieces,
    piece_description,
    spline_taylor_function,
)

SLOTS = 4096  # tables registered at once per library (one per live Transcription)
LOOKUP = "spctom_kd"
REGISTER = "spctom_register"

# The coefficient lookup: s -> the live coefficients' values, first and second s-derivatives
# (3 m), from the cubic pieces of the table in ``slot``. s is clamped to [0, 1] and the
# derivatives weighted as CasADi's AD differentiates fmin(fmax(s, 0), 1) twice: the slope by
# 1 inside, 1/2 at 0 and 1 (the ties), 0 outside; the curvature the same but for 1/4 at
# s = 1 (the tie of the outer fmin enters squared, that of the inner fmax once; measured).
# So the lookup gives the virtual machine's numbers (spline_taylor_function) everywhere,
# and the compiled and the VM plans share every Ipopt iterate to round-off.
LOOKUP_SOURCE = """
/* spctom_casadi: the coefficient lookup and its table registry (solvers/pieces.py) */
#define SPCTOM_LIVE %(live)d
#define SPCTOM_SLOTS %(slots)d
static const casadi_real* spctom_table[SPCTOM_SLOTS];
static casadi_int spctom_pieces[SPCTOM_SLOTS];
static const casadi_int spctom_scalar[3] = {1, 1, 1};
static const casadi_int spctom_column[3] = {3 * SPCTOM_LIVE, 1, 1};

/* CasADi's external interface of a function of scalar inputs and one output */
#define SPCTOM_INTERFACE(name, inputs, output) \\
  CASADI_SYMBOL_EXPORT casadi_int name##_n_in(void) { return inputs; } \\
  CASADI_SYMBOL_EXPORT casadi_int name##_n_out(void) { return 1; } \\
  CASADI_SYMBOL_EXPORT const casadi_int* name##_sparsity_in(casadi_int i) { \\
    return spctom_scalar; \\
  } \\
  CASADI_SYMBOL_EXPORT const casadi_int* name##_sparsity_out(casadi_int i) { return output; }

SPCTOM_INTERFACE(spctom_kd, 2, spctom_column)
CASADI_SYMBOL_EXPORT int spctom_kd(const casadi_real** arg, casadi_real** res,
                                   casadi_int* iw, casadi_real* w, int mem) {
  casadi_real s = arg[0] ? arg[0][0] : 0, t, u, weight, curving;
  casadi_int slot = arg[1] ? (casadi_int) arg[1][0] : 0, j, k, n;
  const casadi_real* c;
  casadi_real* out = res[0];
  if (!out) return 0;
  if (slot < 1 || slot >= SPCTOM_SLOTS || !spctom_table[slot]) return 1;
  if (s != s) {
    for (k = 0; k < 3 * SPCTOM_LIVE; ++k) out[k] = s;
    return 0;
  }
  n = spctom_pieces[slot];
  weight = (s > 0 && s < 1) ? 1 : ((s == 0 || s == 1) ? 0.5 : 0);
  curving = s == 1 ? 0.25 : weight;
  u = (s < 0 ? 0 : (s > 1 ? 1 : s)) * n;
  j = (casadi_int) u;
  if (j > n - 1) j = n - 1;
  t = u - j;
  c = spctom_table[slot] + j * 4 * SPCTOM_LIVE;
  for (k = 0; k < SPCTOM_LIVE; ++k) {
    casadi_real c0 = c[k], c1 = c[SPCTOM_LIVE + k];
    casadi_real c2 = c[2 * SPCTOM_LIVE + k], c3 = c[3 * SPCTOM_LIVE + k];
    out[k] = c0 + t * (c1 + t * (c2 + t * c3));
    out[SPCTOM_LIVE + k] = weight * n * (c1 + t * (2 * c2 + 3 * t * c3));
    out[2 * SPCTOM_LIVE + k] = curving * n * n * (2 * c2 + 6 * t * c3);
  }
  return 0;
}

/* (slot, address of the table, its pieces) -> 0, or 1 for a slot out of range */
SPCTOM_INTERFACE(spctom_register, 3, spctom_scalar)
CASADI_SYMBOL_EXPORT int spctom_register(const casadi_real** arg, casadi_real** res,
                                         casadi_int* iw, casadi_real* w, int mem) {
  casadi_int slot = (casadi_int) arg[0][0];
  int bad = slot < 1 || slot >= SPCTOM_SLOTS;
  if (!bad) {
    spctom_table[slot] = (const casadi_real*) (unsigned long long) arg[1][0];
    spctom_pieces[slot] = (casadi_int) arg[2][0];
  }
  if (res[0]) res[0][0] = bad;
  return 0;
}
"""


def lookup_source(live: int) -> str:
    return LOOKUP_SOURCE % {"live": live, "slots": SLOTS}


@functools.cache
def _source_hash() -> str:
    """A hash of the modules that write the pieces: any edit there gives a new library."""
    return compiled.sources_digest(__file__, intervals.__file__, nlp_derivatives.__file__)


def pieces_key(shape: NlpShape) -> tuple[str, str]:
    """The library's description and key (no Function needs to be built for them)."""
    description = piece_description(shape)
    code = f"{_source_hash()}\0{lookup_source(len(shape.live))}"
    return description, compiled.library_key(description, code)


class Pieces:
    """The per-interval Functions of one shape and where they run: from the cached library
    (``code`` "compiled"), or built in SX on the virtual machine (and, per ``mode``, the
    library compiled now or in the background for the next NLP of this shape)."""

    def __init__(self, shape: NlpShape, mode="auto") -> None:
        names = PIECES + (END_PIECES if shape.control == "linear" else ())
        description, self.key = pieces_key(shape)
        self.library = None
        if mode is not False and not compiled.disabled():
            self.library = compiled.cached_library(self.key)
        if self.library is None:
            built = interval_pieces(shape)
            self.library = compiled.shared_library(
                [built[k] for k in names],
                description,
                mode,
                first_use=True,
                extra_source=lookup_source(len(shape.live)),
                key=self.key,
            )
        if self.library is None:
            self.functions, self.code = built, compiled.VM
            return
        *functions, self._kd, self._register = compiled.loaded(
            self.library, *names, LOOKUP, REGISTER
        )
        self.functions = dict(zip(names, functions, strict=True))
        self.code = compiled.COMPILED

    def lookup(self, spline: CoefficientSpline):
        """The coefficient lookup of :class:`~.nlp_derivatives.IntervalDerivatives` for
        ``spline``, what keeps it valid (hold it as long as the NLP) and the value of the
        NLP parameter that names its table. Compiled, the lookup takes the table from that
        parameter, so that the NLP's graph holds no path data either (:attr:`shared`);
        on the virtual machine it is the spline itself and the parameter is unused."""
        if self.code == compiled.VM:
            kd = spline_taylor_function(spline.function, spline.outputs)
            return (lambda S, _table: kd.map(S.size2())(S)), kd, 0.0
        slot, kd = TableSlot(self._register, str(self.library), spline.table), self._kd
        return (lambda S, table: kd.map(S.size2())(S, table)), slot, float(slot.slot)

    @property
    def shared(self) -> bool:
        """Whether an NLP graph built on these pieces serves every path of the shape."""
        return self.code == compiled.COMPILED


class AssembledNlp:
    """Where the Ipopt solvers of an NLP assembled from ``pieces`` come from: ``nlp``, the
    nlpsol dict (x, p, f, g) or a callable that builds it, and ``derivatives``, a callable
    giving nlpsol's ``jac_g`` and ``hess_lag`` (the interface of
    :class:`~.compiled.NlpSource`). The multipliers of the parameters are not asked for
    (``calc_lam_p``): they would differentiate the compiled pieces, which have no
    derivatives of their own."""

    def __init__(self, nlp, derivatives, pieces: Pieces) -> None:
        self.nlp, self.derivatives, self.pieces, self.key = nlp, derivatives, pieces, pieces.key

    def solver(self, name: str, options: dict) -> tuple[ca.Function, str]:
        if callable(self.nlp):
            self.nlp = self.nlp()
        opts = options | self.derivatives() | {"calc_lam_p": False, "no_nlp_grad": True}
        return ca.nlpsol(name, "ipopt", self.nlp, opts), self.pieces.code


class TableSlot:
    """A coefficient table registered in a slot of a pieces library, for as long as this
    object lives (it holds the array; the slot is freed and emptied with it)."""

    # re-entrant: a slot is released by a finalizer, which the garbage collector may run in
    # the thread that holds the lock, at any allocation inside the block below (with a plain
    # Lock that thread then waits for itself: a benchmark hung so, its main thread in
    # acquire() and no other Python thread)
    _lock = threading.RLock()
    _used: dict[str, set[int]] = {}  # per library file: the slots in use

    def __init__(self, register: ca.Function, library: str, table: np.ndarray) -> None:
        self.table = np.ascontiguousarray(table, dtype=float)
        address = self.table.ctypes.data
        if address >= 2**53:  # carried as a double (user-space addresses are below 2^47)
            raise RuntimeError("the coefficient table's address does not fit a double")
        used = TableSlot._used.setdefault(library, set())
        with TableSlot._lock:
            free = next((k for k in range(1, SLOTS) if k not in used), None)
            if free is None:
                raise RuntimeError(f"more than {SLOTS - 1} NLPs of one shape at once")
            used.add(free)
        self.slot = free
        register(free, float(address), self.table.shape[0])
        self._release = weakref.finalize(self, _release, register, used, free)


def _release(register: ca.Function, used: set[int], slot: int) -> None:
    register(slot, 0.0, 0)
    with TableSlot._lock:
        used.discard(slot)
