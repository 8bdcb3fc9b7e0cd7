"""Matrices by extension: .dmat, .npy, .csv round trips, malformed files, atomic writes."""
from __future__ import annotations

import os

import numpy as np
import pytest

from bbweights.errors import FormatError, InputError
from bbweights.io import read_matrix, write_matrix
from bbweights.io import matrix as matrix_module

FORMATS = [".dmat", ".npy", ".csv"]


def awkward(rows: int, cols: int) -> np.ndarray:
    A = np.random.default_rng(rows * 7 + cols).standard_normal((rows, cols)) * 10.0 ** np.arange(-150, 150, 300 / cols)
    A.flat[0] = 0.1
    if A.size > 1:
        A.flat[1] = -0.0
    return A


@pytest.mark.parametrize("ext", FORMATS)
@pytest.mark.parametrize("shape", [(5, 3), (1, 1), (1, 4), (6, 1)])
def test_exact_round_trip(tmp_path, ext, shape):
    A = awkward(*shape)
    A0 = A.copy()
    p = tmp_path / f"w{ext}"
    write_matrix(p, A)
    np.testing.assert_array_equal(A, A0)
    B = read_matrix(p)
    assert B.dtype == np.float64 and B.shape == shape
    np.testing.assert_array_equal(B, A)
    assert np.signbit(B).tolist() == np.signbit(A).tolist()
    assert os.listdir(tmp_path) == [p.name]


@pytest.mark.parametrize("ext", FORMATS)
def test_one_dimensional_is_a_column_and_nan_survives(tmp_path, ext):
    p = tmp_path / f"v{ext}"
    write_matrix(str(p), [1.0, np.nan, -np.inf])
    B = read_matrix(str(p))
    assert B.shape == (3, 1)
    np.testing.assert_array_equal(B[:, 0], [1.0, np.nan, -np.inf])


def test_dmat_is_libigl_readable(tmp_path):
    igl = pytest.importorskip("igl")
    A = awkward(4, 2)
    write_matrix(tmp_path / "w.dmat", A)
    np.testing.assert_array_equal(igl.readDMAT(str(tmp_path / "w.dmat")), A)


def test_csv_text_and_lenient_reading(tmp_path):
    p = tmp_path / "w.csv"
    write_matrix(p, [[0.1, 2.0], [1e-20, -3.0]])
    assert p.read_text() == "0.1,2.0\n1e-20,-3.0\n"
    p.write_text(" 1, 2 \r\n\n3 ,4\n")
    np.testing.assert_array_equal(read_matrix(p), [[1, 2], [3, 4]])
    p.write_text("")
    assert read_matrix(p).shape == (0, 0)


def test_npy_integer_and_one_dimensional_arrays(tmp_path):
    np.save(tmp_path / "i.npy", np.arange(4, dtype=np.int32))
    B = read_matrix(tmp_path / "i.npy")
    assert B.dtype == np.float64 and B.tolist() == [[0.0], [1.0], [2.0], [3.0]]


@pytest.mark.parametrize("text, line, match", [
    ("1,2\n3\n", 2, "expected 2 comma-separated values as on the first row, found 1"),
    ("1,2\n\n3,x\n", 3, "expected a number, found 'x'"),
    ("1,,2\n", 1, "expected a number, found ''"),
])
def test_malformed_csv_names_the_line(tmp_path, text, line, match):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(FormatError, match=match) as info:
        read_matrix(p)
    assert str(info.value).startswith(f"{p}:{line}: ")


