"""Output folders: checked before any work, written by one process at a time, replaced as a whole.

A run's folder (``trainbridge run --out DIR``) is built in a staging folder beside it and swapped
in at the end, so ``DIR`` holds the files of one run: never a new ``history.csv`` beside an old
``summary.json``, never the stale plot of an earlier run. A lock file beside the folder
(``.DIR.lock``, ``flock``, removed when released) keeps two runs from writing into one folder at
once; a study's folder takes the same lock and is resumed in place (its per-run files are each
written atomically).
"""
from __future__ import annotations

import ctypes
import errno
import fcntl
import glob
import os
import shutil
import tempfile
from pathlib import Path

from .errors import ScenarioError
from .io import umask

#: A file in every folder trainbridge writes: such a folder may be replaced or resumed.
MARKER = ".trainbridge"
#: Files that mark a folder written by an earlier version (no marker yet).
_OURS = ("summary.json", "impact_factors.csv", "runs", "report.md")


#: Longest folder path accepted (bytes; leaves room under the system's PATH_MAX for the run's files).
_PATH_MAX = 3800


def check_out(path: Path | str, option: str = "--out") -> Path:
    """``path`` as an output folder, or a ScenarioError before any computation.

    Accepted: a folder that does not exist (its parent is created), an empty folder, or a folder
    trainbridge wrote before. Refused: an empty path, an existing file, and a folder with other
    content (nothing of the user's is ever replaced).
    """
    text = str(path)
    if not text.strip():
        raise ScenarioError(option, text, "the path of an output folder")
    p = Path(path)
    if len(p.name.encode()) > 200:
        raise ScenarioError(option, text, "a folder name of at most 200 bytes")
    try:
        real, here = p.resolve(), Path.cwd().resolve()
    except (OSError, RuntimeError) as exc:  # a symlink loop, a path too long for the system
        raise ScenarioError(option, text, f"a usable folder path ({exc})") from None
    if real == here or real in here.parents:  # the folder is replaced as a whole at the end
        raise ScenarioError(option, text, "a folder other than the current folder or one that contains it")
    if len(str(real).encode()) > _PATH_MAX:
        raise ScenarioError(option, text, f"a folder path of at most {_PATH_MAX} bytes")
    try:
        is_file, entries = p.exists() and not p.is_dir(), None
        if p.is_dir():
            entries = [e.name for e in p.iterdir() if not e.name.startswith(".part")]
    except OSError as exc:  # a part of the path too long, a folder that cannot be listed
        raise ScenarioError(option, text, f"a usable folder path ({exc.strerror})") from None
    if is_file:
        raise ScenarioError(option, text, "a folder path (this is an existing file)")
    check_writable(p.parent if entries is None else p, option, text)
    if entries is not None:
        if entries and MARKER not in entries and not any(name in entries for name in _OURS):
            raise ScenarioError(option, text, "a new or empty folder, or one trainbridge wrote (this one holds "
                                              "other files, which would be mixed with the results)")
    return p


def check_writable(folder: Path, option: str = "--out", text: str | None = None) -> None:
    """Refuse (ScenarioError naming ``option``) an output whose folder, or its nearest existing
    ancestor, cannot be written: a probe file is created and removed there (permission bits do not
    tell: an immutable folder refuses root too)."""
    here = Path(folder)
    while not here.exists() and here != here.parent:
        here = here.parent
    try:
        fd, probe = tempfile.mkstemp(prefix=".trainbridge-probe-", dir=here)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ScenarioError(option, str(folder) if text is None else text,
                            f"a folder that can be written ({here}: {exc.strerror})") from None


