"""What every subcommand shares: error handling, progress output, option groups."""
from __future__ import annotations

import functools
import os
import re
import sys
import time
import uuid
import warnings
from typing import Callable

import click

from ..errors import BBWError


class Reporter:
    """Progress lines on stderr (silenced by ``--quiet``).

    ``stage(text)`` announces a step; ``progress(done, total, message)`` is
    the callback the solvers take, drawn as an updating line on a terminal and
    as occasional lines otherwise.
    """

    def __init__(self, quiet: bool = False):
        self.quiet = quiet
        self.t0 = time.perf_counter()
        self._tty = sys.stderr.isatty()
        self._last = 0.0

    def _elapsed(self) -> str:
        return f"{time.perf_counter() - self.t0:6.1f}s"

    def stage(self, text: str) -> None:
        if not self.quiet:
            click.echo(f"[{self._elapsed()}] {text}", err=True)

    def progress(self, done: int, total: int, message: str = "") -> None:
        if self.quiet:
            return
        now = time.perf_counter()
        if self._tty:
            end = "\n" if done >= total else ""
            click.echo(f"\r[{self._elapsed()}]   {done}/{total} {message}\033[K{end}", err=True, nl=False)
        elif done >= total or now - self._last > 2.0:
            click.echo(f"[{self._elapsed()}]   {done}/{total} {message}", err=True)
            self._last = now

    def done(self, text: str) -> None:
        """The closing line, shown even with --quiet (it says where results went)."""
        click.echo(text)


def one_line(text: object) -> str:
    """``text`` on one line: blanks and line breaks folded into single spaces, control characters escaped.

    Messages quote file contents, which may hold NUL bytes or terminal escapes.
    """
    text = " ".join(str(text).split())
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


# Leading argument names in library messages ("F: the surface is not closed") that mean nothing
# to someone who passed a file: the CLI names the file instead.
_ARGUMENT_PREFIX = re.compile(r"^(?:mesh(?:\.\w+)?|elements|[VFT]|rig|joints|bones|cage_edges): ")


def plain_message(exc: BaseException) -> str:
    """The exception's message without a leading library argument name."""
    return _ARGUMENT_PREFIX.sub("", str(exc))


def about_file(exc: BBWError, path) -> BBWError:
    """The same kind of error, its message starting with ``path:`` (unless it already does).

    For errors about the contents of one input file (MeshError, RigError),
    which the library reports in terms of its arguments.
    """
    path = str(path)
    if str(exc).startswith(f"{path}:") or str(exc).startswith(f"{path} "):
        return exc
    new = type(exc)(f"{path}: {plain_message(exc)}")
    new.__cause__ = exc
    return new


def handle_errors(fn):
    """Turn library errors into one line on stderr and exit status 2; warnings into one line each.

    Our own warnings (UserWarning) are shown as they come. Numeric warnings
    (RuntimeWarning: numpy's overflow, invalid value, division by zero) are
    symptoms, not messages: they are held back and shown after a run that
    succeeds, and dropped when the run ends in an error, whose line then says
    what was wrong with the input.

    Unexpected exceptions (bugs) exit with status 1 and one line too; set
    ``BBW_DEBUG=1`` to see their traceback.
    """

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        held: list[str] = []

        def show_warning(message, category, filename, lineno, file=None, line=None):
            text = f"bbw: warning: {one_line(message)}"
            if issubclass(category, RuntimeWarning):
                if text not in held:
                    held.append(text)
            else:
                click.echo(text, err=True)

        # A fresh filter state per run: a warning seen in an earlier run (the test
        # runner calls main() many times in one process) is shown again.
        with warnings.catch_warnings():
            warnings.simplefilter("default", UserWarning)
            warnings.showwarning = show_warning
            try:
                result = fn(*args, **kwargs)
            except BBWError as exc:
                click.echo(f"bbw: error: {one_line(exc)}", err=True)
                sys.exit(2)
            except KeyboardInterrupt:
                click.echo("bbw: interrupted", err=True)
                sys.exit(130)
            except (click.exceptions.Exit, click.ClickException, click.Abort, SystemExit):
                raise
            except MemoryError:
                click.echo("bbw: error: out of memory", err=True)
                sys.exit(2)
            except Exception as exc:  # a bug: still one line unless debugging
                if os.environ.get("BBW_DEBUG"):
                    raise
                click.echo(f"bbw: internal error ({type(exc).__name__}: {one_line(exc)}); rerun with "
                           "BBW_DEBUG=1 for the traceback and please report it", err=True)
                sys.exit(1)
            for text in held:
                click.echo(text, err=True)
            return result

    return wrapper


