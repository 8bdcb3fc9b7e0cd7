"""Reading and writing triangle and tetrahedral meshes.

Wavefront ``.obj``, ``.off`` and MEDIT ``.mesh`` are parsed here (fast, and a
parse error names the file and the 1-based line); ``.ply``, ``.stl``, gmsh
``.msh`` and VTK ``.vtk``/``.vtu`` go through meshio. Every format sits in one
registry (:func:`register_format`), so adding one is a single call.

Glossary::

    V  (n, 3) or (n, 2) float   vertex positions, as stored in the file
    F  (f, 3) int64             triangles, 0-based
    T  (t, 4) int64             tetrahedra, 0-based

Readers check syntax and index ranges only; geometry (NaN coordinates,
degenerate elements) is left to the validation layer so that it can report it.
Writers replace the target atomically: a failed write leaves no file behind.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from .._arrays import concatenated_ranges, float_array, index_array
from .._optional import require
from ..errors import FormatError, MeshError
from .files import PathLike, WriteFailed, as_path, atomic_write, read_text, split_extension, write_text
from .tokens import format_rows, parse_tokens, shown

__all__ = ["MeshData", "MeshFormat", "read_mesh", "write_mesh", "register_format", "supported_extensions",
           "format_for"]


# ---------------------------------------------------------------------------- data
def _index_block(a, name: str, cols: int, n_vertices: int) -> np.ndarray:
    """(k, cols) int64 copy of ``a``; None or empty gives (0, cols). Raises MeshError."""
    return index_array(a, name, cols, n_vertices, error=MeshError)


@dataclass(frozen=True, eq=False)
class MeshData:
    """A mesh as read from a file: vertices, triangles and tetrahedra.

    ``eq=False``: the fields are arrays, so equality and hashing are by identity.

    Parameters
    ----------
    vertices : (n, 3) or (n, 2) float
        Vertex positions, with as many columns as the file stores.
    triangles : (f, 3) int or None
        Triangles, 0-based; None means none, stored as (0, 3).
    tetrahedra : (t, 4) int or None
        Tetrahedra, 0-based; None means none, stored as (0, 4).
    path : str or None
        The file the mesh came from, None for meshes built in memory.

    Raises
    ------
    MeshError
        Vertices not numbers or not (n, 2) or (n, 3); element arrays of the
        wrong shape, not integer, or indexing past the vertices.

    Examples
    --------
    >>> m = MeshData(vertices=[[0, 0, 0], [1, 0, 0], [0, 1, 0]], triangles=[[0, 1, 2]])
    >>> m.dim, m.is_volume, m.vertices_2d.shape
    (2, False, (3, 2))
    """

    vertices: np.ndarray
    triangles: np.ndarray = field(default=None)
    tetrahedra: np.ndarray = field(default=None)
    path: str | None = None

    def __post_init__(self):
        V = float_array(self.vertices, "vertices", MeshError)
        if V.ndim != 2 or V.shape[1] not in (2, 3):
            raise MeshError(f"vertices must have shape (n, 2) or (n, 3), got {V.shape}")
        object.__setattr__(self, "vertices", V)
        object.__setattr__(self, "triangles", _index_block(self.triangles, "triangles", 3, len(V)))
        object.__setattr__(self, "tetrahedra", _index_block(self.tetrahedra, "tetrahedra", 4, len(V)))

    @property
    def dim(self) -> int:
        """2 if the vertices have 2 columns or one common z (within 1e-12 of the size), else 3.

        Non-finite rows are left out, so a NaN vertex does not hide a flat mesh
        from the validation layer that reports it.
        """
        V = self.vertices
        if V.shape[1] == 2:
            return 2
        V = V[np.all(np.isfinite(V), axis=1)]
        if len(V) == 0:
            return 3
        diagonal = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
        return 2 if float(np.ptp(V[:, 2])) <= 1e-12 * diagonal else 3

    @property
    def is_volume(self) -> bool:
        """True when the mesh has tetrahedra."""
        return len(self.tetrahedra) > 0

    @property
    def vertices_2d(self) -> np.ndarray:
        """(n, 2) float: the x, y columns of a 2-D mesh.

        Raises
        ------
        MeshError
            The mesh is 3-D (its z varies).
        """
        if self.dim != 2:
            z = self.vertices[:, 2]
            raise MeshError(f"the mesh{' ' + self.path if self.path else ''} is 3-D: z spans "
                            f"[{np.nanmin(z):g}, {np.nanmax(z):g}], so it has no 2-D vertices")
        return self.vertices[:, :2].copy()


# ---------------------------------------------------------------------------- tables
def _fast_table(lines: Sequence[str], dtype, columns: Sequence[int] | None = None) -> np.ndarray | None:
    """``(len(lines), k)`` array parsed in C by ``numpy.loadtxt``, or None when some line does not fit.

    ``columns`` picks whitespace-separated columns (None: all, which must then
    be the same number on every line). On None the caller re-parses slowly to
    name the offending line.
    """
    if len(lines) == 0:
        return None
    try:
        A = np.loadtxt(lines, dtype=dtype, comments=None, usecols=columns, ndmin=2)
    except ValueError:
        return None
    return A if len(A) == len(lines) else None  # loadtxt skips blank lines: then let the slow path decide


def _read_table(lines: Sequence[str], line_numbers: Sequence[int], width: int, dtype, path: str,
                explain: Callable[[int], str], skip: int = 0) -> np.ndarray:
    """``(len(lines), width)`` array from columns ``skip .. skip + width - 1`` of each line.

    Further columns are ignored. Raises FormatError at the first line with
    too few columns or an unparsable value, with message ``explain(i)``.
    """
    A = _fast_table(lines, dtype, tuple(range(skip, skip + width)))
    if A is not None:
        return A
    rows = [line.split() for line in lines]
    counts = np.fromiter(map(len, rows), dtype=np.int64, count=len(rows))
    short = np.flatnonzero(counts < skip + width)
    if len(short):
        raise FormatError(explain(int(short[0])), path, line_numbers[int(short[0])])
    rows = [row[skip:skip + width] for row in rows]
    return parse_tokens(rows, line_numbers, dtype, path, explain).reshape(-1, width)


def _fan_triangulate(corners: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """(f, 3) triangles fanning each polygon (``sizes[i]`` consecutive entries of ``corners``) from its first corner."""
    sizes = np.asarray(sizes, dtype=np.int64)
    if len(sizes) and np.all(sizes == 3):
        return corners.reshape(-1, 3)
    start = np.cumsum(sizes) - sizes
    n_tri = sizes - 2
    owner = np.repeat(np.arange(len(sizes)), n_tri)
    # j-th triangle of a polygon uses corners 0, j+1, j+2
    j = concatenated_ranges(0, n_tri)
    first = start[owner]
    return np.stack([corners[first], corners[first + j + 1], corners[first + j + 2]], axis=1)


def _strip_comments(lines: list[str]) -> tuple[list[str], list[int]]:
    """Non-blank lines with ``#`` comments removed, and their 1-based line numbers."""
    kept, numbers = [], []
    for i, line in enumerate(lines):
        if "#" in line:
            line = line[: line.index("#")]
        if line.strip():
            kept.append(line)
            numbers.append(i + 1)
    return kept, numbers


