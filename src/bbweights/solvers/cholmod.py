"""CHOLMOD called directly (ctypes) in the library that cvxopt's wheel bundles.

cvxopt's ``cholmod`` module costs more than CHOLMOD's own work on the
active-set solvers' small free blocks: its sparse matrices are built from
triplets, which it sorts, and every call holds the GIL (the conversion
takes about half as long as CHOLMOD's own work on a free block: see
docs/solver-design.md). Here CHOLMOD reads the block's CSR arrays
as they are: a symmetric matrix's CSR arrays are its CSC arrays, and with
``stype = -1`` CHOLMOD reads the entries on and below the diagonal of the
CSC, those on and right of it in the CSR rows (the upper triangle), and
ignores the rest. The lower CSC triangle is the one its supernodal
factorization works on without a transpose.

The structures are declared from CHOLMOD 3's ``cholmod_core.h`` (the
wheel's library is CHOLMOD 3.0.6). Only the head of ``cholmod_common`` is
declared (the rest is reserved as opaque bytes). Before anything is used,
:func:`available` checks the library's version, the head of
``cholmod_common`` against the defaults that ``cholmod_l_start`` writes, and
every structure at once against a known small factor
(:func:`verify_layout`); where the version differs (another cvxopt build)
the caller keeps to cvxopt's own interface, and where the structures do
not read as declared it does too, with a warning that says what differed.

Each thread that calls CHOLMOD gets its own ``cholmod_common`` (CHOLMOD's
calls are not re-entrant on one), finished, its workspace freed, when the
thread ends.
"""
from __future__ import annotations

import ctypes
import threading
import warnings
import weakref
from ctypes import POINTER, c_double, c_int, c_int64, c_size_t, c_void_p

import numpy as np

from ..errors import SolverError
from .libraries import cvxopt_cholmod, loaded_library

# cholmod_core.h
_NATURAL, _GIVEN, _AMD = 0, 1, 2
_SIMPLICIAL, _SUPERNODAL = 0, 2
_LONG, _REAL, _DOUBLE = 2, 1, 0
_NOT_POSDEF = 1
SYS_A, SYS_D = 0, 6  # cholmod_solve's systems: A x = b, D x = b


class _Method(ctypes.Structure):
    _fields_ = [("lnz", c_double), ("fl", c_double), ("prune_dense", c_double), ("prune_dense2", c_double),
                ("nd_oksep", c_double), ("other_1", c_double * 4), ("nd_small", c_size_t),
                ("other_2", c_size_t * 4), ("aggressive", c_int), ("order_for_lu", c_int),
                ("nd_compress", c_int), ("nd_camd", c_int), ("nd_components", c_int), ("ordering", c_int),
                ("other_3", c_size_t * 4)]


class _Common(ctypes.Structure):
    """The head of ``cholmod_common`` (CHOLMOD 3), up to the statistics; the rest stays opaque."""

    _fields_ = [("dbound", c_double), ("grow0", c_double), ("grow1", c_double), ("grow2", c_size_t),
                ("maxrank", c_size_t), ("supernodal_switch", c_double), ("supernodal", c_int),
                ("final_asis", c_int), ("final_super", c_int), ("final_ll", c_int), ("final_pack", c_int),
                ("final_monotonic", c_int), ("final_resymbol", c_int), ("zrelax", c_double * 3),
                ("nrelax", c_size_t * 3), ("prefer_zomplex", c_int), ("prefer_upper", c_int),
                ("quick_return_if_not_posdef", c_int), ("prefer_binary", c_int), ("print", c_int),
                ("precise", c_int), ("try_catch", c_int), ("error_handler", c_void_p), ("nmethods", c_int),
                ("current", c_int), ("selected", c_int), ("method", _Method * 10), ("postorder", c_int),
                ("default_nesdis", c_int), ("metis_memory", c_double), ("metis_dswitch", c_double),
                ("metis_nswitch", c_size_t), ("nrow", c_size_t), ("mark", c_int64), ("iworksize", c_size_t),
                ("xworksize", c_size_t), ("Flag", c_void_p), ("Head", c_void_p), ("Xwork", c_void_p),
                ("Iwork", c_void_p), ("itype", c_int), ("dtype", c_int), ("no_workspace_reallocate", c_int),
                ("status", c_int), ("fl", c_double), ("lnz", c_double), ("anz", c_double), ("modfl", c_double),
                ("malloc_count", c_size_t), ("memory_usage", c_size_t), ("memory_inuse", c_size_t)]


