"""The rig's points that a 3-D volume embeds as vertices, and what happens to those outside it.

Every point handle, every bone joint, samples strictly inside every bone and
inside every cage edge become vertices of the volume, so that the handles'
boundary conditions hold exactly there. Samples outside the shape are dropped
(a bone that leaves the shape is clipped to the part inside, with a warning);
a handle left with no sample at all gets a zero weight column (named in a
warning), and a rig left with no handle is an error.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from ..errors import RigError


@dataclass(frozen=True)
class HandleSamples:
    """Points along a rig's handles, in the order volumes embed them.

    Attributes
    ----------
    points : (k, 3) float
        The point handles (joint order), the bone joints (each once, in
        :meth:`~bbweights.rig.Rig.bone_samples` order), the bones' interior
        samples (bone by bone), then the cage edges' interior samples (edge by
        edge).
    kind : (k,) int
        0 point handle, 1 bone joint, 2 bone interior sample, 3 cage-edge sample.
    owner : (k,) int
        The joint (kinds 0 and 1), the bone (kind 2) or the cage edge (kind 3).
    """

    points: np.ndarray
    kind: np.ndarray
    owner: np.ndarray


def _edge_samples(C: np.ndarray, E: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points strictly inside each edge ``e`` of ``E``, ``counts[e]`` of them evenly spread, with their edge."""
    owner = np.repeat(np.arange(len(E)), counts)
    # Position of each sample along its edge: (rank + 1) / (count + 1).
    start = np.cumsum(counts) - counts
    rank = np.arange(int(counts.sum())) - np.repeat(start, counts)
    t = (rank + 1) / (counts[owner] + 1.0)
    pts = C[E[owner, 0]] * (1 - t)[:, None] + C[E[owner, 1]] * t[:, None]
    return pts.reshape(-1, C.shape[1]), owner


def handle_samples(rig, samples_per_bone: int = 10, spacing: float | None = None) -> HandleSamples:
    """The points of ``rig`` to embed in a 3-D volume.

    Parameters
    ----------
    rig : Rig
        3-D handles.
    samples_per_bone : int
        Points strictly inside each bone and each cage edge (>= 0).
    spacing : float or None
        With a value, edges get more samples where needed so that consecutive
        ones are at most ``spacing`` apart.

    Returns
    -------
    HandleSamples

    Raises
    ------
    RigError
        A rig that is not 3-D, or a negative or non-integer ``samples_per_bone``.

    Examples
    --------
    >>> from bbweights.rig import Rig
    >>> s = handle_samples(Rig(joints=[[0., 0, 0], [1, 0, 0], [5, 5, 5]], bones=[[0, 1]]), 1)
    >>> s.points.tolist(), s.kind.tolist()
    ([[5.0, 5.0, 5.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, 0.0, 0.0]], [0, 1, 1, 2])
    """
    if rig.dim != 3:
        raise RigError(f"rig: a 3-D shape needs 3-D joints, got {rig.dim} columns")
    if int(samples_per_bone) != samples_per_bone or samples_per_bone < 0:
        raise RigError(f"samples_per_bone must be a non-negative integer, got {samples_per_bone}")
    C, BE, CE = rig.joints, rig.bones, rig.cage_edges
    P = rig.point_handles
    ends = np.unique(BE.ravel())

    def counts(E):
        n = np.full(len(E), int(samples_per_bone), dtype=np.int64)
        if spacing is not None and len(E):
            length = np.linalg.norm(C[E[:, 1]] - C[E[:, 0]], axis=1)
            n = np.maximum(n, np.ceil(length / spacing).astype(np.int64) - 1)
        return n

    bone_pts, bone_of = _edge_samples(C, BE, counts(BE))
    cage_pts, cage_of = _edge_samples(C, CE, counts(CE))
    points = np.vstack([C[P], C[ends], bone_pts, cage_pts]).reshape(-1, 3)
    kind = np.concatenate([np.zeros(len(P)), np.ones(len(ends)), np.full(len(bone_pts), 2),
                           np.full(len(cage_pts), 3)]).astype(np.int64)
    owner = np.concatenate([P, ends, bone_of, cage_of]).astype(np.int64)
    return HandleSamples(points=points, kind=kind, owner=owner)


