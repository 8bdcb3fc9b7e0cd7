"""The memory this machine has, and what a job will take of it.

A job that cannot fit is refused before it starts, with a
:class:`~bbweights.errors.ResourceError` that says how much it needs, how
much there is and which option lowers the need::

    need = solve_memory(...)                  # or any estimate in bytes
    require_memory(need, "the bbw solve", "use fewer workers (workers=1)")

Memory is what the kernel says a new job may still take (``MemAvailable``),
capped by the limit of this process's memory cgroup, less what that cgroup
already uses. Where neither can be read (not Linux) the total physical memory
stands in, and where even that is unknown nothing is refused.
"""
from __future__ import annotations

import os
from pathlib import Path

from .errors import ResourceError

# The part of the available memory a job may plan to take: estimates are within tens of percent, and
# other processes (and the page cache the job reads through) need some room too.
MEMORY_HEADROOM = 0.85

# Bytes per entry of a symbolic analysis's count (CHOLMOD's lnz) that the factor takes, measured on
# 2-D biharmonic grids of 90,000 to 1,000,000 rows: simplicial LDL' 20 to 16 (an int64 index with each
# double), supernodal LL' 15 to 10.5 (explicit zeros of relaxed supernodes, shared indices). The values
# are those of the large factors, whose memory matters.
FACTOR_ENTRY_BYTES = {"simplicial": 18, "supernodal": 12}

# What the numeric factorization allocates beside the factor, relative to it (CHOLMOD's supernodal
# update matrices, the copy of the matrix it reads): the peak minus the factor on the same matrices.
FACTOR_WORK_FRACTION = 0.1

_CGROUP_ROOT = Path("/sys/fs/cgroup")
_MEMINFO = Path("/proc/meminfo")
_PROC_CGROUP = Path("/proc/self/cgroup")
_NO_LIMIT = 1 << 60  # cgroup v1 writes a huge number (about 2**63) where no limit is set


def _read_int(path: Path) -> int | None:
    try:
        text = path.read_text().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None  # cgroup v2's "max": no limit


def _meminfo_available() -> int | None:
    """``MemAvailable`` of ``/proc/meminfo``, in bytes, or None."""
    try:
        for line in _MEMINFO.read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _stat_value(path: Path, key: str) -> int:
    try:
        for line in path.read_text().splitlines():
            name, _, value = line.partition(" ")
            if name == key:
                return int(value)
    except (OSError, ValueError):
        pass
    return 0


def _cgroup_available() -> int | None:
    """What this process's memory cgroup still allows (limit less usage, reclaimable cache added), or None."""
    try:
        lines = _PROC_CGROUP.read_text().splitlines()
    except OSError:
        return None
    best = None
    for line in lines:
        _, controllers, path = line.split(":", 2)
        rel = path.lstrip("/")
        if controllers == "":  # cgroup v2
            where = _CGROUP_ROOT / rel
            limit, usage = _read_int(where / "memory.max"), _read_int(where / "memory.current")
            cache = _stat_value(where / "memory.stat", "inactive_file")
        elif "memory" in controllers.split(","):  # cgroup v1
            where = _CGROUP_ROOT / "memory" / rel
            limit, usage = _read_int(where / "memory.limit_in_bytes"), _read_int(where / "memory.usage_in_bytes")
            cache = _stat_value(where / "memory.stat", "total_inactive_file")
        else:
            continue
        if limit is None or usage is None or limit >= _NO_LIMIT:
            continue
        left = max(limit - usage + cache, 0)
        best = left if best is None else min(best, left)
    return best


def _physical_memory() -> int | None:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def available_memory() -> int | None:
    """Bytes a new job may take here, or None where it cannot be told.

    Returns
    -------
    int or None
        The smaller of the kernel's ``MemAvailable`` and what this process's
        memory cgroup (v1 or v2) still allows; the total physical memory
        where neither is known; None where that is unknown too.

    Examples
    --------
    >>> n = available_memory()
    >>> n is None or n > 0
    True
    """
    known = [v for v in (_meminfo_available(), _cgroup_available()) if v is not None]
    if known:
        return min(known)
    return _physical_memory()