class _Sparse(ctypes.Structure):
    _fields_ = [("nrow", c_size_t), ("ncol", c_size_t), ("nzmax", c_size_t), ("p", c_void_p), ("i", c_void_p),
                ("nz", c_void_p), ("x", c_void_p), ("z", c_void_p), ("stype", c_int), ("itype", c_int),
                ("xtype", c_int), ("dtype", c_int), ("sorted", c_int), ("packed", c_int)]


class _Dense(ctypes.Structure):
    _fields_ = [("nrow", c_size_t), ("ncol", c_size_t), ("nzmax", c_size_t), ("d", c_size_t), ("x", c_void_p),
                ("z", c_void_p), ("xtype", c_int), ("dtype", c_int)]


class _FactorHead(ctypes.Structure):
    """``cholmod_factor`` up to its kind (simplicial or supernodal, LL' or LDL')."""

    _fields_ = [("n", c_size_t), ("minor", c_size_t), ("Perm", c_void_p), ("ColCount", c_void_p),
                ("IPerm", c_void_p), ("nzmax", c_size_t), ("p", c_void_p), ("i", c_void_p), ("x", c_void_p),
                ("z", c_void_p), ("nz", c_void_p), ("next", c_void_p), ("prev", c_void_p), ("nsuper", c_size_t),
                ("ssize", c_size_t), ("xsize", c_size_t), ("maxcsize", c_size_t), ("maxesize", c_size_t),
                ("super", c_void_p), ("pi", c_void_p), ("px", c_void_p), ("s", c_void_p), ("ordering", c_int),
                ("is_ll", c_int), ("is_super", c_int), ("is_monotonic", c_int), ("itype", c_int),
                ("xtype", c_int), ("dtype", c_int)]


# cholmod_common is about 2.6 kB in CHOLMOD 3; the opaque rest gets ample room.
_COMMON_BYTES = 16384

_lib = None  # the bound library, from when it is checked on; None where it cannot be used
_usable = None  # whether it can: None until the first call of available()
_binding = threading.Lock()  # held while the library is bound and checked, once
_state = threading.local()  # one cholmod_common per thread: CHOLMOD's calls are not re-entrant on one


def _bind(path: str):
    lib = ctypes.CDLL(path)
    P = POINTER
    for name, res, args in (
            ("cholmod_l_start", c_int, [c_void_p]),
            ("cholmod_l_finish", c_int, [c_void_p]),
            ("cholmod_l_analyze_p", c_void_p, [P(_Sparse), c_void_p, c_void_p, c_size_t, c_void_p]),
            ("cholmod_l_factorize", c_int, [P(_Sparse), c_void_p, c_void_p]),
            ("cholmod_l_solve", P(_Dense), [c_int, c_void_p, P(_Dense), c_void_p]),
            ("cholmod_l_free_factor", c_int, [P(c_void_p), c_void_p]),
            ("cholmod_l_free_dense", c_int, [P(P(_Dense)), c_void_p]),
            ("cholmod_l_submatrix", P(_Sparse), [P(_Sparse), c_void_p, c_int64, c_void_p, c_int64, c_int, c_int,
                                                 c_void_p]),
            ("cholmod_l_free_sparse", c_int, [P(P(_Sparse)), c_void_p]),
            ("cholmod_version", c_int, [P(c_int)])):
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = res, args
    return lib


def _library_path() -> str | None:
    """The CHOLMOD library that cvxopt's ``cholmod`` module loaded, or None."""
    try:
        cvxopt_cholmod()  # loads it (and its BLAS, told the CPU's kernels)
    except SolverError:
        return None
    return loaded_library("libcholmod")


def _new_common(lib) -> ctypes.Array:
    buf = ctypes.create_string_buffer(_COMMON_BYTES)
    lib.cholmod_l_start(buf)
    return buf


class LayoutError(SolverError):
    """CHOLMOD's structures, read through the declarations here, do not hold what they should."""