def test_bad_npy_files(tmp_path):
    np.save(tmp_path / "obj.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(FormatError, match="obj.npy"):
        read_matrix(tmp_path / "obj.npy")
    np.save(tmp_path / "cube.npy", np.zeros((2, 2, 2)))
    with pytest.raises(FormatError, match="1-D or 2-D numeric array, found shape \\(2, 2, 2\\)"):
        read_matrix(tmp_path / "cube.npy")
    (tmp_path / "text.npy").write_text("not numpy")
    with pytest.raises(FormatError, match="text.npy"):
        read_matrix(tmp_path / "text.npy")
    with pytest.raises(FormatError, match="cannot read"):
        read_matrix(tmp_path / "missing.npy")


def npy_header(shape, descr="<f8") -> bytes:
    """A version 1.0 .npy header (magic, length, dict padded to 64 bytes) declaring ``shape``."""
    text = f"{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape!r}, }}"
    text += " " * (-(len(text) + 11) % 64) + "\n"
    return b"\x93NUMPY\x01\x00" + len(text).to_bytes(2, "little") + text.encode("latin-1")


@pytest.mark.parametrize("data, match", [
    (b"", "not a readable .npy array"),                                            # numpy: EOFError
    (npy_header((3, 2)).replace(b"'descr': ", b"'descr': [ "), "not a readable .npy array"),  # tokenize.TokenError
    (npy_header((10**12,)) + b"\0" * 8, r"declares shape \(1000000000000,\).*but 8 bytes"),  # numpy: MemoryError
    (npy_header((2, 2)) + b"\0" * 24, r"declares shape \(2, 2\) of float64 \(32 bytes\), but 24 bytes"),
    (npy_header((2,)) + b"\0" * 24, "but 24 bytes"),                                # trailing bytes
    (npy_header((2,), descr="|O") + b"\0" * 16, "1-D or 2-D numeric array"),
])
def test_broken_npy_files_are_format_errors_before_any_allocation(tmp_path, data, match):
    p = tmp_path / "b.npy"
    p.write_bytes(data)
    with pytest.raises(FormatError, match=match) as info:
        read_matrix(p)
    assert info.value.path == str(p)


def test_npy_arrays_read_back_writeable_and_c_ordered(tmp_path):
    A = np.asfortranarray(np.arange(6.0).reshape(2, 3))
    np.save(tmp_path / "f.npy", A)
    B = read_matrix(tmp_path / "f.npy")
    np.testing.assert_array_equal(B, A)
    assert B.flags.writeable and B.flags.c_contiguous
    B[0, 0] = 7.0  # not a view of read-only bytes


@pytest.mark.parametrize("path", [["w.csv"], {"a": 1}, None])
def test_a_path_of_the_wrong_type_is_an_input_error(path):
    with pytest.raises(InputError, match=f"path must be a file path .*got {type(path).__name__}"):
        read_matrix(path)
    with pytest.raises(InputError, match=f"got {type(path).__name__}"):
        write_matrix(path, [[1.0]])


def test_unknown_extension(tmp_path):
    with pytest.raises(FormatError, match=r"unknown matrix format '\.txt'.*\.csv, \.dmat, \.npy"):
        read_matrix(tmp_path / "w.txt")
    with pytest.raises(FormatError, match="unknown matrix format"):
        write_matrix(tmp_path / "w.txt", np.eye(2))
    assert os.listdir(tmp_path) == []


def test_write_rejects_bad_input(tmp_path):
    with pytest.raises(InputError, match="1-D or 2-D"):
        write_matrix(tmp_path / "w.csv", np.zeros((2, 2, 2)))
    with pytest.raises(InputError, match="numeric"):
        write_matrix(tmp_path / "w.npy", [["a"]])
    assert os.listdir(tmp_path) == []


def test_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    p = tmp_path / "w.csv"
    write_matrix(p, np.eye(2))
    before = p.read_bytes()

    def broken(path, M):
        with open(path, "w") as fh:
            fh.write("1,")
        raise OSError(5, "Input/output error")

    monkeypatch.setitem(matrix_module._WRITERS, ".csv", broken)
    with pytest.raises(FormatError, match="Input/output error"):
        write_matrix(p, np.ones((3, 3)))
    assert p.read_bytes() == before
    assert os.listdir(tmp_path) == ["w.csv"]
