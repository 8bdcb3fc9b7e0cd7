"""Fuzzing every parser: random bytes and mutated files give a valid result or a ``BBWError``, nothing else.

Readers covered: OBJ, OFF, MEDIT ``.mesh`` (ours), PLY / STL / gmsh / VTK / VTU (meshio behind our
wrapper), TGF, DMAT, CSV, NPY, glTF / GLB (:class:`bbweights.io.GltfAsset` and what it decodes) and
the JSON weight constraints (``WeightConstraints.from_dict`` / ``from_file``). Inputs:

* random bytes, and random lines of each format's own tokens, written with the right extension;
* mutations (byte flips, truncations, duplicated, deleted or swapped lines, inserted or replaced
  tokens: huge numbers, NaN / inf, negative and huge indices, odd whitespace) of small files made
  here and of the real files in ``../shared/data`` (skipped, with the reason, where they are absent);
* for glTF and the constraints, mutations of the JSON document itself (a value replaced by another
  type, a huge or negative number, a key deleted), so that they get past the JSON parser.

A valid result is checked for its invariants (shapes, dtypes, indices in range). Hypothesis runs
``derandomize=True`` without a database: the same examples on every run. ``BBW_FUZZ_EXAMPLES=k``
multiplies every example count by ``k`` for a longer search. Hangs: every example runs under a
wall-clock alarm (:data:`HANG_S`) besides Hypothesis' deadline. The parsers are Python and numpy;
the native code they reach is numpy's (``loadtxt``, ``frombuffer``, ``as_strided`` in the glTF
accessor decoder, whose bounds are checked before it) and, for the meshio formats, meshio's numpy
and XML / zlib calls: a crash would kill the test run. None was seen.
"""
from __future__ import annotations

import contextlib
import copy
import functools
import json
import os
import re
import signal
import struct
import warnings
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from bbweights.errors import BBWError, InputError  # noqa: E402
from bbweights.io import TGF, GltfAsset, MeshData, read_dmat, read_matrix, read_mesh, read_tgf  # noqa: E402
from bbweights.methods.constraints import WeightConstraints  # noqa: E402

from tests.conftest import DATA  # noqa: E402

from . import gltf_assets  # noqa: E402

SCALE = max(1, int(os.environ.get("BBW_FUZZ_EXAMPLES", "1")))
HANG_S = 20.0  # an example taking longer than this is a hang, whatever the machine
MAX_BYTES = 4096  # random inputs; mutations of a file grow it by a few lines at most


def fuzz(examples: int):
    """Hypothesis settings of a fuzz test: reproducible, ``examples`` examples (times ``SCALE``)."""
    return settings(max_examples=examples * SCALE, derandomize=True, database=None,
                    deadline=timedelta(seconds=5), print_blob=False,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much, HealthCheck.large_base_example])


class Hang(Exception):
    """An example ran past HANG_S."""


@contextlib.contextmanager
def time_limit(seconds: float = HANG_S):
    """Raise Hang in the body after ``seconds`` (SIGALRM, main thread only; elsewhere no limit)."""
    if not hasattr(signal, "setitimer"):
        yield
        return

    def alarm(signum, frame):
        raise Hang(f"the example ran longer than {seconds} s")

    try:
        previous = signal.signal(signal.SIGALRM, alarm)
    except ValueError:  # not the main thread
        yield
        return
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


# ---------------------------------------------------------------------------- what a valid result is
def check_mesh(m):
    assert isinstance(m, MeshData)
    V, F, T = m.vertices, m.triangles, m.tetrahedra
    assert V.dtype == np.float64 and V.ndim == 2 and V.shape[1] in (2, 3)
    assert F.dtype == np.int64 and F.ndim == 2 and F.shape[1] == 3
    assert T.dtype == np.int64 and T.ndim == 2 and T.shape[1] == 4
    assert len(F) + len(T) > 0
    for E in (F, T):
        assert E.size == 0 or (E.min() >= 0 and E.max() < len(V))
    # Coordinates are not validated by the readers (NaN is left to the validation layer): no check.


