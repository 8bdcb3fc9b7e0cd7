"""How a shape becomes the domain weights are computed on: :class:`MeshingOptions`.

The meshing options are one object, apart from the options of the weight
methods and their solvers (energy order, partition of unity, QP backend), so
that :func:`~bbweights.domain.prepare_domain`,
:func:`bbweights.pipeline.compute_weights` and
:func:`bbweights.analysis.compare_methods` take them the same way:
``meshing=MeshingOptions(...)`` (or a dict of its fields), or, as a
shorthand, the same names as keywords, never both.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ..errors import InputError

#: What a 3-D triangle surface can become (``domain=``): see :func:`~bbweights.domain.prepare_domain`.
DOMAINS = ("auto", "tetgen", "volume", "surface")


@dataclass(frozen=True)
class MeshingOptions:
    """How :func:`~bbweights.domain.prepare_domain` makes a mesh the domain for weights.

    Each field's default is what a mesh gets when it is not given; a field
    that does not apply to the mesh at hand is refused there (InputError),
    except ``switches``, ``samples_per_bone`` and ``max_volume``, which only
    TetGen uses.

    Attributes
    ----------
    remesh : bool
        2-D: re-triangulate the mesh around the handles (keeping its
        vertices) instead of requiring them to lie on it.
    max_area : float or None
        2-D, with ``remesh``: the largest triangle area; None: no bound.
    switches : str
        3-D surfaces filled by TetGen: its switches.
    samples_per_bone : int
        3-D surfaces: samples embedded inside each bone and cage edge (at least).
    max_volume : float or None
        3-D surfaces filled by TetGen: the largest tetrahedron volume; None:
        no bound, or the one ``resolution`` implies.
    domain : {"auto", "tetgen", "volume", "surface"}
        What a 3-D triangle surface becomes (see :func:`~bbweights.domain.prepare_domain`).
    resolution : float, int or None
        3-D surfaces: the volume's size, an edge length relative to the
        bounding-box diagonal (e.g. 0.02) or a budget of volume vertices
        (e.g. 20000); None: the defaults.

    Raises
    ------
    InputError
        An unknown ``domain``.

    Examples
    --------
    >>> m = MeshingOptions(domain="volume", resolution=0.02)
    >>> m.changed()
    ('domain', 'resolution')
    >>> MeshingOptions.from_dict({"remesh": True, "max_area": 0.01}) == MeshingOptions(remesh=True, max_area=0.01)
    True
    """

    remesh: bool = False
    max_area: float | None = None
    switches: str = "pq2Y"
    samples_per_bone: int = 10
    max_volume: float | None = None
    domain: str = "auto"
    resolution: float | int | None = None

    def __post_init__(self):
        if self.domain not in DOMAINS:
            raise InputError(f"domain must be one of {', '.join(DOMAINS)}, got {self.domain!r}")

    @classmethod
    def names(cls) -> tuple:
        """The fields' names, in order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_dict(cls, values: dict) -> "MeshingOptions":
        """The options named in ``values`` (``{field: value}``), the others at their defaults.

        Raises
        ------
        InputError
            A name that is not a field (the message lists the fields); an unknown ``domain``.
        """
        unknown = [name for name in values if name not in cls.names()]
        if unknown:
            what = "is not a meshing option" if len(unknown) == 1 else "are not meshing options"
            raise InputError(f"meshing: {', '.join(map(repr, unknown))} {what} (they are: {', '.join(cls.names())})")
        return cls(**values)

    def changed(self) -> tuple:
        """The names of the fields that differ from their defaults, in order."""
        return tuple(f.name for f in dataclasses.fields(self) if getattr(self, f.name) != f.default)


def meshing_options(meshing: "MeshingOptions | dict | None" = None, **given) -> MeshingOptions:
    """The meshing options of a call: ``meshing``, or the keywords ``given`` (None: not given), not both.

    Parameters
    ----------
    meshing : MeshingOptions, dict or None
        The options, or a dict of some of their fields; None: the keywords.
    **given
        Fields of :class:`MeshingOptions` as keywords, None where not given.

    Returns
    -------
    MeshingOptions

    Raises
    ------
    InputError
        Both ``meshing`` and a keyword (naming the keywords); ``meshing`` of
        another type; an unknown name (see :meth:`MeshingOptions.from_dict`).

    Examples
    --------
    >>> meshing_options(None, domain="volume", max_area=None).changed()
    ('domain',)
    >>> meshing_options({"domain": "volume"}, remesh=True)
    Traceback (most recent call last):
    ...
    bbweights.errors.InputError: remesh: meshing options go either in meshing= or in keywords, not both ...
    """
    flat = {name: value for name, value in given.items() if value is not None}
    if meshing is None:
        return MeshingOptions.from_dict(flat)
    if isinstance(meshing, dict):
        meshing = MeshingOptions.from_dict(meshing)
    elif not isinstance(meshing, MeshingOptions):
        raise InputError(f"meshing must be a MeshingOptions, a dict of its fields or None, got "
                         f"{type(meshing).__name__}")
    if flat:
        raise InputError(f"{', '.join(flat)}: meshing options go either in meshing= or in keywords, not both "
                         f"(here meshing= is given too); put {'it' if len(flat) == 1 else 'them'} in meshing=")
    return meshing
