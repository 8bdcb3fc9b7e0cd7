"""The ``.tgf`` handle graph of libigl and gptoolbox: joints, bones, pseudo and cage edges.

Layout::

    1 x y z          joint lines: 1-based index, then coordinates; columns after
    2 x y z          the third coordinate are ignored (hand.tgf carries 15 more);
    ...              ``index x y`` (two coordinates) makes a 2-D rig
    #                a line starting with '#' ends the joints
    i j [b p c]      edge lines: 1-based joint indices, then optional flags
    ...              is_bone, is_pseudo, is_cage; further columns are ignored
    #                the second '#' ends the edges; anything after it is ignored

A file with no '#' line at all holds joints only (libigl's ``readTGF`` reads it
so): it is read as such, with a warning, since the format's files end their
joints with '#' even when no edges follow (``1 x y z``, ..., ``#``, ``#``).

Which edges are bones. libigl's ``readTGF`` puts an edge in ``BE`` only when
``is_bone == 1``, yet its tutorials use the every-edge list ``E`` as the bones,
so files written by hand with bare ``i j`` lines mean bones. We follow both:

* an edge is a **bone** when its is_bone flag is nonzero, or when no flag is
  nonzero (no flags at all, or ``0 0 0``);
* otherwise it is a **pseudo edge** if is_pseudo is nonzero and a **cage edge**
  if is_cage is nonzero (both when both are set); as in gptoolbox, a bone flag
  wins over the other two.
"""
from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field

import numpy as np

from .._arrays import float_array, index_array
from ..errors import FormatError, RigError
from .files import as_path, atomic_write, read_text, write_text
from .tokens import format_rows, parse_tokens, shown

__all__ = ["TGF", "read_tgf", "write_tgf"]


def _edge_block(a, name: str, n_joints: int) -> np.ndarray:
    """(k, 2) int64 copy of ``a`` (None or empty gives (0, 2)), indices into ``n_joints`` joints. Raises RigError."""
    return index_array(a, name, 2, n_joints, error=RigError, what="joint")


@dataclass(frozen=True, eq=False)
class TGF:
    """The contents of a ``.tgf`` file, 0-based.

    Parameters
    ----------
    joints : (c, 3) or (c, 2) float
        Joint positions, with as many columns as the file gives.
    bones : (nb, 2) int or None
        Bone edges (tail, tip); None means none, stored as (0, 2).
    pseudo_edges : (np, 2) int or None
        Pseudo edges (hierarchy only); None means none.
    cage_edges : (ne, 2) int or None
        Cage edges; None means none.

    Examples
    --------
    >>> t = TGF(joints=[[0, 0, 0], [1, 0, 0]], bones=[[0, 1]])
    >>> t.bones.tolist(), t.cage_edges.shape
    ([[0, 1]], (0, 2))
    """

    joints: np.ndarray
    bones: np.ndarray = field(default=None)
    pseudo_edges: np.ndarray = field(default=None)
    cage_edges: np.ndarray = field(default=None)

    def __post_init__(self):
        C = float_array(self.joints, "joints", RigError)
        if C.ndim != 2 or C.shape[1] not in (2, 3):
            raise RigError(f"joints must have shape (c, 2) or (c, 3), got {C.shape}")
        object.__setattr__(self, "joints", C)
        for name in ("bones", "pseudo_edges", "cage_edges"):
            object.__setattr__(self, name, _edge_block(getattr(self, name), name, len(C)))