def check_tgf(t):
    assert isinstance(t, TGF)
    C = t.joints
    assert C.dtype == np.float64 and C.ndim == 2 and C.shape[1] in (2, 3) and len(C) >= 1
    for E in (t.bones, t.pseudo_edges, t.cage_edges):
        assert E.dtype == np.int64 and E.ndim == 2 and E.shape[1] == 2
        assert E.size == 0 or (E.min() >= 0 and E.max() < len(C))


def check_matrix(A):
    assert isinstance(A, np.ndarray) and A.dtype == np.float64 and A.ndim == 2 and A.flags.c_contiguous


def check_gltf(asset):
    assert isinstance(asset, GltfAsset)
    n_nodes = len(asset.parents)
    for i in range(len(asset.document.get("accessors", []))):
        a = asset.accessor(i)
        assert a.ndim == 2 and a.dtype in (np.float64, np.int64)
    try:
        skinned = asset.skinned_primitives()
    except InputError:  # no skinned mesh in the default scene: a documented refusal
        skinned = []
    for p in skinned:
        n = len(p.positions)
        assert p.positions.shape == (n, 3) and p.positions.dtype == np.float64
        assert p.triangles.ndim == 2 and p.triangles.shape[1] == 3
        assert p.triangles.size == 0 or (p.triangles.min() >= 0 and p.triangles.max() < n)
        assert p.joints.shape == p.weights.shape and p.joints.shape[0] == n
        assert p.joints.size == 0 or (p.joints.min() >= 0 and p.joints.max() < p.n_joints)
        assert p.dense_weights().shape == (n, p.n_joints)
    for p in asset.rigid_primitives():
        n = len(p.positions)
        assert p.world.shape == (n, 3)
        assert p.triangles.size == 0 or (p.triangles.min() >= 0 and p.triangles.max() < n)
    for s in asset.skins:
        assert s.inverse_bind.shape == (len(s.joints), 4, 4)
        assert s.joints.min() >= 0 and s.joints.max() < n_nodes
    assert asset.global_matrices().shape == (n_nodes, 4, 4)


def check_constraints(c):
    assert isinstance(c, WeightConstraints)
    v = c.fixed_vertices
    assert v.dtype == np.int64 and v.ndim == 1 and (v.size == 0 or v.min() >= 0)
    assert c.fixed_weights.ndim == 2 and c.fixed_weights.shape[0] == len(v)
    assert np.all(np.isfinite(c.fixed_weights))
    for b in c.bounds:
        assert b.vertices.dtype == np.int64 and b.vertices.ndim == 1 and b.vertices.min() >= 0
        assert isinstance(b.lower, float) and isinstance(b.upper, float)
        assert not (np.isnan(b.lower) or np.isnan(b.upper))
        assert b.handles is None or (b.handles.dtype == np.int64 and b.handles.min() >= 0)
    for r in c.equalities + c.inequalities:
        assert isinstance(r.handle, int) and not isinstance(r.handle, bool) and r.handle >= 0
        assert r.vertices.dtype == np.int64 and r.vertices.min() >= 0
        assert r.coefficients.shape == r.vertices.shape and np.all(np.isfinite(r.coefficients))
        assert isinstance(r.rhs, float) and not np.isnan(r.rhs)


def _read_gltf(path):
    return GltfAsset.read(path)


READERS = {
    ".obj": (read_mesh, check_mesh), ".off": (read_mesh, check_mesh), ".mesh": (read_mesh, check_mesh),
    ".ply": (read_mesh, check_mesh), ".stl": (read_mesh, check_mesh), ".msh": (read_mesh, check_mesh),
    ".vtk": (read_mesh, check_mesh), ".vtu": (read_mesh, check_mesh),
    ".tgf": (read_tgf, check_tgf), ".dmat": (read_dmat, check_matrix),
    ".csv": (read_matrix, check_matrix), ".npy": (read_matrix, check_matrix),
    ".glb": (_read_gltf, check_gltf), ".gltf": (_read_gltf, check_gltf),
    ".json": (WeightConstraints.from_file, check_constraints),
}


