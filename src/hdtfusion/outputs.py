"""Output files that are never clobbered and never faked.

Every hdtfusion command that writes a file goes through :class:`SafeOutput`:

- an existing output is refused unless ``force`` is given (:class:`OutputExistsError`);
- the command writes to ``<stem>.partial<suffix>`` beside the output (the first such name that is
  free, so an earlier partial file is never overwritten either), a name that says what the file is
  if the process dies before it ends;
- :meth:`SafeOutput.commit` renames it to the output only when the job is complete (an existing
  output with ``force`` is replaced in that one rename, so it is intact until then);
- :meth:`SafeOutput.keep_partial` leaves it under its partial name (an interrupted job: what it
  has is kept and the caller says where), :meth:`SafeOutput.discard` removes it (a job that failed
  before it wrote anything worth keeping).

Used as a context manager, it does the three: commit at a normal end, keep the partial file on
Ctrl-C, discard it on an error. A committed output also removes the partial files earlier,
interrupted runs left beside it (they are superseded).

Commands that write a folder (``wellbeing``, ``batch``, ``demo``) go through :class:`SafeFolder`
the same way: the folder is written whole under ``DIR.partial/`` and renamed when complete, so an
interrupted run never leaves new files beside old ones.

Neither ever touches an input. Both take the command's ``inputs`` and refuse, with or without
``force``, an output that is an input, holds one (at any depth), is the working folder or lies
above it (:func:`check_apart`); the partial files an earlier run left are removed only when they
are no input either. ``force`` replaces only what an earlier run wrote: a folder is replaced only
when it carries the mark :class:`SafeFolder` leaves in every folder it writes (:data:`MARK`).
"""

from __future__ import annotations

import os
import re
import shutil
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, TypeVar

from ._validation import check_path
from .errors import HdtfusionError, InputError, OutputExistsError

#: The file :class:`SafeFolder` leaves in every folder it writes: ``--force`` replaces a folder
#: only when it holds this mark, so a folder hdtfusion did not write is never removed.
MARK = ".hdtfusion-output"

__all__ = [
    "MARK",
    "OutputExistsError",
    "SafeFolder",
    "SafeOutput",
    "check_apart",
    "ended_normally",
    "is_partial",
    "locations",
    "partial_path",
]


def partial_path(path: str | Path) -> Path:
    """Return the first free name ``<stem>.partial<suffix>``, ``<stem>.partial-2<suffix>``, … beside ``path``.

    Parameters
    ----------
    path : str or os.PathLike
        The output's path.

    Returns
    -------
    Path
        As above.

    Examples
    --------
    >>> partial_path("/nonexistent/session.mcap").name
    'session.partial.mcap'
    """
    p = check_path(path)
    for candidate in _partial_names(p):
        if not candidate.exists():
            return candidate
    raise OutputExistsError(f"no free partial name beside {p}: clean up its .partial files")


def check_apart(output: str | Path, inputs: Iterable[Any] = ()) -> Path:
    """Refuse an output that would overwrite, or replace a folder holding, an input or the working folder.

    With :math:`o` the output and :math:`i` an input (both resolved: symbolic links, ``..``), the
    output is refused when :math:`o = i` or :math:`i` lies under :math:`o` (the output holds the
    input or lies above it), and when the working folder is :math:`o` or lies under it. ``force``
    changes none of this: replacing such an output would delete what the command reads.

    Parameters
    ----------
    output : str or os.PathLike
        The output file or folder.
    inputs : iterable of str or os.PathLike
        The files and folders the command reads; None entries are left out.

    Returns
    -------
    Path
        The output, as given.

    Raises
    ------
    OutputExistsError
        Naming the output and the input (or the working folder) it would replace.

    Examples
    --------
    >>> check_apart("/nonexistent/out", ["/nonexistent/out/session.mcap"])
    Traceback (most recent call last):
    ...
    hdtfusion.errors.OutputExistsError: the output /nonexistent/out holds the input /nonexistent/out/session.mcap: \
choose an output apart from the inputs
    """
    p = check_path(output, "output")
    out = p.resolve()
    named = [("the input", check_path(i, "input")) for i in inputs if i is not None]
    for what, q in [*named, ("the working folder", Path.cwd())]:
        r = q.resolve()
        if r == out or (r.exists() and out.exists() and os.path.samefile(r, out)):
            raise OutputExistsError(f"the output {p} is {what} {q}: choose an output apart from the inputs")
        if r.is_relative_to(out):
            verb = "holds" if r.parent == out else "lies above"
            raise OutputExistsError(f"the output {p} {verb} {what} {q}: choose an output apart from the inputs")
    return p


def _is_input(candidate: Path, inputs: list[Path]) -> bool:
    """Whether ``candidate`` is one of the (resolved) ``inputs`` or holds one."""
    r = candidate.resolve()
    return any(i == r or i.is_relative_to(r) for i in inputs)


def _tag(k: int) -> str:
    """Return the k-th partial tag: ``.partial``, ``.partial-2``, and so on."""
    return ".partial" if k == 1 else f".partial-{k}"


