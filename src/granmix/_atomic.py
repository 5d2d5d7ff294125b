"""The one file writer of granmix: atomic, through symlinks, with the user's umask.

Every file granmix writes (CSV tables, reports, figures' data, netCDF,
checkpoints, store and cache records) goes through :func:`atomic_path`:

* The data go to a temporary file in the target's folder, are flushed to disk
  (fsync), and the temporary file is renamed over the target (os.replace): a
  reader sees the old file or the new one, never a torn one.
* A symlink is followed: the file it points to is replaced, the link stays.
* A character device or a FIFO (``/dev/null``, ``/dev/stdout``, a named pipe)
  is written to directly (no temporary file, no rename: it stays what it is);
  a block device, a socket or a folder is refused.
* The new file gets the mode of the file it replaces, or ``0o666`` less the
  umask for a new file (as ``open`` would give it).
* ``overwrite``: a callable that says whether an existing regular file may be
  replaced (for example: whether granmix wrote it); a file it refuses is left
  untouched and :class:`~granmix.errors.OutputError` says ``--force``.
* Any OS failure (read-only or full file system, a path under a regular file,
  no permission) is one :class:`~granmix.errors.OutputError` naming the
  parameter, and the target is untouched.

:func:`check_writable` makes the same checks, and a trial write, before a
long computation starts; :func:`check_free_space` refuses, before it starts,
output that the disk cannot hold.  A large file is written in pieces through
:func:`atomic_path` (or :func:`atomic_open` for a text or binary stream): the
pieces go to the temporary file, and the target appears only when the last one
is written.  A run killed with ``kill -9`` leaves that temporary file behind
(never a half target); :func:`remove_stale_temps` deletes it on the next run.
"""

from __future__ import annotations

import contextlib
import errno
import glob
import os
import shutil
import stat
import tempfile
from pathlib import Path

from granmix.errors import OutputError

__all__ = ["atomic_path", "atomic_open", "atomic_write_bytes", "atomic_write_text",
           "check_writable", "check_free_space", "remove_stale_temps", "resolve_target",
           "current_umask", "is_ours_prefix", "save_figure", "file_kind", "not_regular"]


def file_kind(mode: int) -> str:
    """What a file of ``mode`` (``os.stat``'s ``st_mode``) is, in words."""
    return ("a regular file" if stat.S_ISREG(mode) else "a folder" if stat.S_ISDIR(mode)
            else "a FIFO" if stat.S_ISFIFO(mode) else "a character device"
            if stat.S_ISCHR(mode) else "a block device" if stat.S_ISBLK(mode)
            else "a socket" if stat.S_ISSOCK(mode) else "not a regular file")


def not_regular(path) -> str | None:
    """None where the existing ``path`` (symlinks followed) is a regular file, and
    otherwise what it is ("a folder", "a FIFO", "a character device", ...): the
    readers' one check before they open a file (a FIFO blocks the open, a device
    such as /dev/zero reads without end).  ``os.stat``'s OSError passes through
    (FileNotFoundError for a missing path)."""
    if _has_nul(path):  # os.stat's ValueError, as the OSError every reader reports
        raise OSError(errno.EINVAL, "the path holds a NUL byte: no file can have that name",
                      os.fspath(path))
    mode = os.stat(path).st_mode
    return None if stat.S_ISREG(mode) else file_kind(mode)


def _has_nul(path) -> bool:
    name = os.fspath(path)
    return ("\0" if isinstance(name, str) else b"\0") in name


def current_umask() -> int:
    """The process's umask (read without changing it where /proc allows)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)  # pragma: no cover - no /proc
    os.umask(mask)  # pragma: no cover
    return mask  # pragma: no cover


def resolve_target(path, param: str = "out") -> tuple[Path, str]:
    """The file ``path`` names after following symlinks, and what it is.

    Returns ``(target, kind)`` with kind ``"absent"``, ``"file"`` or
    ``"stream"`` (a character device or a FIFO, written to directly); raises
    :class:`OutputError` for a folder, a block device or a socket.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise OutputError(param, f"give a file path, got {type(path).__name__}")
    if not os.fspath(path):
        raise OutputError(param, "give a file path, got ''")
    if _has_nul(path):
        raise OutputError(param, f"{os.fspath(path)!r} holds a NUL byte: no file can have "
                                 "that name")
    target = Path(os.path.realpath(os.fspath(path)))
    try:
        st = os.stat(target)
    except FileNotFoundError:
        return target, "absent"
    except NotADirectoryError:
        raise OutputError(param, f"cannot write {path}: a part of the path is a file, "
                                 "not a folder") from None
    except OSError as exc:
        raise OutputError(param, f"cannot write {path}: {exc.strerror}") from None
    mode = st.st_mode
    if stat.S_ISREG(mode):
        return target, "file"
    if stat.S_ISCHR(mode) or stat.S_ISFIFO(mode):
        return target, "stream"
    raise OutputError(param, f"{path} is {file_kind(mode)}; give the path of a file")