class UsageLine(click.UsageError):
    """A click usage error (bad option value, missing argument, unknown option) shown as one line.

    ``bbw: error: <click's message>; see 'bbw weights --help'`` on stderr, exit
    status 2, as the library's errors are shown (:func:`handle_errors`).
    """

    def __init__(self, error: click.UsageError):
        message = one_line(error.format_message()).rstrip(".")
        if error.ctx is not None:
            message += f"; see '{error.ctx.command_path} --help'"
        super().__init__(message, error.ctx)

    def show(self, file=None) -> None:
        click.echo(f"bbw: error: {self.message}", err=True)


class OneLineUsageGroup(click.Group):
    """A click group whose usage errors, and those of its subcommands, are one ``bbw: error:`` line.

    Click raises them while parsing the group's arguments (``make_context``)
    or choosing and parsing a subcommand (``invoke``); both become
    :class:`UsageLine`. ``bbw`` alone still prints the help.
    """

    @staticmethod
    def _shown_as_is(exc: click.UsageError) -> bool:
        return isinstance(exc, (UsageLine, getattr(click.exceptions, "NoArgsIsHelpError", UsageLine)))

    def make_context(self, info_name, args, parent=None, **extra):
        try:
            return super().make_context(info_name, args, parent=parent, **extra)
        except click.UsageError as exc:
            if self._shown_as_is(exc):
                raise
            raise UsageLine(exc) from exc

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except click.UsageError as exc:
            if self._shown_as_is(exc):
                raise
            raise UsageLine(exc) from exc


class StagedOutputs:
    """Output files written under temporary names, moved onto their targets only when all succeeded.

    A run that fails part-way (an unwritable volume format, a full disk, an
    interrupt) leaves none of its targets written or replaced. Use as a
    context manager: temporary files left when the block exits (by an error)
    are removed. Targets are moved in the order they were staged, so stage the
    main output last: it then exists only if everything else was written.
    A target that is a symbolic link is written where the link points, and the
    link stays. Errors name the target as given, never a temporary file.
    """

    def __init__(self):
        self._staged: list[tuple[str, str]] = []  # (temporary, target)

    def path(self, target) -> str:
        """A temporary path beside ``target`` with its extension (writers pick the format by it)."""
        target = os.fspath(target)
        # Beside the file a symbolic link points to, so that the move replaces that file, not the link.
        folder, name = os.path.split(os.path.realpath(target))
        root, ext = os.path.splitext(name)
        # The user's name is cut so that the unique part survives writers that cut their own
        # temporary names (bbweights.io cuts at 100 characters).
        tmp = os.path.join(folder, f".{root[:60]}.bbw-{uuid.uuid4().hex[:12]}.partial{ext}")
        self._staged.append((tmp, target))
        return tmp

    @staticmethod
    def _named(text: str, tmp: str, target: str) -> str:
        """``text`` with ``tmp`` and any temporary file a writer derived from it replaced by ``target``."""
        folder, name = os.path.split(tmp)
        unique = name[name.rindex(".bbw-"):name.rindex(".partial")]
        sep = re.escape(os.sep)
        temporary = (re.escape(folder + os.sep) + rf"[^{sep}'\"\n]*?" + re.escape(unique)
                     + rf"\.partial[^{sep}\s'\":]*")
        return re.sub(temporary, lambda _: target, text)

    def write(self, target, write: Callable[[str], None]) -> None:
        """Run ``write(temporary_path)`` for ``target``; errors name ``target``, not a temporary file."""
        from ..errors import FormatError

        tmp = self.path(target)
        target = os.fspath(target)
        try:
            write(tmp)
        except FormatError as exc:
            # Writers that are atomic themselves report their own temporary file, named after ours.
            if exc.path is None or self._named(os.fspath(exc.path), tmp, target) != target:
                raise
            text = str(exc)
            prefix = f"{exc.path}:{exc.line}: " if exc.line is not None else f"{exc.path}: "
            text = text[len(prefix):] if text.startswith(prefix) else text
            raise FormatError(self._named(text, tmp, target), target,
                              exc.line if exc.path == tmp else None) from exc
        except OSError as exc:  # a writer's own (a full disk while a figure is saved, ...)
            raise FormatError(f"cannot write the file: {self._named(str(exc.strerror or exc), tmp, target)}",
                              target) from exc

    def move_last(self, target) -> None:
        """Commit ``target`` after every other staged file (the main output, once the others exist)."""
        key = os.fspath(target)
        self._staged = [e for e in self._staged if e[1] != key] + [e for e in self._staged if e[1] == key]

    def commit(self) -> None:
        """Move every staged file onto its target (onto the file a symbolic link points to)."""
        from ..errors import FormatError

        for tmp, target in self._staged:
            try:
                os.replace(tmp, os.path.realpath(target))
            except OSError as exc:
                raise FormatError(f"cannot write the file: {exc.strerror or exc}", target) from exc
        self._staged = []

    def discard(self) -> None:
        for tmp, _ in self._staged:
            try:
                os.unlink(tmp)
            except OSError:  # never written
                pass
        self._staged = []

    def __enter__(self) -> "StagedOutputs":
        return self

    def __exit__(self, *exc_info) -> None:
        self.discard()