def _defaults_match(c: _Common) -> bool:
    """Whether the declared head of ``cholmod_common`` reads back ``cholmod_l_start``'s documented defaults."""
    m = c.method
    return (c.grow0 == 1.2 and c.grow1 == 1.2 and c.grow2 == 5 and c.maxrank == 8
            and c.supernodal_switch == 40.0 and c.supernodal == 1 and c.final_asis == 1
            and tuple(c.zrelax) == (0.8, 0.1, 0.05) and tuple(c.nrelax) == (4, 16, 48)
            and c.prefer_upper == 1 and c.print == 3 and c.nmethods == 0 and m[0].prune_dense == 10.0
            and m[0].ordering == _GIVEN and m[1].ordering == _AMD and c.postorder == 1
            and c.metis_dswitch == 0.66 and c.metis_nswitch == 3000 and c.itype == _LONG
            and c.dtype == _DOUBLE and c.status == 0 and c.malloc_count == 0 and c.memory_inuse == 0)


# The known factor of the layout check: A = L L' is an arrow (row 0 full, rows 1 and 2 not coupled), so
# AMD would order row 0 last, and its factor in its own order fills in at (2, 1). LDL': D = diag(4, 4, 4).
_KNOWN_L = np.array([[2.0, 0.0, 0.0], [2.0, 2.0, 0.0], [1.0, -1.0, 2.0]])
_KNOWN_ORDER = np.array([0, 2, 1])  # given to the supernodal check: not AMD's, and no postorder changes it


def _as_array(address: int, dtype, n: int) -> np.ndarray:
    ctype = {np.int64: c_int64, np.float64: c_double}[dtype]
    return np.ctypeslib.as_array(ctypes.cast(address, POINTER(ctype)), (n,)).copy()


def _entries(positions: np.ndarray, limit: int) -> None:
    """LayoutError unless ``positions`` (offsets or counts read from a factor) lie in ``0 .. limit``."""
    if positions.size and (positions.min() < 0 or positions.max() > limit):
        raise LayoutError(f"a factor's offsets read {positions.tolist()}, beyond the {limit} entries a 3 by 3 "
                          "factor holds")


def _simplicial_lower(h: _FactorHead) -> np.ndarray:
    """The dense lower triangle stored in a simplicial 3 by 3 factor (D on the diagonal, for LDL')."""
    n = 3
    size = int(h.nzmax)
    _entries(np.array([size]), n * n)
    p, nz = _as_array(h.p, np.int64, n + 1), _as_array(h.nz, np.int64, n)
    _entries(np.concatenate([p, nz, p[:n] + nz]), size)
    rows, values = _as_array(h.i, np.int64, size), _as_array(h.x, np.float64, size)
    _entries(rows, n - 1)
    out = np.zeros((n, n))
    for j in range(n):
        for k in range(p[j], p[j] + nz[j]):
            out[rows[k], j] = values[k]
    return out


def _supernodal_lower(h: _FactorHead) -> np.ndarray:
    """The dense lower triangle stored in a supernodal 3 by 3 factor of one supernode (a column-major block)."""
    n = 3
    first = _as_array(h.super, np.int64, 2)
    pi, px = _as_array(h.pi, np.int64, 2), _as_array(h.px, np.int64, 2)
    _entries(np.concatenate([first, pi, px]), n * n)
    rows, values = _as_array(h.s, np.int64, n), _as_array(h.x, np.float64, n * n)
    _entries(rows, n - 1)
    out = np.zeros((n, n))
    for jj in range(n):
        for ii in range(jj, n):
            out[rows[ii], jj] = values[ii + jj * n]
    return out