def _check_range(idx: np.ndarray, n_vertices: int, row_lines: np.ndarray, per_row: np.ndarray | int,
                 path: str, base: int, what: str) -> None:
    """FormatError at the line of the first index, as written (counting from ``base``), outside the vertices.

    No arithmetic on ``idx``: an index near the int64 limits must not wrap around.
    """
    bad = np.flatnonzero((idx < base) | (idx > n_vertices - 1 + base))
    if len(bad) == 0:
        return
    k = int(bad[0])
    row = k // per_row if np.isscalar(per_row) else int(np.searchsorted(np.cumsum(per_row), k, side="right"))
    raise FormatError(f"{what} refers to vertex {int(idx[k])}, but the file has "
                      f"{n_vertices} vertices (numbered {base}..{n_vertices - 1 + base})",
                      path, int(row_lines[row]))


# ---------------------------------------------------------------------------- OBJ
_OBJ_V = {"v ", "v\t", "v", "v\r"}
_OBJ_F = {"f ", "f\t", "f", "f\r"}
_OBJ_SLASH = re.compile(r"/\S*")  # "7/3/2", "7//2" -> "7": only the position index matters
# Numbers a 'v' line may hold: x y z, x y z w (the OBJ specification's weight of rational curves and
# surfaces), x y z r g b (the per-vertex colour extension of MeshLab, ZBrush, tinyobjloader).
_OBJ_V_WIDTHS = (3, 4, 6)