class FolderLock:
    """An exclusive, non-blocking ``flock`` on ``.<name>.lock`` beside a folder."""

    def __init__(self, folder: Path, option: str = "--out"):
        self.folder, self.option = Path(folder), option
        # one lock per real folder: OUT, OUT/runs/.. and a symbolic link to OUT take the same one
        real = self.folder.resolve()
        self.path = real.parent / f".{real.name}.lock"
        self.fd: int | None = None

    def __enter__(self) -> FolderLock:
        self.folder.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(_LOCK_ATTEMPTS):
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                os.close(fd)
                if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                    raise ScenarioError(self.option, str(self.folder),
                                        "a folder no other trainbridge run is writing now (it is locked)") from None
                raise
            if _same_file(fd, self.path):
                self.fd = fd
                return self
            os.close(fd)  # its holder removed that file on release: lock the current one
        raise ScenarioError(self.option, str(self.folder), "a folder whose lock can be taken (it keeps changing)")

    def __exit__(self, *exc) -> None:
        if self.fd is not None:
            # removed while still held, so that no lock file is left beside the folder; a process that
            # opened it meanwhile finds it removed once it holds it (_same_file) and takes a new one
            try:
                os.unlink(self.path)
            except OSError:
                pass
            os.close(self.fd)
            self.fd = None


#: Tries to lock a lock file that its previous holder removes meanwhile.
_LOCK_ATTEMPTS = 20


def _same_file(fd: int, path: Path) -> bool:
    """Whether the open file ``fd`` is still the file at ``path``."""
    try:
        a, b = os.fstat(fd), os.stat(path)
    except OSError:
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


class StagedFolder:
    """A run's output folder written in a staging folder and swapped in by :meth:`commit`.

    Use as a context manager around the whole run (it takes the folder's lock)::

        with StagedFolder(out) as stage:
            write files into stage.path ...
            stage.commit()

    Without a commit (an exception) the staging folder is removed and ``out`` is left as it was.
    """

    def __init__(self, folder: Path):
        self.folder = check_out(folder)
        self.lock = FolderLock(self.folder)
        self.path: Path | None = None
        self.committed = False

    def __enter__(self) -> StagedFolder:
        self.lock.__enter__()
        try:
            # staging folders of runs that were killed: under the lock, no live run owns them
            for stale in self.folder.parent.glob(f".part.{glob.escape(self.folder.name)}.*"):
                shutil.rmtree(stale, ignore_errors=True)
            self.path = Path(tempfile.mkdtemp(prefix=f".part.{self.folder.name}.", dir=self.folder.parent))
            os.chmod(self.path, 0o777 & ~umask())
        except BaseException:
            self.lock.__exit__()
            raise
        return self

    def commit(self) -> None:
        """Replace the folder by the staged one in one atomic exchange; the old content is then deleted.

        Where the kernel cannot exchange two names (``renameat2``), two renames are used: a
        kill between them leaves the folder absent, never mixed.
        """
        assert self.path is not None
        (self.path / MARKER).write_text("written by trainbridge: may be replaced by the next run\n")
        if self.folder.exists() and _exchange(self.path, self.folder):
            self.committed = True
            shutil.rmtree(self.path, ignore_errors=True)  # now the previous run's files
            return
        old = None
        if self.folder.exists():
            old = Path(tempfile.mkdtemp(prefix=f".part.{self.folder.name}.old.", dir=self.folder.parent))
            os.rmdir(old)
            os.rename(self.folder, old)
        os.rename(self.path, self.folder)
        self.committed = True
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)

    def __exit__(self, *exc) -> None:
        try:
            if not self.committed and self.path is not None:
                shutil.rmtree(self.path, ignore_errors=True)
        finally:
            self.lock.__exit__()


def mark(folder: Path) -> None:
    """Leave the marker in a folder trainbridge writes in place (a study)."""
    marker = Path(folder) / MARKER
    if not marker.exists():
        marker.write_text("written by trainbridge: may be resumed or replaced\n")




_AT_FDCWD, _RENAME_EXCHANGE = -100, 2


def _exchange(a: Path, b: Path) -> bool:
    """Swap two existing paths atomically (Linux ``renameat2`` with ``RENAME_EXCHANGE``); False if unsupported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))
