"""Safe unpacking of FMU archives: an FMU from elsewhere is an untrusted zip file.

:func:`safe_extract` unpacks one archive after checking every entry. :class:`UnpackCache` holds
the FMUs unpacked in this process: each distinct FMU (its resolved path and the hash of its
contents) is unpacked once and shared by all its instances, and a run's FMUs together
(:class:`UnpackLease`) may unpack to at most :data:`MAX_UNPACKED_BYTES`.
"""
from __future__ import annotations

import atexit
import logging
import os
import shutil
import stat
import tempfile
import threading
import zipfile
import zlib
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from .errors import RunFailed
from .io import sha256_file

log = logging.getLogger(__name__)

#: Limits of what the FMUs of one run may unpack to in total (bytes) and of the entries of one
#: FMU: generous for real FMUs, fatal for bombs.
MAX_UNPACKED_BYTES = 2 * 1024**3
MAX_ENTRIES = 20000


class UnsafeArchiveError(RunFailed):
    """The FMU archive is malformed, escapes its folder, or is too large."""

    bad_input = True  # the FMU file is at fault: exit 2, nothing written


def _limit_text(max_bytes: int, total_of: int | None) -> str:
    """``"the limit of N bytes"``, or what is left of a run's total limit when ``total_of`` is given."""
    if total_of is None:
        return f"the limit of {max_bytes} bytes"
    return f"the {max_bytes} bytes left of the limit of {total_of} bytes for all the FMUs of a run"


def _open(fmu: Path) -> zipfile.ZipFile:
    try:
        return zipfile.ZipFile(fmu)
    except (zipfile.BadZipFile, OSError) as exc:
        raise UnsafeArchiveError(f"FMU '{fmu}' is not a readable zip archive ({exc})") from None


def declared_size(fmu: Path) -> int:
    """Uncompressed size (bytes) the entries of ``fmu`` declare (read from its central directory only).

    Raises
    ------
    UnsafeArchiveError
        ``fmu`` is not a readable zip archive.
    """
    with _open(Path(fmu)) as zf:
        return sum(i.file_size for i in zf.infolist())


def _unpack(fmu: Path, target: Path, max_bytes: int, max_entries: int, total_of: int | None) -> int:
    """Check and unpack ``fmu`` into ``target`` (see :func:`safe_extract`); the bytes written."""
    with _open(fmu) as zf:
        infos = zf.infolist()
        if len(infos) > max_entries:
            raise UnsafeArchiveError(f"FMU '{fmu}' has {len(infos)} entries, more than the limit of {max_entries}")
        total = sum(i.file_size for i in infos)
        if total > max_bytes:
            raise UnsafeArchiveError(f"FMU '{fmu}' would unpack to {total} bytes, more than "
                                     + _limit_text(max_bytes, total_of))
        root = target.resolve()
        for info in infos:
            name = info.filename
            p = PurePosixPath(name.replace("\\", "/"))
            if p.is_absolute() or ".." in p.parts or (p.parts and ":" in p.parts[0]):
                raise UnsafeArchiveError(f"FMU '{fmu}' has an entry that escapes its folder: {name!r}")
            if stat.S_ISLNK(info.external_attr >> 16):
                raise UnsafeArchiveError(f"FMU '{fmu}' has a symbolic link entry: {name!r}")
            dest = (root / p).resolve()
            if root not in dest.parents and dest != root:
                raise UnsafeArchiveError(f"FMU '{fmu}' has an entry that escapes its folder: {name!r}")
        _check_file_folder_clash(fmu, infos)
        written = 0
        for info in infos:
            dest = root / PurePosixPath(info.filename.replace("\\", "/"))
            if info.is_dir():
                dest.mkdir(parents=True, exist_ok=True)
                continue
            dest.parent.mkdir(parents=True, exist_ok=True)
            try:
                with zf.open(info) as src, open(dest, "wb") as out:
                    while chunk := src.read(1 << 20):
                        written += len(chunk)
                        if written > max_bytes:  # the declared sizes lied
                            raise UnsafeArchiveError(f"FMU '{fmu}' unpacks to more than "
                                                     + _limit_text(max_bytes, total_of))
                        out.write(chunk)
            except (zipfile.BadZipFile, EOFError, zlib.error) as exc:  # a stated size or CRC that lies, a cut stream
                raise UnsafeArchiveError(f"FMU '{fmu}' has a damaged entry {info.filename!r} ({exc})") from None
    return written