def _obj_vertices(bodies: list[str], line_numbers: list[int], path: str) -> np.ndarray:
    """(n, 3) float: x y z of the 'v' lines (``bodies``: what follows each 'v'); w and colours are dropped.

    Raises FormatError at the first line holding another count of numbers, or
    something that is not a number (a trailing ``# comment`` is allowed).
    """
    if not bodies:
        return np.zeros((0, 3))
    table = _fast_table(bodies, np.float64)  # every 'v' line as wide as the first: the usual file
    if table is not None and table.shape[1] in _OBJ_V_WIDTHS:
        return np.ascontiguousarray(table[:, :3])
    rows = [(b[:b.index("#")] if "#" in b else b).split() for b in bodies]
    widths = np.fromiter(map(len, rows), dtype=np.int64, count=len(rows))
    bad = np.flatnonzero(~np.isin(widths, _OBJ_V_WIDTHS))
    if len(bad):
        k = int(bad[0])
        raise FormatError(f"expected 3 numbers after 'v', found '{shown(bodies[k])}' ({int(widths[k])} numbers; "
                          "a 'v' line holds x y z, x y z w or x y z r g b)", path, line_numbers[k])
    flat = parse_tokens(rows, line_numbers, np.float64, path,
                        lambda k: f"expected 3 numbers after 'v' (x y z, then w or r g b), found '{shown(bodies[k])}'")
    starts = np.cumsum(widths) - widths
    return flat[starts[:, None] + np.arange(3)]


def _read_obj(path: str) -> MeshData:
    lines = [line.lstrip() for line in read_text(path).split("\n")]
    v_at = [i for i, line in enumerate(lines) if line[:2] in _OBJ_V]
    f_at = [i for i, line in enumerate(lines) if line[:2] in _OBJ_F]
    if not f_at:
        raise FormatError(f"no faces ('f' lines) found among {len(lines)} lines: the file has no elements", path)

    V = _obj_vertices([lines[i][1:] for i in v_at], [i + 1 for i in v_at], path)

    f_body = _OBJ_SLASH.sub("", "\n".join(lines[i][1:] for i in f_at)).split("\n")
    f_lines = np.array(f_at, dtype=np.int64) + 1
    table = _fast_table(f_body, np.int64)  # every face with the same corner count (all triangles, say)
    if table is not None and table.shape[1] >= 3:
        raw, sizes = table.ravel(), np.full(len(table), table.shape[1], dtype=np.int64)
    else:
        f_rows = list(map(str.split, f_body))
        sizes = np.fromiter(map(len, f_rows), dtype=np.int64, count=len(f_rows))
        if sizes.min() < 3:
            k = int(np.argmax(sizes < 3))
            raise FormatError(f"expected at least 3 vertex indices after 'f', found '{shown(lines[f_at[k]][1:])}'",
                              path, int(f_lines[k]))
        raw = parse_tokens(f_rows, f_lines, np.int64, path, lambda k: "expected integer vertex indices after "
                           f"'f', found '{shown(lines[f_at[k]][1:])}'")
    owner = np.repeat(np.arange(len(sizes)), sizes)
    if np.any(raw == 0):
        k = int(np.argmax(raw == 0))
        raise FormatError("vertex index 0 after 'f': OBJ indices start at 1 (negative ones count back)",
                          path, int(f_lines[owner[k]]))
    # A negative index counts back from the vertices defined so far.
    defined = np.searchsorted(np.asarray(v_at, dtype=np.int64), np.asarray(f_at, dtype=np.int64))
    idx = np.where(raw > 0, raw - 1, defined[owner] + raw)
    bad = np.flatnonzero((idx < 0) | (idx >= len(V)))
    if len(bad):
        k = int(bad[0])
        raise FormatError(f"face refers to vertex {int(raw[k])}, but "
                          + (f"only {int(defined[owner[k]])} vertices precede it" if raw[k] < 0
                             else f"the file has {len(V)} vertices"),
                          path, int(f_lines[owner[k]]))
    return MeshData(vertices=V, triangles=_fan_triangulate(idx, sizes), path=path)