def _fail(param, path, exc: OSError) -> OutputError:
    reason = {errno.EROFS: "the file system is read-only",
              errno.ENOSPC: "no space left on the device",
              errno.EDQUOT: "disk quota exceeded",
              errno.EACCES: "permission denied",
              errno.EPERM: "operation not permitted",
              errno.ENOTDIR: "a part of the path is a file, not a folder",
              errno.ENXIO: "nothing reads from this FIFO"}.get(exc.errno, exc.strerror or str(exc))
    return OutputError(param, f"cannot write {path}: {reason}")


def _stream_write(tmp: str, target: Path):
    # O_NONBLOCK: a FIFO nobody reads fails at once (ENXIO) instead of hanging
    fd = os.open(target, os.O_WRONLY | os.O_NONBLOCK)
    try:
        os.set_blocking(fd, True)
        with open(tmp, "rb") as src, os.fdopen(fd, "wb", closefd=False) as dst:
            shutil.copyfileobj(src, dst)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path, *, param: str = "out", overwrite=None, force: bool = False):
    """Yield a temporary path; on success its contents become ``path``.

    Parameters
    ----------
    path : str or Path
        The file to write (a symlink is followed to its target).
    param : str
        The parameter named in errors (``"out"``, ``"checkpoint"``, ...).
    overwrite : callable(Path) -> bool, optional
        Whether an existing regular file may be replaced (None: always).
    force : bool
        Replace an existing file even where ``overwrite`` says no.

    Raises
    ------
    OutputError
        The target may not or cannot be written; it is then untouched.  An
        exception of the caller's code in the ``with`` block propagates as it
        is, and the target is untouched too.
    """
    target, kind = resolve_target(path, param)
    if kind == "file" and overwrite is not None and not force and not overwrite(target):
        raise OutputError(param, f"{path} exists and was not written by granmix; use --force "
                                 "to replace it, or choose another file")
    folder = Path(tempfile.gettempdir()) if kind == "stream" else target.parent
    try:
        if kind != "stream":
            folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
        os.close(fd)
    except OSError as exc:
        raise _fail(param, path, exc) from None
    try:
        yield tmp
        try:
            if kind == "stream":
                _stream_write(tmp, target)
                os.unlink(tmp)
                return
            mode = (stat.S_IMODE(os.stat(target).st_mode) if kind == "file"
                    else 0o666 & ~current_umask())
            os.chmod(tmp, mode)
            with open(tmp, "rb+") as fh:
                os.fsync(fh.fileno())
            os.replace(tmp, target)
        except OSError as exc:
            raise _fail(param, path, exc) from None
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_open(path, mode: str = "w", *, encoding: str | None = "utf-8", newline=None,
                **options):
    """Yield an open file (``mode`` ``"w"`` or ``"wb"``) whose contents become ``path`` when
    the ``with`` block ends without an exception: a file written piece by piece (a table
    appended to in order), atomically as :func:`atomic_path` (same ``options``)."""
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open writes a new file: mode 'w' or 'wb', not {mode!r}")
    param = options.get("param", "out")
    with atomic_path(path, **options) as tmp:
        try:
            fh = (open(tmp, "wb") if mode == "wb"
                  else open(tmp, "w", encoding=encoding, newline=newline))
        except OSError as exc:
            raise _fail(param, path, exc) from None
        try:
            with fh:
                yield fh
        except OSError as exc:
            raise _fail(param, path, exc) from None


def remove_stale_temps(path) -> int:
    """Delete the temporary files that writes of ``path`` killed before their end left next
    to its target (``.<name>.*.tmp``); the number deleted.  Only for a caller that holds a
    lock on what writes ``path`` (a sweep's store): a running writer's file would go too."""
    target, kind = resolve_target(path)
    if kind == "stream" or not target.parent.is_dir():
        return 0
    n = 0
    for stale in target.parent.glob(f".{glob.escape(target.name)}.*.tmp"):
        with contextlib.suppress(OSError):
            stale.unlink()
            n += 1
    return n


def check_free_space(needs, *, param: str = "out") -> None:
    """Refuse (:class:`OutputError` for ``param``) output that will not fit on its disks.

    needs : ``{path: (what, bytes)}``, the files about to be written, what to call them
    in the message and their estimated sizes; the sizes on one file system are added
    up, and the message names the folder of the first of them.
    """
    by_device = {}
    for path, (what, size) in needs.items():
        target, kind = resolve_target(path, param)
        if kind == "stream":
            continue
        folder = target.parent
        while not folder.exists() and folder != folder.parent:
            folder = folder.parent
        try:
            dev = os.stat(folder).st_dev
        except OSError:  # pragma: no cover - the folder was just found
            continue
        entry = by_device.setdefault(dev, [folder, 0.0, []])
        entry[1] += float(size)
        entry[2].append(what)
    for folder, size, names in by_device.values():
        try:
            free = shutil.disk_usage(folder).free
        except OSError:
            continue
        if size > free:
            listed = ", ".join(names[:-1]) + " and " + names[-1] if len(names) > 1 else names[0]
            verb = "need" if len(names) > 1 else "needs"
            raise OutputError(param, f"{listed} {verb} about {size / 2**30:.3g} GiB of "
                                     f"disk, more than the {free / 2**30:.3g} GiB free in "
                                     f"{folder}; free some space, choose another folder or "
                                     "split the sweep into smaller grids")