def _check_file_folder_clash(fmu: Path, infos: list[zipfile.ZipInfo]) -> None:
    """Refuse an archive in which one name is both a file and a folder (``a`` and ``a/b``)."""
    files = {PurePosixPath(i.filename.replace("\\", "/")) for i in infos if not i.is_dir()}
    for info in infos:
        for parent in PurePosixPath(info.filename.replace("\\", "/")).parents:
            if parent in files:
                raise UnsafeArchiveError(f"FMU '{fmu}' has {str(parent)!r} both as a file and as a folder "
                                         f"(of {info.filename!r})")


def safe_extract(fmu: Path, target: Path, max_bytes: int = MAX_UNPACKED_BYTES, max_entries: int = MAX_ENTRIES) -> Path:
    """Unpack ``fmu`` into ``target`` after checking every entry.

    Rejects absolute paths, ``..`` components, drive letters, symbolic links, more than
    ``max_entries`` entries and more than ``max_bytes`` of declared uncompressed size (checked
    before anything is written, and enforced again while writing).

    Raises
    ------
    UnsafeArchiveError
    """
    fmu, target = Path(fmu), Path(target)
    _unpack(fmu, target, max_bytes, max_entries, None)
    return target


def fmu_key(fmu: Path) -> tuple[str, str]:
    """What makes an FMU distinct: its resolved path and the SHA-256 of its contents.

    The hash, not the modification time, so that an FMU rebuilt in place within the file system's
    time resolution is never served from a stale unpacked copy.
    """
    path = Path(fmu).resolve()
    return str(path), sha256_file(path)


@dataclass
class _Entry:
    folder: Path
    size: int  # bytes written
    holders: int = 0  # live leases using it


class UnpackCache:
    """The FMUs unpacked in this process, each once, below one temporary folder.

    Entries that no live :class:`UnpackLease` holds are kept for later runs (a study runs many
    in one worker) and removed, oldest first, when a new FMU would take the folder past
    :data:`MAX_UNPACKED_BYTES`; so the folder never holds more than that. The folder is removed
    at exit. A forked child starts afresh: its parent owns (and removes) the parent's folder.
    """

    def __init__(self) -> None:
        self._lock = threading.RLock()
        self._pid: int | None = None
        self._root: Path | None = None
        self._entries: OrderedDict[tuple[str, str], _Entry] = OrderedDict()

    def _folder(self) -> Path:
        """The cache's folder in this process (made on first use)."""
        if self._pid != os.getpid():  # first use, or a forked child: the entries are not ours
            self._pid, self._root, self._entries = os.getpid(), None, OrderedDict()
        if self._root is None or not self._root.is_dir():
            remove_orphans(Path(tempfile.gettempdir()))
            self._root = Path(tempfile.mkdtemp(prefix=f"{ROOT_PREFIX}{os.getpid()}-"))
            self._entries.clear()
            atexit.register(_remove_folder, self._root, os.getpid())
        return self._root

    def lease(self, max_bytes: int | None = None) -> UnpackLease:
        """A lease for one run's FMUs, which together may unpack to ``max_bytes`` (default
        :data:`MAX_UNPACKED_BYTES`, read now so that a caller may change it)."""
        return UnpackLease(self, MAX_UNPACKED_BYTES if max_bytes is None else int(max_bytes))

    @property
    def cached_bytes(self) -> int:
        """Bytes held by the unpacked FMUs of this process."""
        with self._lock:
            return sum(e.size for e in self._entries.values()) if self._pid == os.getpid() else 0

    def _evict(self, needed: int, cap: int) -> None:
        """Remove unheld entries, oldest first, until ``needed`` more bytes fit in ``cap``."""
        for key in list(self._entries):
            if self.cached_bytes + needed <= cap:
                return
            entry = self._entries[key]
            if entry.holders == 0:
                del self._entries[key]
                shutil.rmtree(entry.folder, ignore_errors=True)

    def _acquire(self, key: tuple[str, str], fmu: Path, declared: int, budget: int, cap: int) -> _Entry:
        """The entry of ``key`` (held once more), unless cached unpacked now within ``budget`` bytes;
        ``declared`` is :func:`declared_size` of ``fmu``."""
        with self._lock:
            root = self._folder()
            entry = self._entries.get(key)
            if entry is not None and not entry.folder.is_dir():  # removed behind our back
                del self._entries[key]
                entry = None
            if entry is None:
                if declared > budget:  # before anything is written
                    raise UnsafeArchiveError(f"FMU '{fmu}' would unpack to {declared} bytes, more than "
                                             + _limit_text(budget, cap))
                self._evict(declared, cap)
                folder = Path(tempfile.mkdtemp(prefix=key[1][:16] + "-", dir=root))
                try:
                    size = _unpack(fmu, folder, budget, MAX_ENTRIES, cap)
                except BaseException:
                    shutil.rmtree(folder, ignore_errors=True)
                    raise
                entry = self._entries[key] = _Entry(folder, size)
                log.debug("unpacked %s (%d bytes) into %s", fmu, size, folder)
            elif entry.size > budget:
                raise UnsafeArchiveError(f"FMU '{fmu}' unpacks to {entry.size} bytes, more than "
                                         + _limit_text(budget, cap))
            self._entries.move_to_end(key)
            entry.holders += 1
            return entry

    def _release(self, keys) -> None:
        with self._lock:
            for key in keys:
                entry = self._entries.get(key)
                if entry is not None and entry.holders > 0:
                    entry.holders -= 1