def _write_obj(path: str, V: np.ndarray, F: np.ndarray, T: np.ndarray) -> None:
    write_text(path, format_rows("v %s %s %s\n", V, len(V)) + format_rows("f %s %s %s\n", F + 1, len(F)))


# ---------------------------------------------------------------------------- OFF
def _read_off(path: str) -> MeshData:
    content, numbers = _strip_comments(read_text(path).split("\n"))
    if not content:
        raise FormatError("the file is empty: expected an 'OFF' header", path)
    head = content[0].split()
    pos = 0
    if head[0].upper().endswith("OFF"):
        # COFF, NOFF, STOFF, ... carry extra per-vertex columns after x y z, which are skipped.
        head = head[1:]
        pos = 1
    if not head:
        if len(content) < 2:
            raise FormatError("expected the counts 'vertices faces edges' after the header", path, numbers[0])
        head = content[1].split()
        pos = 2
    count_line = numbers[pos - 1] if pos else numbers[0]
    try:
        nv, nf = int(head[0]), int(head[1])
    except (ValueError, IndexError):
        raise FormatError(f"expected the counts 'vertices faces edges', found '{shown(' '.join(head))}'",
                          path, count_line) from None
    if nv < 0 or nf < 0:
        raise FormatError(f"negative counts {nv} vertices, {nf} faces", path, count_line)
    if nf == 0:
        raise FormatError("the header declares 0 faces: the file has no elements", path, count_line)
    if len(content) < pos + nv + nf:
        raise FormatError(f"the header declares {nv} vertices and {nf} faces, but only "
                          f"{len(content) - pos} data lines follow", path, count_line)

    V = _read_table(content[pos:pos + nv], numbers[pos:pos + nv], 3, np.float64, path,
                    lambda k: f"expected 3 vertex coordinates, found '{shown(content[pos + k])}'")

    f_text = content[pos + nv:pos + nv + nf]
    f_lines = np.asarray(numbers[pos + nv:pos + nv + nf], dtype=np.int64)

    def face_error(k: int) -> str:
        return f"expected 'k i1 ... ik' (k >= 3 vertex indices), found '{shown(f_text[k])}'"

    table = _fast_table(f_text, np.int64)
    if table is not None and table.shape[1] >= 4 and np.all(table[:, 0] == table.shape[1] - 1):
        sizes, corners = table[:, 0], table[:, 1:].ravel()  # every face a k-gon, no colours
    else:
        f_rows = [line.split() for line in f_text]
        width = np.fromiter(map(len, f_rows), dtype=np.int64, count=nf)
        sizes = parse_tokens([row[:1] for row in f_rows], f_lines, np.int64, path, face_error)
        short = np.flatnonzero((sizes < 3) | (sizes > width - 1))  # not sizes + 1: k may be 2**63 - 1
        if len(short):
            raise FormatError(face_error(int(short[0])), path, int(f_lines[short[0]]))
        # Face colours after the k indices are ignored.
        corners = parse_tokens([row[1:int(s) + 1] for row, s in zip(f_rows, sizes)], f_lines, np.int64, path,
                               face_error)
    _check_range(corners, nv, f_lines, sizes, path, 0, "face")
    return MeshData(vertices=V, triangles=_fan_triangulate(corners, sizes), path=path)