def outcome(path: Path, data: bytes) -> str:
    """Write ``data`` to ``path``, read it with the reader of its extension; 'valid' or 'refused'.

    Anything but a valid result or a BBWError propagates and fails the test; so do numpy's
    RuntimeWarnings (an overflowing cast, an invalid value), which hide wrong numbers.
    """
    path.write_bytes(data)
    read, check = READERS[path.suffix]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        warnings.simplefilter("error", RuntimeWarning)
        with time_limit():
            try:
                result = read(path)
                # The glTF accessors, skins and primitives are decoded lazily: the check reads them.
                check(result)
            except BBWError:
                return "refused"
    return "valid"


# ---------------------------------------------------------------------------- small files made here
SMALL = {
    "quad.obj": b"# a quad, a triangle with v/vt/vn corners and a relative index\n"
                b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0 1.0\nvt 0 0\nvn 0 0 1\n"
                b"f 1 2 3 4\nf 1/1/1 2//1 -2\ng group\nusemtl m\ns off\n",
    "colour.obj": b"v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0 0 1\nf 1 2 3\n",
    "tri.off": b"OFF\n# comment\n4 2 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 1 2\n4 0 1 2 3 255 0 0\n",
    "coff.off": b"COFF 3 1 0\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n0 1 0 0 0 255 255\n3 0 1 2\n",
    "tets.mesh": b"MeshVersionFormatted 2\nDimension 3\nVertices\n5\n0 0 0 0\n1 0 0 0\n0 1 0 0\n0 0 1 0\n"
                 b"1 1 1 0\nEdges\n1\n1 2 0\nTriangles\n2\n1 2 3 0\n1 2 4 0\nTetrahedra\n2\n1 2 3 4 0\n"
                 b"2 3 4 5 0\nEnd\n",
    "flat.mesh": b"MeshVersionFormatted 1\nDimension\n2\nVertices 3\n0 0 1\n1 0 1\n0 1 1\nTriangles 1\n1 2 3 7\n",
    "rig.tgf": b"1 0 0 0\n2 1 0 0\n3 1 1 0 9 9\n4 2 2 2\n#\n1 2\n2 3 1 0 0\n3 4 0 1 0\n1 4 0 0 1\n#\n",
    "points.tgf": b"1 0.5 1.5\n2 2.5 3.5\n#\n#\n",
    "ascii.dmat": b"2 3\n1\n2\n3\n4\n5\n6\n",
    "binary.dmat": b"0 0\n2 2\n" + struct.pack("<4d", 1.0, -0.0, 5e-324, 1e308),
    "w.csv": b"0.5,0.5\n1,0\n-0.0,1e-300\n",
}


def _npy(A) -> bytes:
    import io
    buf = io.BytesIO()
    np.save(buf, np.asarray(A), allow_pickle=False)
    return buf.getvalue()


SMALL["w.npy"] = _npy(np.arange(6.0).reshape(3, 2))
SMALL["v.npy"] = _npy(np.array([1, 2, 3], dtype=np.int16))

SHARED = ["woody.obj", "woody-cage.obj", "big-buck-bunny.obj", "hand.mesh", "bunny.mesh", "woody.tgf",
          "woody-cage.tgf", "hand.tgf", "bunny-points.tgf", "hand-pose.dmat", "fox.glb", "robot-expressive.glb"]

CONSTRAINTS = {
    "fixed": [{"vertices": [4, 5], "weights": [[0.5, 0.5, 0], [1, 0, 0]]}],
    "bounds": [{"vertices": [7, 8], "handle": 0, "lower": 0.2, "upper": 0.6}, {"vertices": [1]},
               {"vertices": [2], "handle": [0, 2], "upper": 0.5}],
    "equalities": [{"handle": 1, "vertices": [3, 9], "coefficients": [1, -1], "rhs": 0}],
    "inequalities": [{"handle": 0, "vertices": [12], "coefficients": [1], "rhs": 0.3}],
}


def synthetic_glb() -> bytes:
    synth = gltf_assets.build()
    return gltf_assets.glb_bytes(json.loads(json.dumps(synth.document)), synth.buffer)