def clip_to_inside(rig, samples: HandleSamples, inside: np.ndarray, shape: str = "surface",
                   stacklevel: int = 3) -> np.ndarray:
    """Drop the samples outside the shape, warning per handle; returns the handle columns left with none.

    Parameters
    ----------
    rig : Rig
        The handles the samples came from.
    samples : HandleSamples
        From :func:`handle_samples`.
    inside : (k,) bool
        Which samples lie inside the shape (and are embedded).
    shape : str
        What the samples are inside of, for messages ("surface", "volume").

    Returns
    -------
    lost : (m,) bool
        Weight columns (point handles, then bones) with no embedded sample:
        each is named in a ``UserWarning`` and should get a zero column.

    Warns
    -----
    UserWarning
        A bone or cage edge partly outside (its outside samples are dropped),
        a handle entirely outside.

    Raises
    ------
    RigError
        Every handle lies outside.
    """
    inside = np.asarray(inside, dtype=bool)
    P, BE, CE = rig.point_handles, rig.bones, rig.cage_edges
    names = rig.handle_names()
    lost = np.zeros(rig.n_handles, dtype=bool)
    kind, owner = samples.kind, samples.owner
    point_in = np.zeros(len(rig.joints), dtype=bool)
    point_in[owner[(kind == 0) & inside]] = True
    joint_in = np.zeros(len(rig.joints), dtype=bool)
    joint_in[owner[(kind == 1) & inside]] = True
    notes = []  # warnings, in column order: points, then bone handles, then cage edges
    for col, j in enumerate(P):
        if not point_in[j]:
            lost[col] = True
            notes.append(f"{names[col]} at {rig.joints[j].tolist()} lies outside the {shape}: its weight column "
                         "is zero")
    # Bones, handle by handle (a handle may be several bones): samples inside and in all.
    if len(BE):
        mine = kind == 2
        n_in = np.bincount(owner[mine], weights=inside[mine], minlength=len(BE)) + joint_in[BE].sum(axis=1)
        n_all = np.bincount(owner[mine], minlength=len(BE)).astype(float) + 2
        g_in = np.bincount(rig.bone_groups, weights=n_in, minlength=rig.n_groups)
        g_all = np.bincount(rig.bone_groups, weights=n_all, minlength=rig.n_groups)
        for g in range(rig.n_groups):
            col = len(P) + g
            es = np.flatnonzero(rig.bone_groups == g)
            what = rig.edge_name(int(es[0])) if len(es) == 1 else f"{names[col]} ({len(es)} bones)"
            out = int(g_all[g] - g_in[g])
            if g_in[g] == 0:
                lost[col] = True
                notes.append(f"{what} lies entirely outside the {shape}: its weight column is zero")
            elif out:
                notes.append(f"{what}: {out} of {int(g_all[g])} samples lie outside the {shape} and are dropped")
    if len(CE):
        mine = kind == 3
        n_in = np.bincount(owner[mine], weights=inside[mine], minlength=len(CE))
        n_all = np.bincount(owner[mine], minlength=len(CE)).astype(float)
        for e in np.flatnonzero(n_all - n_in):
            what = f"cage edge {int(e)} (joints {int(CE[e, 0])} -> {int(CE[e, 1])})"
            if n_in[e] == 0:
                notes.append(f"{what} lies entirely outside the {shape}: it constrains nothing")
            else:
                notes.append(f"{what}: {int(n_all[e] - n_in[e])} of {int(n_all[e])} samples lie outside the {shape} "
                             "and are dropped")
    if lost.all():
        raise RigError(f"rig: every handle lies outside the {shape} ({rig.n_handles} handle(s); first: "
                       f"{names[0]}), so no weight can be computed")
    for text in notes:
        warnings.warn(text, UserWarning, stacklevel=stacklevel)
    return lost