def verify_layout() -> None:
    """Check that CHOLMOD, called through the structures declared here, factors a known matrix as known.

    Factors ``A = L L'`` for the 3 by 3 ``L`` of ``_KNOWN_L``: simplicial
    LDL' in its own order (``as_is``) and supernodal LL' in a given order
    (one supernode: ``L`` is dense in that order), and compares what the
    structures read back (the factor's kind, size, order, entries and
    values, the analysis's counts, solves of one and two right-hand sides,
    and of ``D``) with what is known of them: every field that
    :class:`Factor` reads or writes. It also factors a principal block taken
    by :class:`BlockSource` and checks its solve. Where the factor's head
    reads wrong, its arrays are not read.

    Raises
    ------
    LayoutError
        Naming what differs.
    """
    import scipy.sparse as sp

    L = _KNOWN_L
    A = sp.csr_matrix(L @ L.T)
    x = np.array([1.0, 2.0, 3.0])
    X = np.column_stack([x, -2 * x])
    problems = []

    def expect(what: str, found, wanted) -> bool:
        found, wanted = np.asarray(found, dtype=float), np.asarray(wanted, dtype=float)
        if found.shape != wanted.shape or not np.allclose(found, wanted, rtol=1e-12, atol=1e-12):
            problems.append(f"{what}: {found.tolist()} instead of {wanted.tolist()}")
            return False
        return True

    factors = []
    try:
        ldl = Factor(A, None, simplicial=True, as_is=True)
        factors.append(ldl)
        h = ldl._head()
        if expect("the simplicial factor's size, first failed column, kind (LL', supernodal)",
                  [h.n, h.minor, h.is_ll, h.is_super], [3, 3, 0, 0]):
            expect("its order (the matrix's own)", ldl.permutation(), [0, 1, 2])
            expect("its entries and operations", [ldl.entries, ldl.flops, ldl.nnz], [6, 14, 6])
            unit = L / np.diag(L)
            expect("its D and unit L", _simplicial_lower(h), np.tril(unit, -1) + np.diag(np.diag(L) ** 2))
            expect("its solve of A x = b", ldl.solve(A @ x), x)
            expect("its solve of A X = B", ldl.solve(A @ X), X)
            expect("its solve of D x = b", ldl.solve(np.ones(3), SYS_D), 1 / np.diag(L) ** 2)
        ll = Factor(A, _KNOWN_ORDER, simplicial=False)
        factors.append(ll)
        h = ll._head()
        if expect("the supernodal factor's size, first failed column, kind (LL', supernodal), supernodes, "
                  "row indices, entries", [h.n, h.minor, h.is_ll, h.is_super, h.nsuper, h.ssize, h.xsize],
                  [3, 3, 1, 1, 1, 3, 9]):
            expect("its order (the one given)", ll.permutation(), _KNOWN_ORDER)
            P = A.toarray()[np.ix_(_KNOWN_ORDER, _KNOWN_ORDER)]
            expect("its L", _supernodal_lower(h), np.linalg.cholesky(P))
            expect("its solve of A X = B", ll.solve(A @ X), X)
        rows = np.array([0, 2])
        block = BlockSource(sp.triu(A, format="csr")).factor(rows)
        factors.append(block)
        expect("a principal block's factor (rows 0 and 2): its size and solve", [block.n, *block.solve(x[:2])],
               [2, *np.linalg.solve(A.toarray()[np.ix_(rows, rows)], x[:2])])
    except LayoutError as exc:
        problems.append(str(exc))
    except SolverError as exc:
        problems.append(f"the known matrix fails ({exc})")
    finally:
        for f in factors:
            f._free()
    if problems:
        raise LayoutError("CHOLMOD's structures do not read as declared: " + "; ".join(problems))


def available() -> bool:
    """Whether CHOLMOD can be called directly (found, version 3, and its structures as declared).

    The first call binds the library and checks it; where its structures do
    not read as declared (:class:`LayoutError`), a RuntimeWarning says what
    differed and CHOLMOD is called through cvxopt's wrappers instead.
    """
    global _usable
    if _usable is None:
        with _binding:
            if _usable is None:
                _usable = _bind_checked()
    return _usable


def _bind_checked() -> bool:
    """Bind the library to ``_lib`` and check it (:func:`available`); False, with ``_lib`` None, where it fails."""
    global _lib
    path = _library_path()
    if path is None:
        return False
    try:
        lib = _bind(path)
        version = (c_int * 3)()
        lib.cholmod_version(version)
    except (OSError, AttributeError):
        return False
    if version[0] != 3:  # another CHOLMOD: its structures are not the ones declared here
        return False
    _lib = lib  # the known factor's Factor objects call it
    try:
        if not _defaults_match(_Common.from_buffer(_new_common(lib))):
            raise LayoutError("cholmod_common does not read back the defaults that cholmod_l_start writes")
        verify_layout()
    except LayoutError as exc:
        _lib = None
        warnings.warn(f"CHOLMOD in {path} is called through cvxopt's wrappers instead of directly (slower): {exc}",
                      RuntimeWarning, stacklevel=3)
        return False
    return True