@functools.lru_cache(maxsize=None)
def small_bytes(name: str) -> bytes:
    if name == "synthetic.glb":
        return synthetic_glb()
    if name == "constraints.json":
        return json.dumps(CONSTRAINTS, indent=1).encode()
    return SMALL[name]


def shared_bytes(name: str) -> bytes:
    p = DATA / name
    if not p.is_file():
        pytest.skip(f"shared test data {p} is absent")
    return _file_bytes(p)


@functools.lru_cache(maxsize=None)
def _file_bytes(path: Path) -> bytes:
    return path.read_bytes()


# ---------------------------------------------------------------------------- mutations
TOKENS = [b"nan", b"NaN", b"-nan", b"inf", b"-inf", b"Infinity", b"1e309", b"-1e309", b"1e-400", b"-0", b"0",
          b"-1", b"1", b"2", b"3", b"255", b"256", b"65536", b"2147483648", b"4294967296", b"9007199254740993",
          b"9223372036854775807", b"9223372036854775808", b"-9223372036854775808", b"-9223372036854775809",
          b"18446744073709551616", b"1" * 40, b"0x10", b"1_000", b"1.5", b"+", b"-", b".", b"e", b"1e", b"#",
          b"/", b"//", b"1/2/3", b"1//", b"-1/-1/-1", b"v", b"f", b"vt", b"OFF", b"End", b"Vertices",
          b"Triangles", b"Tetrahedra", b"Dimension", b"\t", b"\r", b"\x00", b"\xff", b"\xc3\xa9",
          b"\xc2\xa0", b"\x0b", b"\x0c", b"\x1c", b"\xc2\x85", b"\xe2\x80\xa8", b",", b",,", b"\"", b"{", b"]"]

token = st.one_of(st.sampled_from(TOKENS),
                  st.integers(-2**70, 2**70).map(lambda i: str(i).encode()),
                  st.floats(allow_nan=True, allow_infinity=True).map(lambda x: repr(x).encode()),
                  st.binary(min_size=1, max_size=6))


class Mutant:
    """A mutated input and the mutations that made it; its repr (what Hypothesis prints) is the recipe."""

    def __init__(self, data, ops: list):
        self.data, self.ops = data, ops

    def __repr__(self) -> str:
        size = f"{len(self.data)} bytes" if isinstance(self.data, bytes) else "document"
        return f"<{size} after {'; '.join(self.ops)}>"


@st.composite
def mutated(draw, base: bytes, max_ops: int = 4) -> Mutant:
    """``base`` after 1 to ``max_ops`` mutations at drawn places."""
    data, ops = bytes(base), []
    for _ in range(draw(st.integers(1, max_ops))):
        op = draw(st.sampled_from(["flip", "set", "truncate", "dup", "delete", "swap", "insert", "replace",
                                   "garbage", "repeat"]))
        if op in ("flip", "set", "truncate"):
            if not data:
                continue
            at = draw(st.integers(0, len(data) - 1))
            if op == "truncate":
                data = data[:at]
                ops.append(f"truncate at byte {at}")
            else:
                new = data[at] ^ (1 << draw(st.integers(0, 7))) if op == "flip" else draw(st.integers(0, 255))
                ops.append(f"byte {at}: {data[at]:#04x} -> {new:#04x}")
                data = data[:at] + bytes([new]) + data[at + 1:]
            continue
        lines = data.split(b"\n")
        i = draw(st.integers(0, len(lines) - 1))
        if op == "dup":
            lines.insert(i, lines[i])
            ops.append(f"line {i + 1} doubled")
        elif op == "delete":
            del lines[i]
            ops.append(f"line {i + 1} deleted")
        elif op == "swap":
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
            ops.append(f"lines {i + 1} and {j + 1} swapped")
        elif op == "garbage":
            lines.insert(i, b" ".join(draw(st.lists(token, min_size=1, max_size=6))))
            ops.append(f"line {lines[i][:80]!r} inserted before line {i + 1}")
        elif op == "repeat":  # one line holding many copies of one of its tokens
            words = lines[i].split() or [b"1"]
            word, times = draw(st.sampled_from(words)), draw(st.integers(2, 300))
            lines[i] = lines[i] + b" " + b" ".join([word] * times)
            ops.append(f"line {i + 1} extended by {times} x {word[:20]!r}")
        else:
            words = lines[i].split(b" ")
            j = draw(st.integers(0, len(words)))
            new = draw(token)
            if op == "insert" or j == len(words):
                words.insert(j, new)
                ops.append(f"line {i + 1}: {new!r} inserted as word {j + 1}")
            else:
                ops.append(f"line {i + 1}: word {j + 1} {words[j][:20]!r} -> {new!r}")
                words[j] = new
            lines[i] = b" ".join(words)
        data = b"\n".join(lines)
    return Mutant(data, ops)