def _write_off(path: str, V: np.ndarray, F: np.ndarray, T: np.ndarray) -> None:
    write_text(path, f"OFF\n{len(V)} {len(F)} 0\n" + format_rows("%s %s %s\n", V, len(V))
                + format_rows("3 %s %s %s\n", F, len(F)))


# ---------------------------------------------------------------------------- MEDIT .mesh
_MEDIT_ELEMENTS = {"triangles": 3, "tetrahedra": 4}


def _read_medit(path: str) -> MeshData:
    content, numbers = _strip_comments(read_text(path).split("\n"))
    dimension = 3
    V = None
    elements = {}
    element_lines = {}
    i = 0
    while i < len(content):
        tokens = content[i].split()
        keyword = tokens[0]
        if not keyword[0].isalpha():
            raise FormatError(f"expected a keyword such as 'Vertices' or 'Tetrahedra', found '{shown(content[i])}'",
                              path, numbers[i])
        if keyword.lower() == "end":
            break
        # The keyword's number (a count, or the version / dimension) is on the same line or the next.
        rest, at = tokens[1:], i
        if not rest and i + 1 < len(content) and not content[i + 1].split()[0][0].isalpha():
            at = i + 1
            rest = content[at].split()
        if not rest:
            i += 1  # a keyword with no number: nothing to read
            continue
        try:
            value = int(rest[0])
        except ValueError:
            raise FormatError(f"expected an integer after '{keyword}', found '{shown(' '.join(rest))}'",
                              path, numbers[at]) from None
        first = at + 1
        name = keyword.lower()
        if name == "meshversionformatted":
            i = first
            continue
        if name == "dimension":
            if value not in (2, 3):
                raise FormatError(f"expected 'Dimension 2' or 'Dimension 3', found {value}", path, numbers[at])
            dimension = value
            i = first
            continue
        if value < 0 or first + value > len(content):
            raise FormatError(f"section '{keyword}' declares {value} rows, but "
                              f"{len(content) - first} lines follow", path, numbers[at])
        block = content[first:first + value]
        block_lines = numbers[first:first + value]
        if name == "vertices" or name in _MEDIT_ELEMENTS:
            width = dimension if name == "vertices" else _MEDIT_ELEMENTS[name]
            what = f"{width} {'coordinates' if name == 'vertices' else 'vertex indices'} and a reference"
            dtype = np.float64 if name == "vertices" else np.int64
            # The reference column (and anything after it) is ignored.
            values = _read_table(block, block_lines, width, dtype, path,
                                 lambda k: f"'{keyword}' row: expected {what}, found '{shown(block[k])}'")
            if name == "vertices":
                V = values
            else:
                elements[name] = values  # counting from 1, as written, until checked
                element_lines[name] = np.asarray(block_lines, dtype=np.int64)
        # Other sections (Edges, Corners, Normals, ...) are skipped: one row per line.
        i = first + value
    if V is None:
        raise FormatError("no 'Vertices' section", path)
    if not any(len(e) for e in elements.values()):
        raise FormatError("no 'Triangles' or 'Tetrahedra' rows: the file has no elements", path)
    for name, E in elements.items():
        _check_range(E.ravel(), len(V), element_lines[name], E.shape[1], path, 1, f"'{name.capitalize()}' row")
        elements[name] = E - 1  # MEDIT counts vertices from 1
    return MeshData(vertices=V, triangles=elements.get("triangles"), tetrahedra=elements.get("tetrahedra"),
                    path=path)