#: What a partial tag looks like (the names :func:`_tag` gives).
_TAG = r"\.partial(-[0-9]+)?"


def is_partial(name: str, suffix: str = "") -> bool:
    """Whether the file or folder ``name`` is a partial output.

    ``X.partial.mcap`` or ``X.partial-2.mcap`` for ``suffix=".mcap"``, ``DIR.partial`` for a folder
    (``suffix=""``).

    Parameters
    ----------
    name : str
        A file or folder name.
    suffix : str
        The output's suffix (``""`` for a folder).

    Returns
    -------
    bool
        As above.

    Examples
    --------
    >>> is_partial("s.partial-3.mcap", ".mcap"), is_partial("s.mcap", ".mcap"), is_partial("wb.partial")
    (True, False, True)
    """
    if not (isinstance(name, str) and isinstance(suffix, str)):
        raise InputError(f"Expected a name and a suffix as strings, got {name!r} and {suffix!r}.")
    return re.search(_TAG + re.escape(suffix) + "$", name) is not None


def _partial_names(p: Path) -> Iterator[Path]:
    """``<stem>.partial<suffix>``, ``<stem>.partial-2<suffix>``, … beside the file ``p``."""
    for k in range(1, 10_000):
        yield p.with_name(f"{p.stem}{_tag(k)}{p.suffix}")


def _stale_partials(p: Path, own: Path, suffix: str | None = None) -> list[Path]:
    """Return the partial names of ``p`` left by earlier runs.

    The partial names of ``p`` (those :func:`_partial_names` or :func:`_folder_partials` give)
    that exist beside it, other than ``own``.
    """
    stem, suffix = (p.stem, p.suffix) if suffix is None else (p.name, suffix)
    pattern = re.compile(re.escape(stem) + _TAG + re.escape(suffix))
    return [q for q in p.parent.glob(f"{stem}.partial*{suffix}") if q != own and pattern.fullmatch(q.name)]


def _check_writable(folder: Path, what: Path) -> None:
    """Refuse before any work when ``folder`` (where ``what`` goes) is missing or not writable."""
    if not folder.is_dir():
        raise HdtfusionError(f"cannot write {what}: the folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise HdtfusionError(f"cannot write {what}: the folder {folder} is not writable")


_P = TypeVar("_P", bound="_Staged")


class _Staged:
    """What both kinds of output share as context managers.

    Commit when the block ends normally, keep the partial output on Ctrl-C, discard it when the job
    failed.
    """

    def commit(self) -> Path:
        raise NotImplementedError

    def keep_partial(self) -> Path | None:
        raise NotImplementedError

    def discard(self) -> None:
        raise NotImplementedError

    def __enter__(self: _P) -> _P:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: object, tb: object) -> None:
        if exc_type is None:
            self.commit()
        elif issubclass(exc_type, KeyboardInterrupt):
            self.keep_partial()
        else:
            self.discard()


class SafeOutput(_Staged):
    """One output file of a command, written under a partial name and renamed when complete.

    Parameters
    ----------
    path : str or Path
        Where the finished output goes.
    force : bool
        Replace an existing output (when the job completes) instead of refusing to start.
    inputs : iterable of str or Path
        What the command reads: an output that is one of them is refused (:func:`check_apart`),
        and no earlier partial file that is one of them is removed.
    """

    def __init__(self, path: str | Path, *, force: bool = False, inputs: Iterable[Any] = ()) -> None:
        inputs = [i for i in inputs if i is not None]
        self.path = check_apart(path, inputs)
        self._inputs = [Path(i).resolve() for i in inputs]
        if self.path.is_dir():
            raise OutputExistsError(f"{self.path} is a folder; give a file name for the output")
        if self.path.exists() and not force:
            raise OutputExistsError(f"{self.path} exists; pass --force to replace it")
        _check_writable(self.path.parent, self.path)
        self.partial = partial_path(self.path)
        self.state = "open"

    @property
    def location(self) -> Path | None:
        """Return where the file is now.

        Where the file is now: the output once committed, the partial name while being written or
        when kept, None when discarded.
        """
        if self.state == "committed":
            return self.path
        return None if self.state == "discarded" else self.partial

    def commit(self) -> Path:
        """Rename the partial file to the output, and remove the partial files earlier runs left beside it.

        Returns the output's path.

        Returns
        -------
        Path
            The output's path.
        """
        os.replace(self.partial, self.path)
        self.state = "committed"
        for stale in _stale_partials(self.path, self.partial):
            if not _is_input(stale, self._inputs):
                stale.unlink(missing_ok=True)
        return self.path

    def finish(self, complete: bool) -> Path | None:
        """:meth:`commit` when ``complete``, else :meth:`keep_partial`.

        The file's path (None if nothing was written).

        Parameters
        ----------
        complete : bool
            Whether the job ended normally (:func:`ended_normally`).

        Returns
        -------
        Path or None
            As above.
        """
        if not self.partial.exists():
            self.state = "discarded"
            return None
        return self.commit() if complete else self.keep_partial()

    def keep_partial(self) -> Path | None:
        """Leave the partial file where it is; its path, or None if nothing was written.

        Returns
        -------
        Path or None
            As above.
        """
        self.state = "partial"
        return self.partial if self.partial.exists() else None

    def discard(self) -> None:
        """Remove the partial file (the output, if any, is untouched)."""
        self.state = "discarded"
        self.partial.unlink(missing_ok=True)