FORMAT_TOKENS = {
    ".obj": [b"v", b"f", b"vt", b"vn", b"g", b"1", b"2", b"3", b"-1", b"0", b"1/1", b"2//2", b"0.5", b"nan"],
    ".off": [b"OFF", b"COFF", b"3", b"4", b"0", b"1", b"2", b"-1", b"0.5", b"255"],
    ".mesh": [b"MeshVersionFormatted", b"Dimension", b"Vertices", b"Triangles", b"Tetrahedra", b"Edges",
              b"End", b"1", b"2", b"3", b"4", b"0", b"-1", b"0.5"],
    ".tgf": [b"#", b"1", b"2", b"3", b"0", b"-1", b"0.5", b"nan"],
    ".dmat": [b"0", b"1", b"2", b"3", b"0.5", b"-1", b"nan"],
    ".csv": [b"0", b"1", b",", b"0.5", b"-1", b"nan", b" "],
    ".json": [b"{", b"}", b"[", b"]", b":", b",", b"\"fixed\"", b"\"bounds\"", b"\"vertices\"", b"\"handle\"",
              b"\"weights\"", b"1", b"-1", b"0.5", b"null", b"true"],
}


@st.composite
def format_text(draw, ext: str) -> bytes:
    """Lines made of the format's own keywords and numbers: random files that get past the first line."""
    words = st.one_of(st.sampled_from(FORMAT_TOKENS.get(ext, [b"0", b"1"])), token)
    lines = draw(st.lists(st.lists(words, max_size=8).map(b" ".join), max_size=24))
    return b"\n".join(lines)[:MAX_BYTES]


# ---------------------------------------------------------------------------- random bytes
@pytest.mark.parametrize("ext", sorted(READERS))
@fuzz(80)
@given(data=st.data())
def test_random_bytes_are_read_or_refused(folder, ext, data):
    raw = data.draw(st.one_of(st.binary(max_size=MAX_BYTES), format_text(ext)), label="file")
    outcome(folder / f"random{ext}", raw)


# ---------------------------------------------------------------------------- mutations of small files
SMALL_NAMES = sorted(SMALL) + ["synthetic.glb", "constraints.json"]


@pytest.mark.parametrize("name", SMALL_NAMES)
def test_the_small_files_are_valid(folder, name):
    assert outcome(folder / f"base{Path(name).suffix}", small_bytes(name)) == "valid"


@pytest.mark.parametrize("name", SMALL_NAMES)
@fuzz(200)
@given(data=st.data())
def test_mutations_of_small_files_are_read_or_refused(folder, name, data):
    outcome(folder / f"small{Path(name).suffix}", data.draw(mutated(small_bytes(name)), label="file").data)


# ---------------------------------------------------------------------------- mutations of real files
@pytest.mark.parametrize("name", SHARED)
@fuzz(60)
@given(data=st.data())
def test_mutations_of_shared_files_are_read_or_refused(folder, name, data):
    base = shared_bytes(name)
    outcome(folder / f"shared{Path(name).suffix}", data.draw(mutated(base, max_ops=3), label="file").data)