def read_tgf(path: str | os.PathLike) -> TGF:
    """Read joints, bones, pseudo edges and cage edges from a ``.tgf`` file.

    See the module docstring for the layout and which edges count as bones.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.tgf`` file.

    Returns
    -------
    TGF
        ``joints (c, 3)`` (``(c, 2)`` when every joint line gives two
        coordinates) and 0-based int64 edge arrays ``(k, 2)``. Coordinates are
        not validated (NaN passes through to :class:`bbweights.rig.Rig`).

    Raises
    ------
    FormatError
        Missing file, no joints, a malformed number, joint lines not numbered
        1, 2, 3, ..., a mix of 2-D and 3-D joints, or an edge naming a joint
        that does not exist; the message gives ``file:line:``.
    InputError
        ``path`` is not a path.

    Warns
    -----
    UserWarning
        The file has no '#' line: it is read as joints only.

    Examples
    --------
    >>> import tempfile, os
    >>> p = os.path.join(tempfile.mkdtemp(), "rig.tgf")
    >>> _ = open(p, "w").write("1 0 0 0\\n2 1 0 0\\n3 5 5 0\\n#\\n1 2\\n#\\n")
    >>> t = read_tgf(p)
    >>> t.joints.shape, t.bones.tolist(), t.cage_edges.shape
    ((3, 3), [[0, 1]], (0, 2))
    """
    path = as_path(path)
    lines = read_text(path).split("\n")
    # Sections end at lines whose first non-blank character is '#'.
    marks = [i for i, line in enumerate(lines) if line.lstrip().startswith("#")]
    # Where a joint line is wrong in a file without '#', the likely cause is an edge line taken for one.
    unmarked = "" if marks else " (the file has no '#' line ending the joints, so every line is read as one)"
    end_joints = marks[0] if marks else len(lines)
    end_edges = marks[1] if len(marks) > 1 else len(lines)
    joint_at = [i for i in range(end_joints) if lines[i].strip()]
    edge_at = [i for i in range(end_joints + 1, end_edges) if lines[i].strip()]
    if not joint_at:
        raise FormatError("no joint lines ('index x y z') before the first '#'", path,
                          end_joints + 1 if marks else None)

    # ------------------------------------------------------------ joints
    rows = [lines[i].split() for i in joint_at]
    joint_lines = [i + 1 for i in joint_at]
    counts = np.fromiter(map(len, rows), dtype=np.int64, count=len(rows))
    if counts.min() < 3:
        k = int(np.argmax(counts < 3))
        raise FormatError(f"expected a joint line 'index x y z' (or 'index x y'), found "
                          f"'{shown(lines[joint_at[k]])}'{unmarked}", path, joint_lines[k])
    dim = 3 if counts[0] >= 4 else 2
    mixed = np.flatnonzero((counts >= 4) != (dim == 3))
    if len(mixed):
        k = int(mixed[0])
        raise FormatError(f"joint line has {min(int(counts[k]) - 1, 3)} coordinates but the first joint has {dim}: "
                          f"'{shown(lines[joint_at[k]])}'{unmarked}", path, joint_lines[k])

    def joint_error(k: int) -> str:
        return f"expected a joint line 'index x y{' z' if dim == 3 else ''}', found '{shown(lines[joint_at[k]])}'"

    index = parse_tokens([row[:1] for row in rows], joint_lines, np.int64, path, joint_error)
    C = parse_tokens([row[1:dim + 1] for row in rows], joint_lines, np.float64, path, joint_error)
    C = C.reshape(-1, dim)
    wrong = np.flatnonzero(index != np.arange(1, len(index) + 1))
    if len(wrong):
        k = int(wrong[0])
        raise FormatError(f"joint index {int(index[k])} out of order: expected {k + 1} "
                          f"(joint lines are numbered 1, 2, 3, ...){unmarked}", path, joint_lines[k])
    if not marks:
        warnings.warn(f"{path}: no '#' line, so the file is read as {len(C)} joints and no edges; a .tgf file "
                      "lists its joints, a line '#', its edges (bones, cage edges) and another '#'",
                      UserWarning, stacklevel=2)

    # ------------------------------------------------------------ edges
    if not edge_at:
        return TGF(joints=C)
    rows = [lines[i].split() for i in edge_at]
    edge_lines = np.asarray(edge_at, dtype=np.int64) + 1
    counts = np.fromiter(map(len, rows), dtype=np.int64, count=len(rows))
    if counts.min() < 2:
        k = int(np.argmax(counts < 2))
        raise FormatError(f"expected an edge line 'i j [is_bone is_pseudo is_cage]', found "
                          f"'{shown(lines[edge_at[k]])}'", path, int(edge_lines[k]))

    def edge_error(k: int) -> str:
        return f"expected integers in the edge line 'i j [is_bone is_pseudo is_cage]', found " \
               f"'{shown(lines[edge_at[k]])}'"

    E = parse_tokens([row[:2] for row in rows], edge_lines, np.int64, path, edge_error).reshape(-1, 2)
    bad = np.flatnonzero(np.any((E < 1) | (E > len(C)), axis=1))
    if len(bad):
        k = int(bad[0])
        i = E[k][(E[k] < 1) | (E[k] > len(C))][0]
        raise FormatError(f"edge refers to joint {int(i)}, but the joints are numbered 1..{len(C)}",
                          path, int(edge_lines[k]))
    # Missing flags read as 0; columns past the fifth are ignored.
    padded = [(row[2:5] + ["0", "0", "0"])[:3] for row in rows]
    flags = parse_tokens(padded, edge_lines, np.int64, path, edge_error).reshape(-1, 3) != 0
    is_bone = flags[:, 0] | ~flags.any(axis=1)
    is_pseudo = flags[:, 1] & ~is_bone
    is_cage = flags[:, 2] & ~is_bone
    E = E - 1
    return TGF(joints=C, bones=E[is_bone], pseudo_edges=E[is_pseudo], cage_edges=E[is_cage])