def check_output_paths(named, inputs: dict) -> None:
    """Refuse, before any work, output paths that cannot be written or would clobber another file.

    Parameters
    ----------
    named : sequence of (flag, path or None)
        The outputs asked for, by the option that names them (None: not asked for).
    inputs : dict of path -> description
        The input files, which no output may replace ("the input mesh").

    Raises
    ------
    InputError
        A missing parent folder, a path that is a folder, an output onto an
        input, or two outputs onto one file.
    """
    from pathlib import Path

    from ..errors import InputError

    named = [(flag, p) for flag, p in named if p]
    for flag, path in named:
        parent = Path(path).resolve().parent
        if not parent.is_dir():
            what = "does not exist" if not parent.exists() else "is not a folder"
            raise InputError(f"cannot write {path}: the folder {parent} {what}")
        if Path(path).is_dir():
            raise InputError(f"cannot write {path} ({flag}): it is a folder")
    inputs = {Path(p).resolve(): what for p, what in inputs.items()}
    seen: dict = {}
    for flag, path in named:
        key = Path(path).resolve()
        if key in inputs:
            raise InputError(f"{flag} {path} is {inputs[key]}; choose another name")
        if key in seen:
            raise InputError(f"{flag} and {seen[key]} would both write {path}; choose different names")
        seen[key] = flag


# Weights are computed from squared lengths, areas and volumes and their products, which overflow
# double precision for coordinates from about 1e53 (a 2-D mesh; tet meshes hold to about 1e75) and
# underflow for 2-D meshes spanning less than about 1e-52; these limits leave a wide margin (and keep
# coordinates within a glTF file's float32).
COORDINATE_LIMIT = 1e30


def check_coordinates(points, path, what: str, extent: bool = False) -> None:
    """Refuse coordinates too large (or, with ``extent``, a shape too small) to compute weights with.

    Parameters
    ----------
    points : (n, d) float
        Coordinates (a mesh's vertices, a rig's joints); any NaN or infinity: nothing is checked.
    path : str
        The file they were read from, for the message.
    what : str
        ``"vertex"`` (a mesh: MeshError) or ``"joint"`` (a rig: RigError).
    extent : bool
        Also refuse points spanning less than ``1 / COORDINATE_LIMIT`` (but more than 0).

    Raises
    ------
    MeshError, RigError
        Naming the file, the largest coordinate and its vertex or joint, and the remedy.
    """
    import numpy as np

    from ..errors import MeshError, RigError

    X = np.asarray(points, dtype=float)
    if X.size == 0 or not np.isfinite(X).all():  # NaN and infinity are the readers' to report
        return
    error = RigError if what == "joint" else MeshError
    A = np.abs(X).max(axis=1)
    i = int(np.argmax(A))
    limit = f"{COORDINATE_LIMIT:.0e}".replace("e+", "e")
    if A[i] > COORDINATE_LIMIT:
        raise error(f"{path}: coordinates up to {A[i]:.3g} ({what} {i}) are too large to compute weights with "
                    f"(beyond {limit}, squared lengths, areas and volumes overflow): scale the shape and its rig down")
    span = float(np.ptp(X, axis=0).max())
    if extent and 0 < span < 1 / COORDINATE_LIMIT:
        raise error(f"{path}: the shape spans only {span:.3g}, too small to compute weights with (below "
                    f"{1 / COORDINATE_LIMIT:.0e}, squared lengths, areas and volumes underflow): scale the shape "
                    "and its rig up")