# ---------------------------------------------------------------------------- JSON-level mutations
json_value = st.one_of(
    st.none(), st.booleans(),
    st.sampled_from([0, 1, -1, 2, 3, 4, 5, 6, 255, 5120, 5121, 5123, 5125, 5126, 34962, 2**31, 2**32, 2**53,
                     2**63, 2**64, -2**63, 10**12, 0.5, -0.0, 1e308, float("nan"), float("inf"), "", "VEC3",
                     "MAT4", "SCALAR", "x", [], {}, [0], [0, 0, 0], [1, 0, 0, 0], [float("nan")] * 4]),
    st.integers(-2**66, 2**66), st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6),
    st.lists(st.integers(-3, 40), max_size=5), st.lists(st.floats(allow_nan=True), max_size=5),
    st.dictionaries(st.sampled_from(["uri", "count", "byteLength", "nodes", "x"]), st.integers(-2, 9),
                    max_size=2))


def _paths(obj, prefix=()):
    """Every path (tuple of keys / indices) into a JSON value, the value itself excluded."""
    items = obj.items() if isinstance(obj, dict) else enumerate(obj) if isinstance(obj, list) else ()
    for k, v in items:
        yield prefix + (k,)
        yield from _paths(v, prefix + (k,))


@st.composite
def mutated_json(draw, doc, max_ops: int = 3) -> Mutant:
    """A deep copy of ``doc`` with 1 to ``max_ops`` values replaced, deleted or duplicated."""
    doc, ops = copy.deepcopy(doc), []
    for _ in range(draw(st.integers(1, max_ops))):
        paths = list(_paths(doc))
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        key, old = path[-1], parent[path[-1]]
        op = draw(st.sampled_from(["replace", "replace", "nudge", "delete", "duplicate"]))
        where = "".join(f"[{k!r}]" for k in path)
        if op == "nudge" and isinstance(old, int) and not isinstance(old, bool):
            parent[key] = old + draw(st.sampled_from([-1, 1, -old - 1, 2**32, 2**63]))
        elif op == "delete":
            del parent[key]
        elif op == "duplicate" and isinstance(parent, list):
            parent.insert(key, copy.deepcopy(old))
        else:
            parent[key] = copy.deepcopy(draw(json_value))  # the pool's lists must not change under later edits
        ops.append(f"{where} deleted" if op == "delete" else f"{where} doubled" if op == "duplicate"
                   and isinstance(parent, list) else f"{where} = {_short(parent[key])}")
    return Mutant(doc, ops)


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _split_glb(data: bytes) -> tuple[dict, bytes]:
    (json_length,) = struct.unpack_from("<I", data, 12)
    doc = json.loads(data[20:20 + json_length].rstrip(b"\0 ").decode("utf-8"))
    at = 20 + json_length
    binary = data[at + 8:at + 8 + struct.unpack_from("<I", data, at)[0]] if at + 8 <= len(data) else b""
    return doc, binary


@functools.lru_cache(maxsize=None)
def _document(base: bytes) -> tuple[dict, bytes]:
    return _split_glb(base)  # mutated_json copies the document before it edits it


def _gltf_document_mutations(folder, base: bytes, data) -> None:
    doc, binary = _document(base)
    outcome(folder / "doc.glb", gltf_assets.glb_bytes(data.draw(mutated_json(doc), label="document").data, binary))


@fuzz(200)
@given(data=st.data())
def test_gltf_document_mutations_are_read_or_refused(folder, data):
    _gltf_document_mutations(folder, small_bytes("synthetic.glb"), data)


@pytest.mark.parametrize("name", ["fox.glb", "robot-expressive.glb"])  # large documents: fewer examples
@fuzz(60)
@given(data=st.data())
def test_shared_gltf_document_mutations_are_read_or_refused(folder, name, data):
    _gltf_document_mutations(folder, shared_bytes(name), data)


@fuzz(400)
@given(doc=st.one_of(mutated_json(CONSTRAINTS, max_ops=4).map(lambda m: m.data),
                     st.recursive(json_value, lambda inner: st.one_of(
                         st.lists(inner, max_size=4),
                         st.dictionaries(st.sampled_from(["fixed", "bounds", "equalities", "inequalities",
                                                          "vertices", "weights", "handle", "lower", "upper",
                                                          "coefficients", "rhs"]), inner, max_size=4)),
                                  max_leaves=12)))
def test_constraint_documents_are_read_or_refused(doc):
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        with time_limit():
            try:
                c = WeightConstraints.from_dict(doc)
            except BBWError:
                return
    check_constraints(c)