def write_tgf(path: str | os.PathLike, joints, bones=None, cage_edges=None, pseudo_edges=None) -> None:
    """Write joints and edges as a ``.tgf`` file that libigl and :func:`read_tgf` read back.

    Every edge line carries its flags (``1 0 0`` bone, ``0 1 0`` pseudo,
    ``0 0 1`` cage), bones first, then pseudo edges, then cage edges. The file
    is replaced atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target file.
    joints : (c, 3) or (c, 2) float
        Joint positions; 2-D joints are written with z = 0 (libigl expects three
        coordinates), so they read back as ``(c, 3)``.
    bones, cage_edges, pseudo_edges : (k, 2) int or None
        0-based joint index pairs; None means none.

    Raises
    ------
    RigError
        ``joints`` not (c, 2) or (c, 3) with c >= 1, or edges of the wrong
        shape, not integer, or out of range.
    FormatError
        The file cannot be written.

    Examples
    --------
    >>> import tempfile, os
    >>> p = os.path.join(tempfile.mkdtemp(), "rig.tgf")
    >>> write_tgf(p, [[0., 0.], [1., 0.]], bones=[[0, 1]])
    >>> read_tgf(p).joints.tolist()
    [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]
    """
    C = float_array(joints, "joints", RigError)
    if C.ndim != 2 or C.shape[1] not in (2, 3) or len(C) == 0:
        raise RigError(f"joints must have shape (c, 2) or (c, 3) with c >= 1, got {C.shape}")
    if C.shape[1] == 2:
        C = np.hstack([C, np.zeros((len(C), 1))])
    # Python ints and floats in one table, so indices print as integers and coordinates with repr.
    table = np.empty((len(C), 4), dtype=object)
    table[:, 0] = list(range(1, len(C) + 1))
    table[:, 1:] = C.tolist()
    parts = [format_rows("%s %s %s %s\n", table, len(C)), "#\n"]
    for name, edges, flags in (("bones", bones, "1 0 0"), ("pseudo_edges", pseudo_edges, "0 1 0"),
                               ("cage_edges", cage_edges, "0 0 1")):
        E = _edge_block(edges, name, len(C))
        parts.append(format_rows(f"%s %s {flags}\n", E + 1, len(E)))
    parts.append("#\n")
    text = "".join(parts)
    atomic_write(path, lambda tmp: write_text(tmp, text))