class SafeFolder(_Staged):
    """One output folder of a command, written whole under ``DIR.partial/`` and renamed when complete.

    Parameters
    ----------
    path : str or Path
        Where the finished folder goes; its parent must exist and be writable.
    force : bool
        Replace an existing non-empty folder that an earlier run wrote (only once the job is
        complete) instead of refusing.
    inputs : iterable of str or Path
        What the command reads: an output that is, holds or lies above one of them is refused
        (:func:`check_apart`), and no earlier partial folder that holds one is removed.

    Notes
    -----
    An existing non-empty folder is refused without ``force`` (whatever it holds); an empty one is
    used. With ``force`` it is replaced only when it holds :data:`MARK`, which every folder this
    class writes holds: a folder of the user's own is never removed. As a context manager it
    commits at a normal end, keeps ``DIR.partial/`` on Ctrl-C (and says so through
    :attr:`partial`) and removes it on an error. A committed folder removes the ``DIR.partial*/``
    folders earlier, interrupted runs left.
    """

    def __init__(self, path: str | Path, *, force: bool = False, inputs: Iterable[Any] = ()) -> None:
        inputs = [i for i in inputs if i is not None]
        self.path = check_apart(path, inputs)
        self._inputs = [Path(i).resolve() for i in inputs]
        if self.path.exists() and not self.path.is_dir():
            raise OutputExistsError(f"{self.path} is a file; give a folder for the output")
        if self.path.is_dir() and any(self.path.iterdir()):
            if not force:
                raise OutputExistsError(f"{self.path} exists and is not empty; pass --force to replace it")
            if not (self.path / MARK).is_file():
                raise OutputExistsError(
                    f"{self.path} was not written by hdtfusion (it has no {MARK}), so --force does not replace it: "
                    "choose another folder, or empty it yourself"
                )
        _check_writable(self.path.parent, self.path)
        self.partial = next(q for q in _folder_partials(self.path) if not q.exists())
        self.partial.mkdir()
        (self.partial / MARK).write_text("written by hdtfusion; --force may replace this folder\n")
        self.state = "open"

    def keep_partial(self) -> Path | None:
        """Leave the partial folder where it is (an interrupted job); its path.

        Returns
        -------
        Path or None
            The partial folder, None if it was never made.
        """
        self.state = "partial"
        return self.partial

    def commit(self) -> Path:
        """Put the partial folder in the output's place (the old one, if any, is removed only then).

        Returns
        -------
        Path
            The output folder.
        """
        old = None
        if self.path.exists():
            old = self.path.with_name(f".{self.path.name}.replaced-{os.getpid()}")
            os.replace(self.path, old)
        os.replace(self.partial, self.path)
        self.state = "committed"
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        for stale in _stale_partials(self.path, self.partial, suffix=""):
            if stale.is_dir() and not _is_input(stale, self._inputs):
                shutil.rmtree(stale, ignore_errors=True)
        return self.path

    def discard(self) -> None:
        """Remove the partial folder (the output, if any, is untouched)."""
        self.state = "discarded"
        shutil.rmtree(self.partial, ignore_errors=True)


def _folder_partials(path: Path) -> Iterator[Path]:
    """``DIR.partial``, ``DIR.partial-2``, … beside the folder ``DIR``."""
    for k in range(1, 10_000):
        yield path.with_name(f"{path.name}{_tag(k)}")


def locations(outputs: list[SafeOutput]) -> str:
    """Return the comma-separated :attr:`SafeOutput.location` of the outputs that hold something, or ``"nothing"``.

    Parameters
    ----------
    outputs : list of SafeOutput
        The job's outputs.

    Returns
    -------
    str
        As above.
    """
    try:
        found = [o.location for o in outputs]
    except (TypeError, AttributeError):
        raise InputError("Expected a list of SafeOutput.") from None
    return ", ".join(str(x) for x in found if x is not None) or "nothing"


def ended_normally(ended: str) -> bool:
    """Tell whether a job that ended so ended normally.

    Whether a job that ended so (``"complete"``, ``"stopped by …"``, ``"interrupted …"``,
    ``"failed: …"``) produced a complete output: it ran to its end, or it had no set end and was
    stopped (Ctrl-C or a signal is then how it ends).

    Parameters
    ----------
    ended : str
        How the job ended.

    Returns
    -------
    bool
        As above.
    """
    if not isinstance(ended, str):
        raise InputError(f"Expected how the job ended as a string, got {ended!r}.")
    return ended == "complete" or ended.startswith("stopped")