def format_bytes(nbytes: float) -> str:
    """``nbytes`` for people: "512 MB", "3.2 GB" (powers of 1000).

    Examples
    --------
    >>> format_bytes(3.2e9), format_bytes(5e8), format_bytes(2048)
    ('3.2 GB', '500 MB', '2 kB')
    """
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if abs(nbytes) >= size:
            value = nbytes / size
            return f"{value:.1f} {unit}" if value < 10 and unit in ("TB", "GB") else f"{value:.0f} {unit}"
    return f"{int(nbytes)} B"


def fits_in_memory(nbytes: float) -> bool:
    """Whether ``nbytes`` fit in ``MEMORY_HEADROOM`` of :func:`available_memory` (True where it is unknown)."""
    available = available_memory()
    return available is None or nbytes <= MEMORY_HEADROOM * available


def require_memory(nbytes: float, what: str, remedy: str) -> None:
    """Refuse a job of ``nbytes`` that does not fit in the memory available here.

    Parameters
    ----------
    nbytes : int or float
        The job's estimated peak memory, in bytes, beyond what this process
        holds already.
    what : str
        The job, for the message ("meshing 4,000,000 triangles").
    remedy : str
        What lowers the need ("a larger max_area (--max-area)").

    Raises
    ------
    ResourceError
        When ``nbytes`` exceeds ``MEMORY_HEADROOM`` of
        :func:`available_memory`; its ``needed`` and ``available``
        attributes hold the two numbers of bytes. Nothing is raised where the
        available memory is unknown.

    Examples
    --------
    >>> require_memory(1, "a tiny job", "nothing")
    >>> try:
    ...     require_memory(1e18, "a huge job", "make it smaller")
    ... except MemoryError as exc:
    ...     print(str(exc).split(",")[0])
    a huge job needs about 1000000 TB of memory
    """
    available = available_memory()
    if available is None or nbytes <= MEMORY_HEADROOM * available:
        return
    raise ResourceError(f"{what} needs about {format_bytes(nbytes)} of memory, but {format_bytes(available)} "
                        f"is available here; {remedy}", needed=int(nbytes),
                        available=int(available))


def factor_memory(entries: float, mode: str = "supernodal") -> int:
    """Peak bytes of a sparse Cholesky factorization whose factor holds ``entries`` entries.

    ``entries`` is a symbolic analysis's count (:func:`bbweights.solvers.factorization.predicted_factor`);
    ``mode`` is CHOLMOD's "simplicial" or "supernodal". The factor and the work beside it while it is made.
    """
    return int(entries * FACTOR_ENTRY_BYTES[mode] * (1 + FACTOR_WORK_FRACTION))


def sparse_bytes(A) -> int:
    """Bytes held by a scipy sparse matrix's arrays (CSR/CSC: data, indices, indptr; others: their ``data``)."""
    return int(sum(getattr(A, name).nbytes for name in ("data", "indices", "indptr") if hasattr(A, name)))


# Peak bytes per element of assembling a k-harmonic problem (the Laplacian, mass, energy matrix, its
# block of the unknowns and the splitting the solvers keep), measured: 2-D grids 360 per triangle at
# 977,000 triangles; a 3-D tet grid 434 per tetrahedron (24 non-zeros per row), and TetGen's meshes,
# with about three times the non-zeros per row, are taken at three times that.
ASSEMBLY_BYTES_PER_ELEMENT = {3: 400, 4: 1300}


def assembly_memory(vertices: int, elements: int, corners: int, columns: int) -> int:
    """Estimated peak bytes of a weight problem's matrices and of its ``(vertices, columns)`` weights.

    ``corners`` is 3 for triangles, 4 for tetrahedra. A floor of any weight
    method's solve on such a mesh: a factorization comes on top of it
    (:func:`factor_memory`).
    """
    per_element = ASSEMBLY_BYTES_PER_ELEMENT.get(corners, ASSEMBLY_BYTES_PER_ELEMENT[4])
    return int(elements * per_element + 6 * 8 * vertices * columns)