def atomic_write_bytes(path, data: bytes, **options) -> None:
    """Write ``data`` to ``path`` atomically (options as :func:`atomic_path`)."""
    with atomic_path(path, **options) as tmp:
        try:
            with open(tmp, "wb") as fh:
                fh.write(data)
        except OSError as exc:
            raise _fail(options.get("param", "out"), path, exc) from None


def atomic_write_text(path, text: str, encoding: str = "utf-8", **options) -> None:
    """Write ``text`` to ``path`` atomically (options as :func:`atomic_path`)."""
    atomic_write_bytes(path, text.encode(encoding), **options)


def check_writable(path, *, param: str = "out", overwrite=None, force: bool = False,
                   regular: bool = False) -> None:
    """Check, before computing, that :func:`atomic_path` will be able to write ``path``.

    Makes the same checks (symlinks, devices, ``overwrite``) and writes and
    deletes a trial file of one 4 KiB block next to the target, so that a
    read-only or full file system is found now rather than after the work.  It
    leaves nothing behind: the folders it made for the trial are taken away
    again (the writer makes them when it writes).  ``regular``: the file is read
    back later (a checkpoint, a store's netCDF), so a device or a FIFO, which
    would be read without end or block, is refused.
    """
    target, kind = resolve_target(path, param)
    if kind == "stream":
        if regular:
            raise OutputError(param, f"{path} is a device or a FIFO; this file is read back "
                                     "(to resume or to check it), give the path of a regular "
                                     "file")
        return
    if kind == "file" and overwrite is not None and not force and not overwrite(target):
        raise OutputError(param, f"{path} exists and was not written by granmix; use --force "
                                 "to replace it, or choose another file")
    tmp = None
    made = []  # the folders the trial makes, deepest first: taken away after it
    folder = target.parent
    while not os.path.lexists(folder) and folder != folder.parent:
        made.append(folder)
        folder = folder.parent
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".probe",
                                   dir=target.parent)
        with os.fdopen(fd, "wb") as fh:
            fh.write(b"\0" * 4096)
            fh.flush()
            os.fsync(fh.fileno())
    except OSError as exc:
        raise _fail(param, path, exc) from None
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        for empty in made:  # a refused run leaves no empty folders behind
            with contextlib.suppress(OSError):
                empty.rmdir()


def is_ours_prefix(*prefixes: bytes):
    """An ``overwrite`` test: the existing file is empty or starts with one of ``prefixes``."""
    def test(target: Path) -> bool:
        try:
            with open(target, "rb") as fh:
                head = fh.read(max(len(p) for p in prefixes))
        except OSError:
            return False
        return head == b"" or any(head.startswith(p) for p in prefixes)
    return test


#: the mark a figure written by granmix carries in its metadata (PNG Software,
#: PDF and SVG Creator): no version and no date, so that a figure is reproducible,
#: and a figure of granmix is told from a user's image of the same name
FIGURE_MARK = "granmix"
#: savefig options per format: no dates or versions, so that a figure is reproducible
_FIGURE_OPTIONS = {"png": {"dpi": 150, "metadata": {"Software": FIGURE_MARK}},
                   "pdf": {"metadata": {"CreationDate": None, "Producer": None,
                                        "Creator": FIGURE_MARK}},
                   "svg": {"metadata": {"Date": None, "Creator": FIGURE_MARK}}}
#: where each format keeps the mark: PNG and SVG near the start, PDF near the end
_FIGURE_MARKS = (b"tEXtSoftware\x00" + FIGURE_MARK.encode(),
                 b"<dc:title>" + FIGURE_MARK.encode() + b"</dc:title>",
                 b"/Creator (" + FIGURE_MARK.encode() + b")")


def is_our_figure(target: Path) -> bool:
    """An ``overwrite`` test for images: the existing file is empty or carries
    :data:`FIGURE_MARK` where :func:`save_figure` puts it (in its first or last
    8 KiB), so that a user's image of the same name is never replaced."""
    try:
        with open(target, "rb") as fh:
            head = fh.read(8192)
            fh.seek(0, os.SEEK_END)
            size = fh.tell()
            fh.seek(max(0, size - 8192))
            tail = fh.read(8192)
    except OSError:
        return False
    return head == b"" or any(mark in head or mark in tail for mark in _FIGURE_MARKS)


def save_figure(fig, path, *, param: str = "out", **options) -> None:
    """Write a matplotlib figure to ``path`` atomically, in the format of its suffix."""
    fmt = Path(path).suffix.lower().lstrip(".")
    with atomic_path(path, param=param, **options) as tmp:
        try:
            fig.savefig(tmp, format=fmt, **_FIGURE_OPTIONS.get(fmt, {}))
        except OSError as exc:
            raise _fail(param, path, exc) from None