class _ThreadCommon:
    """One thread's ``cholmod_common``: started when made, finished (its workspace freed) when it is dropped.

    A thread's :data:`_state` holds it, so it is dropped when the thread
    ends (and at the interpreter's exit for the main thread).
    """

    def __init__(self, lib):
        self.buffer = _new_common(lib)
        self.head = _Common.from_buffer(self.buffer)
        self.head.print = 0  # errors are raised here, not printed
        self.finalizer = weakref.finalize(self, lib.cholmod_l_finish, self.buffer)


def _common() -> tuple[ctypes.Array, _Common]:
    """This thread's ``cholmod_common`` (made on first use) and its declared head."""
    common = getattr(_state, "common", None)
    if common is None:
        common = _state.common = _ThreadCommon(_lib)
    return common.buffer, common.head


class Declined(Exception):
    """A factorization not made: its analysis counted operations (``flops``) outside the range asked for.

    ``entries`` is the analysis's count of the factor's entries.
    """

    def __init__(self, flops: float, entries: float = float("nan")):
        super().__init__(f"{flops:.3g} operations")
        self.flops = flops
        self.entries = entries


def _lower_csc(A, stype: int) -> tuple[_Sparse, tuple]:
    """``A``'s CSR arrays as a ``cholmod_sparse`` (the CSC of ``A'``), and the int64 arrays it points into.

    With ``stype = -1`` CHOLMOD reads the CSC's lower triangle, the CSR's
    upper one, as a symmetric matrix; with ``stype = 0`` it reads the arrays
    as an unsymmetric matrix (``A'``). The arrays must outlive every use of
    the structure.
    """
    indptr = np.ascontiguousarray(A.indptr, dtype=np.int64)
    indices = np.ascontiguousarray(A.indices, dtype=np.int64)
    data = np.ascontiguousarray(A.data, dtype=np.float64)
    n = A.shape[0]
    S = _Sparse(nrow=n, ncol=n, nzmax=len(data), p=indptr.ctypes.data, i=indices.ctypes.data, nz=None,
                x=data.ctypes.data, z=None, stype=stype, itype=_LONG, xtype=_REAL, dtype=_DOUBLE, sorted=1,
                packed=1)
    return S, (indptr, indices, data)


class BlockSource:
    """A symmetric matrix's upper triangle, from which CHOLMOD takes and factors principal blocks itself.

    Taking a block with scipy's indexing and handing it over costs more than
    CHOLMOD's analysis of it on the small blocks of 2-D meshes; here
    ``cholmod_submatrix`` takes it from arrays made once, in C, and the
    factorization reads CHOLMOD's own copy, which is freed at once.

    Parameters
    ----------
    upper : (n, n) scipy CSR matrix
        The upper triangle (diagonal included), rows sorted, in the order in
        which the blocks are to be factored (a postordered fill-reducing
        order, as :class:`Factor`'s ``as_is`` needs).
    """

    def __init__(self, upper):
        self.n = upper.shape[0]
        # Read as an unsymmetric matrix (cholmod_submatrix takes no symmetric one): the CSC of the lower
        # triangle, whose principal blocks are the lower triangles of the symmetric matrix's blocks.
        self._S, self._arrays = _lower_csc(upper, stype=0)

    def factor(self, positions: np.ndarray, simplicial: bool = False, min_flops: float | None = None,
               max_flops: float | None = None) -> Factor:
        """The factor of the principal block at ``positions`` (sorted, distinct), in that order.

        ``simplicial``, ``min_flops`` and ``max_flops`` are :class:`Factor`'s
        (it raises :class:`Declined` and SolverError as that does).
        """
        pos = np.ascontiguousarray(positions, dtype=np.int64)
        buf, c = _common()
        C = _lib.cholmod_l_submatrix(ctypes.byref(self._S), pos.ctypes.data, len(pos), pos.ctypes.data, len(pos),
                                     1, 1, buf)
        if not C:
            raise SolverError(f"CHOLMOD could not take a block of {len(pos):,} rows (status {c.status})")
        try:
            C.contents.stype = -1  # the block's lower triangle, read as the symmetric block
            return Factor._of(C, len(pos), simplicial, min_flops, max_flops)
        finally:
            _lib.cholmod_l_free_sparse(ctypes.byref(C), buf)