def _write_medit(path: str, V: np.ndarray, F: np.ndarray, T: np.ndarray) -> None:
    parts = ["MeshVersionFormatted 2\nDimension 3\n", f"Vertices\n{len(V)}\n", format_rows("%s %s %s 0\n", V, len(V))]
    if len(F):
        parts += [f"Triangles\n{len(F)}\n", format_rows("%s %s %s 0\n", F + 1, len(F))]
    if len(T):
        parts += [f"Tetrahedra\n{len(T)}\n", format_rows("%s %s %s %s 0\n", T + 1, len(T))]
    parts.append("End\n")
    write_text(path, "".join(parts))


# ---------------------------------------------------------------------------- meshio formats
def _meshio_reader(file_format: str) -> Callable[[str], MeshData]:
    """Reader through meshio's per-format module ``meshio.<file_format>``.

    Not ``meshio.read``: on a malformed file it prints and calls ``sys.exit``.
    """

    def read(path: str) -> MeshData:
        module = getattr(require("meshio", feature=f"reading {file_format} meshes"), file_format)
        if not os.path.isfile(path):
            raise FormatError("cannot read the file: no such file" if not os.path.exists(path)
                              else "cannot read the file: not a regular file", path)
        try:
            # meshio's ASCII-STL sniffing multiplies a uint32 header that may overflow: harmless.
            with np.errstate(over="ignore"):
                mesh = module.read(path)
        except Exception as exc:  # noqa: BLE001 - meshio's parsers raise assorted types on malformed input
            detail = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            raise FormatError(f"meshio cannot read it as {file_format}: {detail}", path) from exc
        V = np.asarray(mesh.points, dtype=np.float64)
        triangles, tets, seen = [], [], []
        for block in mesh.cells:
            data = np.asarray(block.data, dtype=np.int64)
            seen.append(block.type)
            if block.type == "triangle":
                triangles.append(data)
            elif block.type == "tetra":
                tets.append(data)
            elif block.type == "quad" or block.type.startswith("polygon"):
                triangles.append(_fan_triangulate(data.ravel(), np.full(len(data), data.shape[1])))
        F = np.concatenate(triangles) if triangles else np.zeros((0, 3), np.int64)
        T = np.concatenate(tets) if tets else np.zeros((0, 4), np.int64)
        if len(F) + len(T) == 0:
            raise FormatError(f"no triangles or tetrahedra (cell types found: {', '.join(seen) or 'none'}): "
                              f"the file has no elements", path)
        for name, E in (("triangle", F), ("tetrahedron", T)):
            if len(E) and (E.min() < 0 or E.max() >= len(V)):
                raise FormatError(f"a {name} refers to vertex {int(E.max() if E.max() >= len(V) else E.min())}, "
                                  f"but the file has {len(V)} vertices", path)
        return MeshData(vertices=V, triangles=F, tetrahedra=T, path=path)

    return read


def _meshio_writer(file_format: str, gmsh_tags: bool = False,
                   **options) -> Callable[[str, np.ndarray, np.ndarray, np.ndarray], None]:
    """Writer through ``meshio.<file_format>.write(path, mesh, **options)``."""

    def write(path: str, V: np.ndarray, F: np.ndarray, T: np.ndarray) -> None:
        meshio = require("meshio", feature=f"writing {file_format} meshes")
        # int32 where it fits: PLY has no 64-bit integers and meshio warns when it casts.
        index_type = np.int32 if len(V) < 2**31 else np.int64
        cells = [(kind, E.astype(index_type)) for kind, E in (("triangle", F), ("tetra", T)) if len(E)]
        cell_data = {}
        if gmsh_tags:
            # gmsh wants physical and geometrical tags per element; 0 means "none" (and keeps meshio quiet).
            cell_data = {tag: [np.zeros(len(E), dtype=np.int32) for _, E in cells]
                         for tag in ("gmsh:physical", "gmsh:geometrical")}
        try:
            getattr(meshio, file_format).write(path, meshio.Mesh(V, cells, cell_data=cell_data), **options)
        except OSError:
            raise
        except Exception as exc:  # noqa: BLE001 - meshio's writers raise assorted types
            raise WriteFailed(f"meshio cannot write it as {file_format}: {type(exc).__name__}: {exc}") from exc

    return write


