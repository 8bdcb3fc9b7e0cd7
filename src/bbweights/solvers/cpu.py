"""The CPU's instruction-set flags, and the OpenBLAS kernel family that they allow.

cvxopt's bundled OpenBLAS detects too old a family on recent processors;
:func:`openblas_core` is the one to tell it instead (see
:func:`bbweights.runtime.import_cvxopt`). Read from ``/proc/cpuinfo``: None
off Linux, or where neither family's flags are there.
"""
from __future__ import annotations

#: OpenBLAS kernel families (its ``OPENBLAS_CORETYPE`` names) by the CPU flags they need, best first.
OPENBLAS_CORES = (("SkylakeX", frozenset({"avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl"})),
                  ("Haswell", frozenset({"avx2", "fma"})))


def cpu_flags() -> frozenset[str] | None:
    """The flags of the first processor in ``/proc/cpuinfo`` (e.g. "avx2"), or None where it cannot be read."""
    try:
        with open("/proc/cpuinfo") as fh:
            line = next((ln for ln in fh if ln.startswith("flags")), "")
    except OSError:
        return None
    return frozenset(line.partition(":")[2].split())


def openblas_core(flags: frozenset[str] | None = None) -> str | None:
    """The best OpenBLAS kernel family that ``flags`` (default: this CPU's) run, or None where none fits.

    Examples
    --------
    >>> openblas_core(frozenset({"avx2", "fma", "sse3"}))
    'Haswell'
    >>> openblas_core(frozenset({"sse3"})) is None
    True
    """
    if flags is None:
        flags = cpu_flags()
        if flags is None:
            return None
    return next((core for core, need in OPENBLAS_CORES if need <= flags), None)