def analyze(A, order: np.ndarray | None = None, simplicial: bool = False, as_is: bool = False) -> tuple[float, float]:
    """CHOLMOD's symbolic analysis of ``A`` alone: ``(entries, flops)`` of the factor it would make.

    The arguments are :class:`Factor`'s; nothing is factored and the analysis
    is freed at once. It costs a small part of the factorization, and memory
    of the order of ``A``'s, so it tells a factorization's memory before it
    is attempted. ``entries`` is CHOLMOD's count of the factor's non-zeros
    (``lnz``); ``flops`` that of the factorization's floating-point operations.
    """
    try:
        Factor(A, order, simplicial, max_flops=-1.0, as_is=as_is)
    except Declined as d:
        return d.entries, d.flops
    raise AssertionError("unreachable: max_flops=-1 declines every factorization")


class Factor:
    """CHOLMOD's factorization of a sparse SPD matrix, read from its CSR arrays without copies.

    Parameters
    ----------
    A : (n, n) scipy CSR matrix
        Symmetric; only the upper triangle of its CSR rows is read (the
        lower one of the same arrays as CSC), so it may hold only that.
        Duplicate entries are summed (in a copy).
    order : (n,) int or None
        The fill-reducing order to use, None to let CHOLMOD choose (AMD).
        Ignored with ``as_is``.
    simplicial : bool
        LDL' (simplicial) instead of LL' (supernodal).
    min_flops, max_flops : float or None
        Raise :class:`Declined` instead of factoring when the analysis counts
        fewer than ``min_flops`` operations, or at least ``max_flops`` (a
        cheaper method is at hand for such).
    as_is : bool
        Factor ``A`` in its own row order (rows already in a fill-reducing
        order that is postordered, as CHOLMOD's own are): CHOLMOD's natural
        ordering, and no postorder of the elimination tree, so neither the
        analysis nor the factorization permutes a copy of ``A``. On the box solver's free blocks, taken in
        the full matrix's order, the operations are the same as with that
        order given and postordered, and the analysis takes a fifth less
        time (the hand's 219 blocks: 0.31 against 0.40 s; bbbunny's 354:
        0.49 against 0.62 s).

    Attributes
    ----------
    flops : float
        CHOLMOD's count of the factorization's floating-point operations
        (an LL' count, from the analysis).
    entries : float
        The analysis's count of the factor's non-zeros (``lnz``).

    Raises
    ------
    SolverError
        Where ``A`` is not positive definite (any pivot of D not positive,
        for LDL') or CHOLMOD fails. Call :func:`available` first.
    """

    def __init__(self, A, order: np.ndarray | None, simplicial: bool, min_flops: float | None = None,
                 max_flops: float | None = None, as_is: bool = False):
        self._ptr = None
        self.n = A.shape[0]
        if not A.has_canonical_format:  # CHOLMOD would not sum duplicate entries
            A = A.copy()
            A.sum_duplicates()
        S, _arrays = _lower_csc(A, stype=-1)  # _arrays: what S points into, held while CHOLMOD reads it
        perm = None if as_is or order is None else np.ascontiguousarray(order, dtype=np.int64)
        self._make(ctypes.byref(S), perm, simplicial, min_flops, max_flops, as_is)

    @classmethod
    def _of(cls, S, n: int, simplicial: bool, min_flops: float | None, max_flops: float | None) -> "Factor":
        """The factor of the symmetric ``cholmod_sparse`` at ``S`` (a pointer), in its own order (``as_is``)."""
        self = cls.__new__(cls)
        self._ptr = None
        self.n = n
        self._make(S, None, simplicial, min_flops, max_flops, as_is=True)
        return self

    def _make(self, S, perm: np.ndarray | None, simplicial: bool, min_flops: float | None,
              max_flops: float | None, as_is: bool) -> None:
        """Analyse and factor the ``cholmod_sparse`` at ``S`` (the parameters are the class's)."""
        n = self.n
        buf, c = _common()
        saved = (c.supernodal, c.nmethods, c.method[0].ordering, c.postorder)
        c.supernodal = _SIMPLICIAL if simplicial else _SUPERNODAL
        if as_is:
            c.nmethods, c.method[0].ordering, c.postorder = 1, _NATURAL, 0
        elif perm is not None:  # taken as it is: by default CHOLMOD would also try AMD
            c.nmethods, c.method[0].ordering = 1, _GIVEN
        try:
            ptr = _lib.cholmod_l_analyze_p(S, None if perm is None else perm.ctypes.data, None, 0, buf)
            self._ptr = ptr or None
            if not ptr or c.status < 0:
                self._free()
                raise SolverError(f"CHOLMOD's analysis failed (status {c.status})")
            self.flops = float(c.fl)
            self.entries = float(c.lnz)
            if ((min_flops is not None and self.flops < min_flops)
                    or (max_flops is not None and self.flops >= max_flops)):
                self._free()
                raise Declined(self.flops, self.entries)
            _lib.cholmod_l_factorize(S, ptr, buf)
            status = c.status
        finally:
            c.supernodal, c.nmethods, c.method[0].ordering, c.postorder = saved
        failure = None
        if status == _NOT_POSDEF or (status >= 0 and self._head().minor < n):
            failure = (f"Cholesky factorization failed (column {self._head().minor}); "
                       "the matrix is not positive definite")
        elif status < 0:
            failure = f"CHOLMOD's factorization failed (status {status})"
        elif simplicial and n and not np.all(self.solve(np.ones(n), SYS_D) > 0):
            failure = ("Cholesky factorization failed (a pivot of the LDL' factorization is not positive); "
                       "the matrix is not positive definite")
        if failure is not None:
            self._free()  # now, not when the traceback that holds this object goes
            raise SolverError(failure)

    def _head(self) -> _FactorHead:
        return _FactorHead.from_address(self._ptr)

    @property
    def is_ll(self) -> bool:
        """Whether the factor is LL' (supernodal) rather than LDL' (simplicial)."""
        return bool(self._head().is_ll)

    @property
    def nnz(self) -> int:
        """Entries stored in the factor (with a supernodal one's explicit zeros)."""
        h = self._head()
        if h.is_super:
            return int(h.xsize)
        return int(np.ctypeslib.as_array(ctypes.cast(h.ColCount, POINTER(c_int64)), (self.n,)).sum())

    def permutation(self) -> np.ndarray:
        """The fill-reducing order, ``(n,)`` int: the factor is of ``A[perm][:, perm]``."""
        return np.ctypeslib.as_array(ctypes.cast(self._head().Perm, POINTER(c_int64)), (self.n,)).copy()

    def solve(self, B: np.ndarray, system: int = SYS_A) -> np.ndarray:
        """Solve ``system`` (``SYS_A``: ``A X = B``) for ``B (n,)`` or ``(n, k)``; returns B's shape."""
        B = np.asarray(B, dtype=np.float64)
        Bf = np.asfortranarray(B.reshape(self.n, -1))
        k = Bf.shape[1]
        D = _Dense(nrow=self.n, ncol=k, nzmax=self.n * k, d=self.n, x=Bf.ctypes.data, z=None, xtype=_REAL,
                   dtype=_DOUBLE)
        buf, c = _common()
        X = _lib.cholmod_l_solve(system, self._ptr, ctypes.byref(D), buf)
        if not X:
            raise SolverError(f"CHOLMOD's solve failed (status {c.status})")
        try:
            # Copied out byte for byte: numpy's view of a pointer makes a ctypes array type per shape, which
            # costs more than a small block's solve.
            out = np.empty((k, self.n))
            ctypes.memmove(out.ctypes.data, X.contents.x, out.nbytes)
        finally:
            _lib.cholmod_l_free_dense(ctypes.byref(X), buf)
        return out.reshape(B.shape) if k == 1 else np.ascontiguousarray(out.T)

    def _free(self) -> None:
        if self._ptr and _lib:
            ptr = c_void_p(self._ptr)
            self._ptr = None
            try:
                _lib.cholmod_l_free_factor(ctypes.byref(ptr), _common()[0])
            except (AttributeError, TypeError):  # at interpreter exit, once this module is torn down
                pass

    __del__ = _free
