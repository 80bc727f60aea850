"""Files beamcart writes: atomic files, JSON, canonical hashes and output folders.

The rules every command follows (``docs/robustness.md``):

* a file is written to a temporary name in its destination folder and renamed onto its final
  name (:func:`atomic_write`), so a reader sees the old file or the complete new one;
* an output folder is built in a hidden sibling and moved into place at the end
  (:class:`OutputDir`); the move is exclusive: two beamcart processes committing the same folder
  are serialised by a lock on the parent folder, and the second one never replaces the first one's
  result silently. Every command builds its folder through :func:`output_folder` (commit at the
  end, discard on any error or Ctrl-C);
* ``force`` replaces only a folder that beamcart wrote itself (it holds one of beamcart's marker
  files, :data:`MARKERS`, carrying beamcart's version), never the current directory, one of its
  parents, the home directory or a filesystem root;
* files and folders get the permissions the user's umask gives (0666/0777 masked), as any other
  program's would;
* a full disk (``ENOSPC``) or an exhausted quota (``EDQUOT``) is one :class:`DiskFullError` with
  a one-line message naming the file: every file is built in memory first where that is cheap
  (:func:`write_bytes`, :func:`write_netcdf`, :func:`write_figure`), its size checked against
  the free space before anything is written (:func:`check_free_space`), and a write that fails
  all the same is caught by :func:`atomic_write` and :func:`output_folder`, which remove their
  temporaries and leave the destination as it was.

This module imports no other beamcart module but :mod:`beamcart.core.provenance` (the key by
which a folder is known for beamcart's).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import os
import re
import shutil
import tempfile
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

from .provenance import VERSION_KEY

__all__ = [
    "DISK_FULL",
    "MARKERS",
    "MIN_OUTPUT_BYTES",
    "DiskFullError",
    "OutputDir",
    "OutputError",
    "atomic_write",
    "canonical_json",
    "check_free_space",
    "digest",
    "disk_full_errno",
    "free_bytes",
    "json_default",
    "output_folder",
    "pid_alive",
    "write_bytes",
    "write_figure",
    "write_json",
    "write_netcdf",
    "write_text",
]

#: Files that mark a folder as written by beamcart (``--force`` replaces only such folders):
#: ``run``/``reproduce`` write ``summary.json``, ``sweep`` ``sweep.json``, ``design``
#: ``design.json`` and ``slowflow`` ``slowflow.json`` (JSON with a ``beamcart_version`` key,
#: :data:`~beamcart.core.provenance.VERSION_KEY`); ``tune`` writes ``tuning.nc`` (global
#: attribute ``beamcart_version``).
MARKERS = ("summary.json", "sweep.json", "tuning.nc", "design.json", "slowflow.json")


#: file inside a folder :class:`OutputDir` is building (removed when it is committed)
BUILDING_MARKER = ".beamcart-building"
#: the names of atomic_write's temporary files
_TMP_FILE = re.compile(r"\.(.+)\.[a-z0-9_]{8}\.tmp")
#: the names of beamcart's temporary folders (``tempfile.mkdtemp`` adds 8 characters)
_TMP_NAME = re.compile(r"\..+\.tmp-(\d+)-(?:[a-z0-9_]{8}|old)")
#: top-level folders that hold kernel pseudo-filesystems, never output
_PSEUDO_FILESYSTEMS = ("proc", "sys", "dev")


class OutputError(ValueError):
    """An output path that cannot (or must not) be written; the message says why."""


#: The errors of a full disk, and how messages name them.
DISK_FULL = {errno.ENOSPC: "no space left on device", errno.EDQUOT: "disk quota exceeded"}
#: Their C-library texts, for libraries that pass them on in a message only (ffmpeg's stderr)
_DISK_FULL_TEXT = {errno.ENOSPC: "No space left on device", errno.EDQUOT: "Disk quota exceeded"}

#: Free bytes below which :func:`output_folder` refuses before the command computes anything:
#: the smallest output folder a command writes (``design --no-plot`` of a 3-point grid) holds
#: 20 kB.
MIN_OUTPUT_BYTES = 16 * 1024


class DiskFullError(OSError):
    """A file beamcart writes did not fit: no space left on its device, or the quota is used up.

    ``str()`` is the one line the CLI prints: ``no space left on device writing <path>: N bytes
    needed, M free`` (the numbers where they are known). Whoever raised it removed the
    temporaries it made and left the destination as it was.

    Parameters
    ----------
    path : str or Path
        The file (or output folder) being written, as the user named it.
    needed : int, optional
        Bytes it needs on the device, if known.
    free : int, optional
        Bytes free there, if a check before writing measured them.
    code : int
        ``errno.ENOSPC`` or ``errno.EDQUOT``.
    """

    def __init__(
        self,
        path: str | Path,
        needed: int | None = None,
        free: int | None = None,
        code: int = errno.ENOSPC,
    ) -> None:
        super().__init__(code, DISK_FULL.get(code, os.strerror(code)), str(path))
        self.path = Path(path)
        self.needed = needed
        self.free = free

    def __str__(self) -> str:
        text = f"{self.strerror} writing {self.path}"
        if self.needed is not None:
            text += f": {self.needed} bytes needed"
            if self.free is not None:
                text += f", {self.free} free"
        return text

    def __reduce__(self) -> Any:
        # a sweep's process or Dask worker raises it; the caller gets it back unpickled
        return (type(self), (str(self.path), self.needed, self.free, self.errno))

    def moved(self, src: Path, dest: Path) -> DiskFullError:
        """Return the same error naming ``dest`` for a path inside ``src`` (a folder being built).

        Parameters
        ----------
        src, dest : Path
            The hidden folder a command writes into, and its destination.

        Returns
        -------
        DiskFullError
        """
        try:
            rel = self.path.relative_to(src)
        except ValueError:
            return self
        path = dest if rel == Path() else dest / rel
        return DiskFullError(path, self.needed, self.free, self.errno or errno.ENOSPC)


def disk_full_errno(exc: BaseException) -> int | None:
    """Tell whether ``exc`` comes from a full disk: the errno (ENOSPC, EDQUOT) or None.

    Looks through the exceptions it was raised from or during (``__cause__``, ``__context__``):
    h5py, Pillow and matplotlib raise the ``OSError`` of the failed write, or another error
    while handling it. An ``OSError`` that only says so in its text (a subprocess's message
    passed on) counts too.

    Parameters
    ----------
    exc : BaseException
        Any exception; a ``KeyboardInterrupt`` or ``SystemExit`` is never a full disk.

    Returns
    -------
    int or None
    """
    if not isinstance(exc, Exception):
        return None
    seen: set[int] = set()
    todo: list[BaseException] = [exc]
    while todo:
        e = todo.pop()
        if id(e) in seen:
            continue
        seen.add(id(e))
        if isinstance(e, OSError):
            if e.errno in DISK_FULL:
                return int(e.errno)
            for code, text in _DISK_FULL_TEXT.items():
                if text in str(e):
                    return code
        todo += [c for c in (e.__cause__, e.__context__) if c is not None]
    return None


def _as_disk_full(
    exc: BaseException, path: Path, needed: int | None = None
) -> DiskFullError | None:
    """``exc`` as a :class:`DiskFullError` about ``path`` (None if it is not a full disk)."""
    if isinstance(exc, DiskFullError):
        return exc
    code = disk_full_errno(exc)
    return None if code is None else DiskFullError(path, needed, code=code)


def free_bytes(path: str | Path) -> int | None:
    """Bytes that can still be written on the filesystem holding ``path``.

    Parameters
    ----------
    path : str or Path
        A file or folder, existing or not (its nearest existing ancestor is asked).

    Returns
    -------
    int or None
        What an unprivileged user may use (``df``'s "Available"); for root, also the blocks the
        filesystem reserves for it. None if the filesystem cannot tell.
    """
    p = Path(path).absolute()
    while not p.exists() and p.parent != p:
        p = p.parent
    try:
        st = os.statvfs(p)
    except OSError:
        return None
    blocks = st.f_bfree if os.geteuid() == 0 else st.f_bavail
    return int(blocks * st.f_frsize)


def check_free_space(path: str | Path, size: int) -> None:
    """Refuse to write ``size`` bytes at ``path`` if its filesystem has not that much free.

    Parameters
    ----------
    path : str or Path
        The file to be written (or an output folder); named in the message.
    size : int
        Its size in bytes. The check asks for it in whole 4 KiB blocks plus one more (the
        file's metadata), which is what a filesystem takes for it.

    Raises
    ------
    DiskFullError
        ``... writing <path>: N bytes needed, M free``; nothing was written.
    """
    free = free_bytes(path)
    if free is None:
        return
    block = 4096
    needed = (-(-int(size) // block) + 1) * block
    if needed > free:
        raise DiskFullError(path, needed, free)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def json_default(o: Any) -> Any:
    """``default=`` hook of :func:`json.dumps` for NumPy scalars and arrays.

    Parameters
    ----------
    o : object
        The object :mod:`json` could not serialise.

    Returns
    -------
    object
        A plain Python equivalent.

    Raises
    ------
    TypeError
        For anything else.
    """
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def canonical_json(data: Any) -> str:
    """Return the canonical JSON text of ``data``: sorted keys, no spaces, NumPy values plain.

    Parameters
    ----------
    data : object
        JSON-able data (dicts, lists, numbers, strings).

    Returns
    -------
    str
        Equal data give equal text.
    """
    return json.dumps(data, sort_keys=True, separators=(",", ":"), default=json_default)


def digest(data: Any) -> str:
    """SHA-256 (hex) of :func:`canonical_json` of ``data``: the one hash beamcart uses.

    Parameters
    ----------
    data : object
        JSON-able data.

    Returns
    -------
    str
        64 hex digits.
    """
    return hashlib.sha256(canonical_json(data).encode()).hexdigest()


def _check_room(dest: Path) -> None:
    """Refuse an output folder on a filesystem with less than :data:`MIN_OUTPUT_BYTES` free."""
    free = free_bytes(dest)
    if free is not None and free < MIN_OUTPUT_BYTES:
        raise DiskFullError(dest, MIN_OUTPUT_BYTES, free)


def atomic_write(path: str | Path, write: Callable[[Path], Any], size: int | None = None) -> Path:
    """Call ``write(tmp_path)``, then rename the temporary file onto ``path`` atomically.

    Parameters
    ----------
    path : str or Path
        Destination file; its folder is created if needed.
    write : callable
        Writes the content to the path it is given.
    size : int, optional
        The bytes ``write`` will write, if known: checked against the free space first
        (:func:`check_free_space`).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    DiskFullError
        If the disk has no room for it (before anything is written, when ``size`` is given) or
        ``write`` failed for want of space (``ENOSPC``, ``EDQUOT``; also raised by a library
        while handling it).

    Notes
    -----
    The temporary file lives in the destination folder (same filesystem) and is removed if
    ``write`` fails, so ``path`` is either the complete new file or untouched. The file gets the
    permissions of the umask (``mkstemp`` alone would make it 0600).
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if size is not None:
            check_free_space(path, size)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        os.close(fd)
        try:
            write(Path(tmp))
            os.chmod(tmp, 0o666 & ~_umask())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except Exception as exc:
        full = _as_disk_full(exc, path, size)
        if full is None:
            raise
        raise full from None  # the library's own traceback says no more than the line
    return path


def write_bytes(path: str | Path, data: bytes | bytearray | memoryview) -> Path:
    """Write ``data`` atomically, after checking that it fits (:func:`atomic_write`).

    Parameters
    ----------
    path : str or Path
        Destination file.
    data : bytes-like
        Content.

    Returns
    -------
    Path
        ``path``.
    """
    return atomic_write(path, lambda tmp: tmp.write_bytes(data), size=memoryview(data).nbytes)


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) atomically (:func:`write_bytes`).

    Parameters
    ----------
    path : str or Path
        Destination file.
    text : str
        Content.

    Returns
    -------
    Path
        ``path``.
    """
    return write_bytes(path, text.encode("utf-8"))


def write_netcdf(path: str | Path, ds: Any, encoding: Mapping[Any, Any] | None = None) -> Path:
    """Write an :class:`xarray.Dataset` as NetCDF-4 (h5netcdf) atomically (:func:`write_bytes`).

    The file is built in memory, so its exact size is checked against the free space before
    anything is written, and HDF5 never writes to a disk that fills up: when it does, h5py's
    finalizers try to flush the half-written file again and again (a traceback each) and the
    process ended in a segmentation fault (issue #23).

    Parameters
    ----------
    path : str or Path
        Destination file.
    ds : xarray.Dataset
        The data.
    encoding : dict, optional
        Per-variable encoding (``zlib``, ``_FillValue``, ...), as :meth:`xarray.Dataset.to_netcdf`
        takes it.

    Returns
    -------
    Path
        ``path``.
    """
    data = ds.to_netcdf(None, engine="h5netcdf", encoding=encoding)
    return write_bytes(path, data)


def write_figure(path: str | Path, fig: Any, **kwargs: Any) -> Path:
    """Save a matplotlib figure atomically (:func:`write_bytes`), rendered in memory first.

    Parameters
    ----------
    path : str or Path
        Destination file; its suffix gives the format (``.png``) unless ``format`` is given.
    fig : matplotlib.figure.Figure
        The figure.
    **kwargs
        For :meth:`~matplotlib.figure.Figure.savefig` (``dpi``, ``metadata``, ...).

    Returns
    -------
    Path
        ``path``.
    """
    import io

    buf = io.BytesIO()
    kwargs.setdefault("format", Path(path).suffix.lstrip(".").lower() or "png")
    fig.savefig(buf, **kwargs)
    return write_bytes(path, buf.getbuffer())


def write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` as indented JSON, atomically (:func:`atomic_write`).

    Parameters
    ----------
    path : str or Path
        Destination file.
    data : object
        JSON-able data; NumPy values are converted, NaN is written as ``NaN``.

    Returns
    -------
    Path
        ``path``.
    """
    return write_text(path, json.dumps(data, indent=2, default=json_default, allow_nan=True) + "\n")


def pid_alive(pid: int) -> bool:
    """Tell whether a process with this id exists (it may belong to another user).

    Parameters
    ----------
    pid : int
        Process id.

    Returns
    -------
    bool
        True if signal 0 can be sent to it or it exists but belongs to another user
        (``PermissionError``); False if there is no such process.
    """
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def is_beamcart_folder(path: Path) -> bool:
    """Tell whether ``path`` is a folder that beamcart wrote (a :data:`MARKERS` file, versioned).

    Parameters
    ----------
    path : Path
        A folder.

    Returns
    -------
    bool
        True if one of its marker files carries a ``beamcart_version`` (or, for a version 0.1
        ``sweep.json``, a ``sha256``); False otherwise, also for unreadable markers.
    """
    for name in MARKERS:
        f = path / name
        if not f.is_file():
            continue
        if name.endswith(".json"):
            try:
                data = json.loads(f.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                continue
            if isinstance(data, dict) and VERSION_KEY in data:
                return True
            if name == "sweep.json" and isinstance(data, dict) and "sha256" in data:
                return True  # sweeps of version 0.1
        else:
            try:
                import h5py

                with h5py.File(f, "r") as h:
                    if VERSION_KEY in h.attrs:
                        return True
            except (OSError, ImportError):
                continue
    return False


def _protected(path: Path) -> str | None:
    """Why ``path`` may never be replaced (None if it may)."""
    p = path.resolve()
    cwd = Path.cwd().resolve()
    if p == cwd or p in cwd.parents:
        return "it is the current directory or one of its parents"
    if p == Path.home().resolve():
        return "it is the home directory"
    if p.parent == p:
        return "it is a filesystem root"
    return None


def check_output_path(
    dest: str | Path, force: bool, flag: str = "--out", resume: str | None = None
) -> Path:
    """Validate an output folder before anything is written; returns it as a :class:`Path`.

    Parameters
    ----------
    dest : str or Path
        The folder a command will create (or replace).
    force : bool
        Whether an existing non-empty folder may be replaced.
    flag : str
        Name of the option in messages.
    resume : str, optional
        A marker file (e.g. ``"sweep.json"``): without ``force``, a non-empty folder holding it
        is accepted as one to resume in place (nothing in it is deleted or replaced).

    Returns
    -------
    Path

    Raises
    ------
    OutputError
        If the path is a file, lies under a file, is not writable, or exists and may not be
        replaced (no ``force``, not written by beamcart, or a protected folder).
    """
    if str(dest).strip() == "":
        raise OutputError(f"{flag} must not be empty")
    d = Path(dest)
    top = d.absolute().parts[1:3]
    if top and top[0] in _PSEUDO_FILESYSTEMS and tuple(top) != ("dev", "shm"):
        raise OutputError(f"{flag} {d}: /{top[0]} is not a place for output (a kernel filesystem)")
    why = _protected(d)
    if why is not None:
        raise OutputError(f"{flag} {d} cannot be an output folder: {why}")
    if d.is_symlink():
        raise OutputError(f"{flag} {d} is a symbolic link; give the folder it points to")
    if d.exists() and not d.is_dir():
        raise OutputError(f"{flag} {d} exists and is not a directory")
    if d.is_dir() and os.path.ismount(d):
        raise OutputError(
            f"{flag} {d} is a mount point, which cannot be replaced; write into a folder inside it"
        )
    resuming = not force and resume is not None and (d / resume).is_file()
    if d.is_dir() and any(d.iterdir()) and not resuming:
        if not force:
            raise OutputError(
                f"{flag} {d} already exists and is not empty (use --force to replace it)"
            )
        if not is_beamcart_folder(d):
            raise OutputError(
                f"{flag} {d} was not written by beamcart (none of {', '.join(MARKERS)}); --force "
                "replaces only beamcart's own output folders: choose another or remove it yourself"
            )
        foreign = foreign_entries(d)
        if foreign:
            shown = ", ".join(foreign[:5]) + (", ..." if len(foreign) > 5 else "")
            raise OutputError(
                f"{flag} {d} holds files beamcart did not write ({shown}); --force would delete "
                "them: move them out or choose another folder"
            )
    # the nearest existing ancestor must be a writable directory
    anc = d.absolute().parent
    while not anc.exists():
        anc = anc.parent
    if not anc.is_dir():
        raise OutputError(f"{flag} {d} lies under {anc}, which is not a directory")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise OutputError(f"{flag} {d}: {anc} is not writable")
    return d


#: What each command writes into its output folder, told apart by its marker file
_RUN_FILES = ("summary.json", "response.nc", "response.png")  # beamcart run
_TUNE_FILES = ("tuning.csv", "tuning.nc", "tuning.png")  # beamcart tune --profile
_SWEEP_FILES = ("sweep.json", "table.nc", "table.csv", "runs")  # beamcart sweep
_DESIGN_FILES = ("design.json", "landscape.nc", "landscape.png", "pareto.png")  # beamcart design
_SLOWFLOW_FILES = ("slowflow.json", "slowflow.nc", "slowflow.png")  # beamcart slowflow
_RUN_RECORD = re.compile(r"run_\d{5}_[0-9a-f]{12}\.json")  # runs/ of a sweep


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8")) if path.is_file() else None
    except (OSError, ValueError):
        return None


def owned_names(folder: Path) -> set[str]:
    """Name the entries of ``folder`` that the beamcart command which wrote it writes.

    Told from the marker files (:data:`MARKERS`): a ``summary.json`` listing ``figures`` is
    ``beamcart reproduce``'s (those figures, its ``animations``' GIFs, ``summary.json``,
    ``report.html``), another one
    ``beamcart run``'s; a ``sweep.json`` a sweep's; a beamcart ``tuning.nc`` ``tune``'s; a
    ``design.json`` ``design``'s; a ``slowflow.json`` ``slowflow``'s.

    Parameters
    ----------
    folder : Path
        An output folder.

    Returns
    -------
    set of str
        Exact names (no patterns): nothing a user could name alike is taken for beamcart's.
    """
    names: set[str] = set()
    summary = _read_json(folder / "summary.json")
    if isinstance(summary, dict) and VERSION_KEY in summary:
        figures = summary.get("figures")
        if isinstance(figures, list):
            names |= {f"{f}.png" for f in figures if isinstance(f, str)}
            names |= {"summary.json", "report.html"}
            anims = summary.get("animations")  # reproduce's GIFs: {case: {"path": name, ...}}
            if isinstance(anims, dict):
                names |= {
                    a["path"]
                    for a in anims.values()
                    if isinstance(a, dict) and isinstance(a.get("path"), str)
                    and "/" not in a["path"] and a["path"].endswith(".gif")
                }  # fmt: skip
        else:
            names |= set(_RUN_FILES)
    sweep = _read_json(folder / "sweep.json")
    if isinstance(sweep, dict) and (VERSION_KEY in sweep or "sha256" in sweep):
        names |= set(_SWEEP_FILES)
    if (folder / "tuning.nc").is_file() and is_beamcart_folder(folder):
        names |= set(_TUNE_FILES)
    design = _read_json(folder / "design.json")
    if isinstance(design, dict) and VERSION_KEY in design:
        names |= set(_DESIGN_FILES)
    slow = _read_json(folder / "slowflow.json")
    if isinstance(slow, dict) and VERSION_KEY in slow:
        names |= set(_SLOWFLOW_FILES)
    return names


def _is_temp_of(name: str, owned: set[str] | None) -> bool:
    """Tell whether ``name`` is an atomic_write temporary (``.<name>.<8 chars>.tmp``) we own."""
    m = _TMP_FILE.fullmatch(name)
    if m is None:
        return False
    target = m.group(1)
    return _RUN_RECORD.fullmatch(target) is not None if owned is None else target in owned


def foreign_entries(folder: Path) -> list[str]:
    """List the entries of ``folder`` that the command which wrote it did not write.

    Parameters
    ----------
    folder : Path
        An output folder.

    Returns
    -------
    list of str
        Sorted names (:func:`owned_names`; inside ``runs/`` only run records
        ``run_<5 digits>_<12 hex>.json`` and their temporaries are beamcart's). Symbolic links
        are never beamcart's.
    """
    owned = owned_names(folder)
    out = []
    for p in sorted(folder.iterdir()):
        if p.is_symlink() or not (p.name in owned or _is_temp_of(p.name, owned)):
            out.append(p.name)
        elif p.name == "runs" and p.is_dir():
            out += [
                f"runs/{q.name}"
                for q in sorted(p.iterdir())
                if q.is_symlink()
                or not (
                    (q.is_file() and _RUN_RECORD.fullmatch(q.name)) or _is_temp_of(q.name, None)
                )
            ]
    return out


@contextlib.contextmanager
def _locked(folder: Path) -> Iterator[None]:
    """Exclusive lock on ``folder`` (flock on the directory itself: no lock file to leave)."""
    fd = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock


class OutputDir:
    """Build an output folder in a hidden sibling and move it into place at the end.

    Parameters
    ----------
    dest : str or Path
        The folder to create; validated by :func:`check_output_path` before anything is written.
    force : bool
        Replace an existing folder that beamcart wrote (only once the new one is complete).

    Notes
    -----
    The destination is either absent (until :meth:`commit`) or complete. :meth:`commit` is
    exclusive: if another process committed the same destination meanwhile, the new result is
    kept under a fresh name, reported by :class:`OutputError`; ``force`` replaces only the
    folder that was there when this one was created.
    """

    def __init__(self, dest: str | Path, force: bool) -> None:
        self.dest = check_output_path(dest, force)
        self.force = force
        # what --force agreed to replace: the folder there now (or nothing). Another run that
        # commits onto dest meanwhile swaps in a new folder (a new inode); commit refuses to
        # replace that one as well, so two --force runs racing for one dest never lose a result
        self._seen = _identity(self.dest)
        self.dest.parent.mkdir(parents=True, exist_ok=True)
        clean_stale(self.dest.parent)  # first: a killed run's folder may be what fills the disk
        _check_room(self.dest)  # before any work: a full disk is refused now, not after it
        self.tmp = Path(
            tempfile.mkdtemp(prefix=f".{self.dest.name}.tmp-{os.getpid()}-", dir=self.dest.parent)
        )
        self._lock_fd: int | None = None
        try:
            os.chmod(self.tmp, 0o777 & ~_umask())
            # held while the folder is built: clean_stale of any process (even one in another
            # pid namespace, where our pid means nothing) sees that the folder is in use
            self._lock_fd = os.open(self.tmp, os.O_RDONLY)
            fcntl.flock(self._lock_fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            # marks the folder as ours until it is committed: clean_stale removes only such
            # folders
            (self.tmp / BUILDING_MARKER).touch()
        except BaseException:  # e.g. no inode left for the marker
            self.discard()
            raise

    def path(self, name: str) -> Path:
        """Path of ``name`` inside the folder being built.

        Parameters
        ----------
        name : str
            File name.

        Returns
        -------
        Path
        """
        return self.tmp / name

    def commit(self) -> Path:
        """Move the finished folder onto the destination; returns the destination.

        Returns
        -------
        Path

        Raises
        ------
        OutputError
            If the destination was filled by someone else meanwhile (and ``force`` is not set,
            or it is not beamcart's): the result is kept under a name the message gives.
        """
        (self.tmp / BUILDING_MARKER).unlink(missing_ok=True)  # a finished folder: no marker
        with _locked(self.dest.parent):
            conflict = None
            if self.dest.exists() and not (self.dest.is_dir() and not any(self.dest.iterdir())):
                if not self.force or _identity(self.dest) != self._seen:
                    conflict = "was written by another process meanwhile"
                elif not self.dest.is_dir() or not is_beamcart_folder(self.dest):
                    conflict = "was replaced by something beamcart did not write"
                elif foreign_entries(self.dest):
                    conflict = "now holds files beamcart did not write"
            if conflict is not None:
                keep = _free_name(self.dest)
                os.rename(self.tmp, keep)
                self._unlock()
                raise OutputError(
                    f"{self.dest} {conflict}; nothing was replaced, this result is in {keep}"
                )
            try:
                self._swap_in()
            except OSError as exc:
                keep = _free_name(self.dest)
                os.rename(self.tmp, keep)
                self._unlock()
                raise OutputError(
                    f"cannot move the result onto {self.dest} ({exc.strerror}); it is in {keep}"
                ) from None
        self._unlock()
        return self.dest

    def _swap_in(self) -> None:
        if self.dest.exists() and any(self.dest.iterdir()):
            if _exchange(self.tmp, self.dest):  # one atomic swap: tmp now holds the old one
                shutil.rmtree(self.tmp, ignore_errors=True)
            else:  # no renameat2: two renames (the old folder is kept if killed between)
                old = self.dest.with_name(f".{self.dest.name}.tmp-{os.getpid()}-old")
                os.rename(self.dest, old)
                try:
                    os.rename(self.tmp, self.dest)
                except OSError:
                    os.rename(old, self.dest)  # put the previous result back
                    raise
                shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(self.tmp, self.dest)  # onto nothing, or onto an empty folder

    def discard(self) -> None:
        """Remove the folder being built (after a failure)."""
        shutil.rmtree(self.tmp, ignore_errors=True)
        self._unlock()

    def _unlock(self) -> None:
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None


@contextlib.contextmanager
def output_folder(dest: str | Path, force: bool, resume: str | None = None) -> Iterator[Path]:
    """Build the output folder ``dest``: yield the folder to write into, then commit it.

    The one place a command's output folder is made: an :class:`OutputDir` is built in a hidden
    sibling and moved onto ``dest`` when the ``with`` block ends; any exception (a failure,
    Ctrl-C) discards it and propagates, so ``dest`` is untouched.

    Parameters
    ----------
    dest : str or Path
        The folder (validated by :func:`check_output_path` before anything is written).
    force : bool
        Replace an existing folder that beamcart wrote (only once the new one is complete).
    resume : str, optional
        A marker file (``"sweep.json"``): a folder that may be resumed in place. Without
        ``force`` (or when ``dest`` is absent or empty) the yielded folder is ``dest`` itself
        (not created here), written in place and never deleted, also on an exception; with
        ``force`` a non-empty
        ``dest`` is rebuilt beside it and swapped in at the end, as without ``resume``.

    Yields
    ------
    Path
        The folder to write into.

    Raises
    ------
    OutputError
        From :func:`check_output_path` (before anything is written) or
        :meth:`OutputDir.commit`.
    DiskFullError
        If the filesystem holds less than :data:`MIN_OUTPUT_BYTES` free (before anything is
        done), or a file written in the block did not fit (ENOSPC, EDQUOT): the folder being
        built is removed, ``dest`` is left as it was, and the message names the file under
        ``dest`` (or ``dest``).
    """
    if resume is not None:
        d = check_output_path(dest, force=force, resume=resume)
        if not (force and d.is_dir() and any(d.iterdir())):
            _check_room(d)
            try:
                yield d
            except Exception as exc:  # the files written in place stay: they are complete
                full = _as_disk_full(exc, d)
                if full is None:
                    raise
                raise full from None
            return
    try:
        out = OutputDir(dest, force)
    except Exception as exc:
        full = _as_disk_full(exc, Path(dest))
        if full is None:
            raise
        raise full from None
    try:
        yield out.tmp
        out.commit()
    except BaseException as exc:
        out.discard()
        full = _as_disk_full(exc, out.dest)
        if full is None:
            raise
        raise full.moved(out.tmp, out.dest) from None


def _identity(path: Path) -> tuple[int, int] | None:
    """``(device, inode)`` of a non-empty folder or a file at ``path``; None if absent or empty."""
    try:
        st = path.stat()
        if path.is_dir() and not any(path.iterdir()):
            return None
    except OSError:
        return None
    return (st.st_dev, st.st_ino)


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux ``renameat2(RENAME_EXCHANGE)``); False if unsupported."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    rc = fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange)
    return rc == 0


def _free_name(dest: Path) -> Path:
    for i in range(1, 10_000):
        cand = dest.with_name(f"{dest.name}.{i}")
        if not cand.exists():
            return cand
    raise OutputError(f"no free name next to {dest}")  # pragma: no cover


def _in_use(folder: Path) -> bool:
    """Tell whether a live :class:`OutputDir` holds the lock on ``folder``."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return True  # cannot tell: leave it alone
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)
    return False


def clean_stale(folder: Path) -> list[Path]:
    """Remove temporary folders of killed beamcart runs in ``folder`` (owner process gone).

    Parameters
    ----------
    folder : Path
        Where output folders are created.

    Returns
    -------
    list of Path
        The folders removed. Only folders with the names beamcart gives its temporary folders
        (``.<name>.tmp-<pid>-<8 characters of mkdtemp>``), of a process that is gone, not locked,
        and holding :data:`BUILDING_MARKER` (or empty) are removed; ``.<name>.tmp-<pid>-old``
        (a previous result moved aside) only if it is a beamcart folder whose destination is
        back in place. Every
        command that writes an output folder cleans its parent folder, whatever the name of the
        folder it writes.
    """
    removed: list[Path] = []
    if not folder.is_dir():
        return removed
    for p in folder.glob(".*.tmp-*-*"):
        m = _TMP_NAME.fullmatch(p.name)
        if m is None:
            continue  # not a name beamcart gives: leave it alone
        pid = int(m.group(1))
        if not p.is_dir() or pid == os.getpid() or pid_alive(pid) or _in_use(p):
            continue  # in use
        if p.name.endswith("-old"):
            # the previous folder, moved aside by a commit that was killed before it finished:
            # keep it unless its destination is back in place (and it is beamcart's)
            dest = p.with_name(p.name[1:].rsplit(".tmp-", 1)[0])
            if not dest.exists() or not is_beamcart_folder(p):
                continue
        elif not (p / BUILDING_MARKER).is_file():
            with contextlib.suppress(OSError):
                p.rmdir()  # only if empty (killed before its marker): nothing can be lost
                removed.append(p)
            continue
        shutil.rmtree(p, ignore_errors=True)
        removed.append(p)
    return removed