def read_rig(rig_path: str):
    """The :class:`~bbweights.rig.Rig` of ``--handles``, errors naming the file, coordinates checked first.

    Raises
    ------
    FormatError, RigError
        An unreadable or malformed file, a bad rig, coordinates too large to
        compute with (before the rig's own checks, which they would upset).
    """
    from ..errors import RigError
    from ..io.tgf import read_tgf
    from ..rig import Rig

    tgf = read_tgf(rig_path)  # once: its warnings show once
    check_coordinates(tgf.joints, rig_path, "joint")
    try:
        return Rig.from_tgf(tgf)
    except RigError as exc:
        raise about_file(exc, rig_path)


def read_shape_and_rig(mesh: str, rig_path: str, remesh: bool = False):
    """``(MeshData, Rig)`` from the command line's MESH and ``--handles``, rig errors naming the file.

    Raises
    ------
    FormatError, MeshError, RigError, InputError
        Unreadable files, coordinates too large or a shape too small to
        compute with, a bad rig (with ``rig_path``), ``remesh`` on a 3-D mesh.
    """
    from ..errors import InputError
    from ..io import read_mesh

    data = read_mesh(mesh)
    check_coordinates(data.vertices, mesh, "vertex", extent=True)
    rig = read_rig(rig_path)
    if remesh and data.dim == 3:
        raise InputError(f"--remesh applies to 2-D triangle meshes only, but {mesh} is 3-D")
    return data, rig


def write_text_file(staged: "StagedOutputs", target, text: str) -> None:
    """Stage ``text`` for ``target`` (UTF-8); an OSError becomes a FormatError naming ``target``."""
    from pathlib import Path

    from ..errors import FormatError

    def write(tmp: str) -> None:
        try:
            Path(tmp).write_text(text, encoding="utf-8")
        except OSError as exc:
            raise FormatError(f"cannot write the file: {exc.strerror or exc}", tmp) from exc

    staged.write(target, write)


class MethodName(click.ParamType):
    """A registered weight method's name, or a comma-separated list of them (``many``).

    The registry is imported only when a value is converted, so ``bbw --help``
    stays fast; a wrong name gets the list of those that exist.
    """

    name = "method"

    def __init__(self, many: bool = False):
        self.many = many

    def convert(self, value, param, ctx):
        if not isinstance(value, str):
            return value
        from ..methods import get_method

        names = [v.strip() for v in value.split(",")] if self.many else [value]
        if self.many and (not all(names) or len(set(names)) != len(names)):
            self.fail(f"{value!r} is not a comma-separated list of distinct method names", param, ctx)
        for n in names:
            try:
                get_method(n)
            except BBWError as exc:
                self.fail(str(exc), param, ctx)
        return tuple(names) if self.many else value


quiet_option = click.option("--quiet", "-q", is_flag=True, help="Print no progress.")


class Resolution(click.ParamType):
    """``--resolution``: an edge length relative to the diagonal (``0.02``) or a vertex budget (``20000``)."""

    name = "length|vertices"

    def convert(self, value, param, ctx):
        if not isinstance(value, str):
            return value
        from ..domain.carve import check_resolution
        from ..errors import InputError

        text = value.strip().replace("_", "").replace(",", "")
        try:
            number = int(text) if text.isdigit() else float(text)
            check_resolution(number)
        except (ValueError, InputError) as exc:
            self.fail(str(exc) if isinstance(exc, InputError) else
                      f"{value!r} is neither an edge length (e.g. 0.02) nor a vertex budget (e.g. 20000)", param, ctx)
        return number