# ---------------------------------------------------------------------------- registry
@dataclass(frozen=True)
class MeshFormat:
    """One mesh file format: its name, extensions, reader and writer.

    ``read(path) -> MeshData``; ``write(path, V (n, 3), F (f, 3), T (t, 4))``
    writes 0-based int64 elements (empty arrays when absent) to ``path``.
    ``tetrahedra`` says whether the format can store tetrahedra.
    """

    name: str
    extensions: tuple[str, ...]
    read: Callable[[str], MeshData]
    write: Callable[[str, np.ndarray, np.ndarray, np.ndarray], None]
    tetrahedra: bool


_FORMATS: dict[str, MeshFormat] = {}


def register_format(name: str, extensions: Sequence[str], read: Callable[[str], MeshData],
                    write: Callable[[str, np.ndarray, np.ndarray, np.ndarray], None], *,
                    tetrahedra: bool) -> MeshFormat:
    """Make :func:`read_mesh` and :func:`write_mesh` handle files ending in ``extensions``.

    Parameters
    ----------
    name : str
        Readable format name, for messages.
    extensions : sequence of str
        File name endings with the dot, e.g. ``(".obj",)``; matched case-insensitively.
        A later registration of the same extension replaces the earlier one.
    read : callable
        ``read(path: str) -> MeshData``; raises FormatError on malformed files.
    write : callable
        ``write(path: str, V (n, 3) float, F (f, 3) int64, T (t, 4) int64)``.
    tetrahedra : bool
        Whether the format stores tetrahedra (writing them elsewhere is refused).

    Returns
    -------
    MeshFormat
        The registered entry.
    """
    fmt = MeshFormat(name, tuple(e.lower() for e in extensions), read, write, tetrahedra)
    for ext in fmt.extensions:
        _FORMATS[ext] = fmt
    return fmt


def supported_extensions() -> list[str]:
    """The file extensions :func:`read_mesh` and :func:`write_mesh` accept, sorted."""
    return sorted(_FORMATS)


register_format("Wavefront OBJ", [".obj"], _read_obj, _write_obj, tetrahedra=False)
register_format("OFF", [".off"], _read_off, _write_off, tetrahedra=False)
register_format("MEDIT", [".mesh"], _read_medit, _write_medit, tetrahedra=True)
register_format("PLY", [".ply"], _meshio_reader("ply"), _meshio_writer("ply"), tetrahedra=False)
register_format("STL", [".stl"], _meshio_reader("stl"), _meshio_writer("stl"), tetrahedra=False)
# gmsh 2.2 ASCII: it holds triangles and tetrahedra together without gmsh's entity tables.
register_format("gmsh", [".msh"], _meshio_reader("gmsh"),
                _meshio_writer("gmsh", gmsh_tags=True, fmt_version="2.2", binary=False), tetrahedra=True)
register_format("VTK", [".vtk"], _meshio_reader("vtk"), _meshio_writer("vtk"), tetrahedra=True)
register_format("VTK XML", [".vtu"], _meshio_reader("vtu"), _meshio_writer("vtu"), tetrahedra=True)


def format_for(path: str) -> MeshFormat:
    """The registered format of ``path``'s extension (:func:`register_format`), or FormatError naming the known ones."""
    ext = split_extension(path)[1]
    fmt = _FORMATS.get(ext)
    if fmt is None:
        raise FormatError(f"unknown mesh format '{ext or '(no extension)'}': supported extensions are "
                          f"{', '.join(supported_extensions())}", path)
    return fmt


