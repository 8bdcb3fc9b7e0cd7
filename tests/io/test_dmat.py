"""libigl .dmat files: the shared pose, both directions against igl, ASCII and binary, malformed files."""
from __future__ import annotations

import os

import numpy as np
import pytest

from bbweights.errors import FormatError, InputError
from bbweights.io import read_dmat, write_dmat

igl = pytest.importorskip("igl")

from tests.conftest import DATA


def awkward(rows: int, cols: int, seed: int = 0) -> np.ndarray:
    """Values whose decimal forms need all 17 digits, plus signed zero, subnormals and huge magnitudes."""
    A = np.random.default_rng(seed).standard_normal((rows, cols)) / 3
    flat = A.reshape(-1)
    extras = [-0.0, 5e-324, 1.7976931348623157e308, -1e-300, 0.1]
    flat[: min(len(flat), len(extras))] = extras[: len(flat)]
    return A


def test_hand_pose_is_an_80_by_1_column_of_20_unit_quaternions():
    p = DATA / "hand-pose.dmat"
    if not p.is_file():
        pytest.skip(f"shared data file {p} is not available")
    Q = read_dmat(p)
    np.testing.assert_array_equal(Q, igl.readDMAT(str(p)))
    assert Q.shape == (80, 1)
    np.testing.assert_allclose(np.linalg.norm(Q.reshape(20, 4), axis=1), 1.0, rtol=0, atol=1e-12)


@pytest.mark.parametrize("shape", [(3, 5), (1, 1), (7, 1), (1, 6)])
@pytest.mark.parametrize("binary", [False, True])
def test_our_files_read_by_igl_and_back(tmp_path, shape, binary):
    A = awkward(*shape)
    A0 = A.copy()
    p = tmp_path / "a.dmat"
    write_dmat(p, A, binary=binary)
    np.testing.assert_array_equal(A, A0)
    np.testing.assert_array_equal(igl.readDMAT(str(p)), A)
    B = read_dmat(p)
    np.testing.assert_array_equal(B, A)
    assert B.dtype == np.float64 and B.flags.c_contiguous
    assert np.signbit(B).tolist() == np.signbit(A).tolist()  # -0.0 survives
    assert os.listdir(tmp_path) == ["a.dmat"]


@pytest.mark.parametrize("ascii_", [True, False])
def test_igl_files_read_by_us(tmp_path, ascii_):
    A = awkward(4, 3, seed=1)
    p = str(tmp_path / "igl.dmat")
    igl.writeDMAT(p, A, ascii_)
    np.testing.assert_array_equal(read_dmat(p), A)


def test_binary_layout_matches_igl_byte_for_byte(tmp_path):
    A = awkward(2, 3)
    igl.writeDMAT(str(tmp_path / "igl.dmat"), A, False)
    write_dmat(tmp_path / "ours.dmat", A, binary=True)
    assert (tmp_path / "ours.dmat").read_bytes() == (tmp_path / "igl.dmat").read_bytes()
    assert (tmp_path / "ours.dmat").read_bytes()[:8] == b"0 0\n3 2\n"


def test_ascii_layout_is_column_major_with_cols_first(tmp_path):
    p = tmp_path / "a.dmat"
    write_dmat(p, np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]))
    assert p.read_text() == "3 2\n1.0\n4.0\n2.0\n5.0\n3.0\n6.0\n"


def test_one_dimensional_input_is_one_column(tmp_path):
    p = tmp_path / "v.dmat"
    write_dmat(p, [1.5, 2.5, 3.5])
    assert read_dmat(p).shape == (3, 1)
    assert igl.readDMAT(str(p)).shape == (3, 1)


@pytest.mark.parametrize("shape", [(0, 0), (0, 3), (4, 0)])
@pytest.mark.parametrize("binary", [False, True])
def test_empty_matrices(tmp_path, shape, binary):
    p = tmp_path / "e.dmat"
    write_dmat(p, np.zeros(shape), binary=binary)
    assert read_dmat(p).shape == shape


def test_nan_and_inf_round_trip(tmp_path):
    A = np.array([[np.nan, np.inf], [-np.inf, 1.0]])
    write_dmat(tmp_path / "n.dmat", A)
    np.testing.assert_array_equal(read_dmat(tmp_path / "n.dmat"), A)


def test_values_may_share_lines(tmp_path):
    p = tmp_path / "w.dmat"
    p.write_text("2 2\n1 2\r\n  3\t4\n")
    np.testing.assert_array_equal(read_dmat(p), [[1, 3], [2, 4]])


@pytest.mark.parametrize("text, line, match", [
    ("2\n1\n2\n", 1, "expected a header 'cols rows'"),
    ("a b\n1\n", 1, "expected a header 'cols rows'"),
    ("2 -1\n", 1, "negative size"),
    ("2 2\n1\n2\n3\n", 4, "expected rows \\* cols = 2 \\* 2 = 4 values after the header, found only 3"),
    ("1 2\n1\n2\n3\n\n", 4, "found 3; the first extra one is here"),
    ("1 3\n1\n2\nzwei\n", 4, "expected a number, found 'zwei'"),
    ("1 1\n\n", 1, "found only 0"),
])
def test_malformed_ascii_names_file_and_line(tmp_path, text, line, match):
    p = tmp_path / "bad.dmat"
    p.write_text(text)
    with pytest.raises(FormatError, match=match) as info:
        read_dmat(p)
    assert str(info.value).startswith(f"{p}:{line}: ")


def test_malformed_binary(tmp_path):
    p = tmp_path / "bad.dmat"
    p.write_bytes(b"0 0\n2 2\n" + np.zeros(3).tobytes())
    with pytest.raises(FormatError, match="24 bytes after the header, expected 8 \\* 2 rows \\* 2 cols = 32"):
        read_dmat(p)
    p.write_bytes(b"0 0\nx\n")
    with pytest.raises(FormatError, match="header") as info:
        read_dmat(p)
    assert info.value.line == 2


def test_empty_and_missing_files(tmp_path):
    (tmp_path / "empty.dmat").write_text("")
    with pytest.raises(FormatError, match="empty"):
        read_dmat(tmp_path / "empty.dmat")
    with pytest.raises(FormatError, match="cannot read"):
        read_dmat(tmp_path / "missing.dmat")


@pytest.mark.parametrize("A, match", [(np.zeros((2, 2, 2)), "1-D or 2-D"), (3.0, "1-D or 2-D"),
                                      ([["a", "b"]], "numeric")])
def test_write_rejects_bad_input(tmp_path, A, match):
    with pytest.raises(InputError, match=match):
        write_dmat(tmp_path / "x.dmat", A)
    assert os.listdir(tmp_path) == []


def test_write_into_missing_folder_leaves_nothing(tmp_path):
    with pytest.raises(FormatError, match="cannot write"):
        write_dmat(tmp_path / "nope" / "x.dmat", np.eye(2))
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("path", [["a.dmat"], {"a": 1}, None])
def test_a_path_of_the_wrong_type_is_an_input_error(path):
    with pytest.raises(InputError, match=f"path must be a file path .*got {type(path).__name__}"):
        read_dmat(path)
    with pytest.raises(InputError, match=f"got {type(path).__name__}"):
        write_dmat(path, np.eye(2))