def domain_options(fn):
    """``--domain`` and ``--resolution``: what a 3-D triangle surface becomes, and the volume's size."""
    fn = click.option("--resolution", type=Resolution(), default=None,
                      help="3-D surfaces: the volume's size, an edge length relative to the bounding-box diagonal "
                           "(e.g. 0.02) or a budget of volume vertices (e.g. 20000); default: a budget that "
                           "grows with the mesh, up to 12,000 vertices.")(fn)
    fn = click.option("--domain", type=click.Choice(["auto", "tetgen", "volume", "surface"]), default="auto",
                      show_default=True,
                      help="3-D surfaces: 'tetgen' fills a clean closed surface keeping its vertices; 'volume' "
                           "carves the volume any triangle soup encloses (self-intersecting, open, multi-part) "
                           "by winding numbers; 'surface' weights the triangles themselves (cloth, cards); "
                           "'auto' is tetgen where the surface is clean, else volume.")(fn)
    return fn


# TetGen's switches where --tetgen is not given: the library's, MeshingOptions.switches (a quality mesh,
# radius-edge ratio at most 2, that keeps the surface's triangles), spelled out here since importing
# bbweights.domain would lengthen every command's start-up.
TETGEN_DEFAULT = "pq2Y"


def meshing_options(fn):
    """``--remesh``, ``--samples-per-bone``, ``--tetgen`` and :func:`domain_options`: how MESH becomes the domain.

    For the commands that take any mesh (``bbw weights``, ``bbw compare``);
    :func:`check_meshing_options` checks what they are given.
    """
    fn = domain_options(fn)
    fn = click.option("--tetgen", "switches", default=TETGEN_DEFAULT, show_default=True,
                      help="3-D surfaces: TetGen switches (p, q, a, Y, A, M, O, S, T, V, Q, C; 'p' required).")(fn)
    fn = click.option("--samples-per-bone", type=click.IntRange(0, 1000), default=10, show_default=True,
                      help="3-D surfaces: points embedded along each bone when tetrahedralizing.")(fn)
    fn = click.option("--remesh", is_flag=True,
                      help="2-D: re-triangulate around the handles, keeping the vertices.")(fn)
    return fn


def check_meshing_options(switches: str, domain: str) -> None:
    """Refuse ``--tetgen`` switches that TetGen would refuse (or crash on), and ``--tetgen`` with a
    ``--domain`` that TetGen does not make.

    Raises
    ------
    InputError
        Naming the option.
    """
    from ..domain import check_tetgen_switches
    from ..errors import InputError

    try:
        check_tetgen_switches(switches)
    except InputError as exc:
        raise InputError(str(exc).replace("TetGen switches", "--tetgen", 1)) from None
    if switches != TETGEN_DEFAULT and domain in ("volume", "surface"):
        raise InputError(f"--tetgen does not apply to --domain {domain} (TetGen fills clean closed surfaces only)")


def check_domain_options(data, mesh: str, domain: str, resolution) -> None:
    """Refuse ``--domain`` and ``--resolution`` for a mesh that is used as it is (2-D, or tetrahedra).

    Raises
    ------
    InputError
        Naming the option and the mesh.
    """
    import numpy as np

    from ..errors import InputError

    V = data.vertices
    tets = data.tetrahedra is not None and len(data.tetrahedra)
    planar = V.shape[1] == 2 or float(np.ptp(V[:, 2])) <= 1e-12 * max(float(np.ptp(V, axis=0).max()), 1e-300)
    if not (tets or planar):
        return
    what = "tetrahedra, which are used as they are" if tets else "a 2-D mesh, used as it is"
    for flag, given in ((f"--domain {domain}", domain != "auto"), ("--resolution", resolution is not None)):
        if given:
            raise InputError(f"{flag} applies to 3-D triangle surfaces, but {mesh} is {what}")


def json_safe(x):
    """``x`` with every NaN or infinite float replaced by None (strict JSON has no NaN)."""
    import math

    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    return x