#: Prefix of a process's unpack folder in the temporary folder; the owner's pid follows.
ROOT_PREFIX = "trainbridge-fmus-"


def remove_orphans(tmp: Path) -> list[Path]:
    """Remove the unpack folders of processes that no longer exist (killed before their exit
    handler ran); return them. Folders of live processes, and of other users, are left alone."""
    removed = []
    for folder in tmp.glob(f"{ROOT_PREFIX}*-*"):
        pid = folder.name[len(ROOT_PREFIX):].split("-", 1)[0]
        if not pid.isdigit() or int(pid) == os.getpid() or not folder.is_dir():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:  # no such process: its folder is an orphan
            shutil.rmtree(folder, ignore_errors=True)
            removed.append(folder)
        except PermissionError:  # alive, another user's
            continue
    return removed


def _remove_folder(root: Path, pid: int) -> None:
    if os.getpid() == pid:  # never a forked child removing its parent's folder
        shutil.rmtree(root, ignore_errors=True)


class UnpackLease:
    """The unpacked FMUs of one run: each distinct FMU once, all of them within ``max_bytes``.

    Use as a context manager, or call :meth:`close`; the folders stay valid until then.
    """

    def __init__(self, cache: UnpackCache, max_bytes: int):
        self._cache, self.max_bytes = cache, max_bytes
        self._held: dict[tuple[str, str], _Entry] = {}
        self.used_bytes = 0

    def unpack(self, fmu: Path) -> Path:
        """The folder ``fmu`` is unpacked in (unpacked now unless this process has it already).

        Raises
        ------
        UnsafeArchiveError
            The archive is unsafe, or this run's FMUs would unpack to more than ``max_bytes``.
        """
        fmu = Path(fmu)
        declared = declared_size(fmu)  # a bomb is refused from its central directory, before hashing it
        if declared > self.max_bytes:
            raise UnsafeArchiveError(f"FMU '{fmu}' would unpack to {declared} bytes, more than the limit of "
                                     f"{self.max_bytes} bytes for all the FMUs of a run")
        key = fmu_key(fmu)
        entry = self._held.get(key)
        if entry is None:
            entry = self._cache._acquire(key, fmu, declared, self.max_bytes - self.used_bytes, self.max_bytes)
            self._held[key] = entry
            self.used_bytes += entry.size
        return entry.folder

    def close(self) -> None:
        """Let the cache reuse or remove this run's folders."""
        self._cache._release(list(self._held))
        self._held.clear()
        self.used_bytes = 0

    def __enter__(self) -> UnpackLease:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


#: The FMUs unpacked in this process.
UNPACKED = UnpackCache()