# ---------------------------------------------------------------------------- public API
def read_mesh(path: PathLike) -> MeshData:
    """Read a triangle or tetrahedral mesh, choosing the format by extension.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.obj``, ``.off``, ``.mesh`` (MEDIT), ``.ply``, ``.stl``, ``.msh``
        (gmsh), ``.vtk`` or ``.vtu`` file (see :func:`supported_extensions`).
        OBJ and OFF polygons are fan-triangulated; OBJ ``v/vt/vn`` corners and
        negative (relative) indices are understood. An OBJ ``v`` line holds
        ``x y z``, ``x y z w`` or ``x y z r g b``; ``w`` and colours are dropped.

    Returns
    -------
    MeshData
        Vertices ``(n, 3)`` (``(n, 2)`` only where the file stores 2-D points),
        triangles ``(f, 3)`` and tetrahedra ``(t, 4)`` as 0-based int64.
        Coordinates are not validated: NaN passes through.

    Raises
    ------
    FormatError
        Unknown extension, missing or unreadable file, a malformed line (the
        message gives ``file:line:``), an index past the vertices, or a file
        with no triangles or tetrahedra.
    InputError
        ``path`` is not a path (a list, a dict, None, ...).

    Examples
    --------
    >>> import tempfile, os
    >>> p = os.path.join(tempfile.mkdtemp(), "tri.obj")
    >>> _ = open(p, "w").write("v 0 0 0\\nv 1 0 0\\nv 0 1 0\\nf 1 2 3\\n")
    >>> m = read_mesh(p)
    >>> m.vertices.shape, m.triangles.tolist(), m.dim
    ((3, 3), [[0, 1, 2]], 2)
    """
    path = as_path(path)
    fmt = format_for(path)
    if os.path.isdir(path):
        raise FormatError("cannot read the file: it is a folder", path)
    return fmt.read(path)


def write_mesh(path: PathLike, V, F=None, T=None) -> None:
    """Write a mesh, choosing the format by extension, replacing ``path`` atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target file; its extension picks the format (see :func:`supported_extensions`).
    V : (n, 2) or (n, 3) float
        Vertex positions; 2-D positions are written with z = 0.
    F : (f, 3) int or None
        Triangles, 0-based. None means none.
    T : (t, 4) int or None
        Tetrahedra, 0-based. None means none. Only ``.mesh``, ``.msh``,
        ``.vtk`` and ``.vtu`` store them.

    Raises
    ------
    MeshError
        ``V`` not numbers or not (n, 2) or (n, 3); ``F`` or ``T`` of the wrong
        shape, not integer or out of range; neither triangles nor tetrahedra given.
    InputError
        ``path`` is not a path.
    FormatError
        Unknown extension, tetrahedra for a surface-only format, or the file
        cannot be written (nothing is left at ``path`` then).

    Examples
    --------
    >>> import tempfile, os
    >>> p = os.path.join(tempfile.mkdtemp(), "tri.off")
    >>> write_mesh(p, [[0., 0.], [1., 0.], [0., 1.]], [[0, 1, 2]])
    >>> read_mesh(p).vertices.tolist()
    [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
    """
    target = as_path(path)
    fmt = format_for(target)
    V = float_array(V, "V", MeshError)
    if V.ndim != 2 or V.shape[1] not in (2, 3):
        raise MeshError(f"V must have shape (n, 2) or (n, 3), got {V.shape}")
    F = _index_block(F, "F", 3, len(V))
    T = _index_block(T, "T", 4, len(V))
    if len(F) + len(T) == 0:
        raise MeshError("nothing to write: give triangles F or tetrahedra T")
    if len(T) and not fmt.tetrahedra:
        raise FormatError(f"{fmt.name} files store no tetrahedra; write them to one of "
                          f"{', '.join(sorted(e for e, f in _FORMATS.items() if f.tetrahedra))}", target)
    if V.shape[1] == 2:
        V = np.hstack([V, np.zeros((len(V), 1))])  # a new array: the caller's V is untouched
    atomic_write(target, lambda tmp: fmt.write(tmp, V, F, T))