# ---------------------------------------------------------------------------- what the fuzzing found
@pytest.mark.parametrize("doc, match", [
    # Before: accepted, with a negative handle or a wrapped-around vertex -9223372036854775808.
    ({"bounds": [{"vertices": [1], "handle": -1}]}, r"bounds\[0\]\.handle must be an index or a non-empty list of "
                                                    r"handle indices .*got -1"),
    ({"bounds": [{"vertices": [2**63]}]}, r"bounds\[0\]\.vertices must be a non-empty list of vertex indices "
                                          r"\(integers from 0 to 2\*\*63 - 1\), got \[9223372036854775808\]"),
    ({"equalities": [{"handle": True, "vertices": [1], "coefficients": [1]}]}, r"handle must be a handle index"),
    # Before: accepted, the string read as a number; the misspelt key ignored (upper stayed 1).
    ({"bounds": [{"vertices": [1], "upper": "0.5"}]}, r"bounds\[0\]\.upper must be a number, got '0\.5'"),
    ({"bounds": [{"vertices": [1], "uper": 0.5}]}, r"bounds\[0\] has unknown key\(s\) 'uper'; its keys are "
                                                   "vertices, handle, lower, upper"),
    # Before: ValueError, TypeError or OverflowError, outside the tree.
    ({"fixed": [{"vertices": [1, 2], "weights": [[0.5], [0.5, 0.5]]}]}, r"fixed\[0\]\.weights must be numbers"),
    ({"fixed": [{"vertices": [1], "weights": [["a"]]}]}, r"fixed\[0\]\.weights must be numbers, got \[\['a'\]\]"),
    ({"bounds": [{"vertices": [1], "handle": "a"}]}, r"bounds\[0\]\.handle must be"),
    ({"bounds": [{"vertices": [1], "handle": 2**64}]}, r"bounds\[0\]\.handle must be"),
    ({"bounds": [{"vertices": [1], "lower": 2**1100}]}, r"bounds\[0\]\.lower must be a number"),
    ({"equalities": [{"handle": 0, "vertices": [1], "coefficients": [{}]}]}, r"coefficients must be numbers"),
    ({1: [], "bounds": []}, r"unknown section\(s\) 1;"),
])
def test_constraint_documents_found_by_fuzzing(doc, match):
    with pytest.raises(InputError, match=match):
        WeightConstraints.from_dict(doc)


def test_constraints_still_read_their_documented_forms():
    c = WeightConstraints.from_dict(CONSTRAINTS)
    check_constraints(c)
    assert c.families() == ("fixed", "bounds", "equalities", "inequalities")
    assert c.bounds[2].handles.tolist() == [0, 2] and c.bounds[1].handles is None
    assert c.equalities[0].handle == 1 and c.inequalities[0].rhs == 0.3
    numpy_form = WeightConstraints.from_dict({"bounds": [{"vertices": np.array([3, 4]), "handle": np.int64(1)}],
                                              "equalities": [{"handle": np.int64(0), "vertices": np.array([1]),
                                                              "coefficients": np.array([2.0])}]})
    assert numpy_form.bounds[0].vertices.tolist() == [3, 4] and numpy_form.equalities[0].handle == 0


@pytest.mark.parametrize("order, shown", [("2", "'2' (a str)"), (2.0, "2.0 (a float)"), (True, "True (a bool)")])
def test_an_order_of_the_wrong_type_is_shown_with_its_type(order, shown):
    """order='2' was reported as 'got 2' (the registry) or raised TypeError (WeightProblem.build)."""
    from bbweights.methods.problem import WeightProblem
    from bbweights.methods.registry import get_method
    from bbweights.rig import Rig

    with pytest.raises(InputError, match=rf"takes order in \(2, 3\), got {re.escape(shown)}$"):
        get_method("bbw").check(Rig(joints=[[0, 0], [1, 0]]), order)
    with pytest.raises(InputError, match=rf"order must be 1, 2 or 3 .*, got {re.escape(shown)}$"):
        WeightProblem.build([[0, 0], [1, 0], [0, 1]], [[0, 1, 2]], [0], [[1.0]], order=order)
