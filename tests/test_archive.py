"""Untrusted FMU archives: entries escaping the folder and oversized archives are rejected; the
process's cache unpacks each distinct FMU once and keeps a run's FMUs within one limit in total."""
from __future__ import annotations

import zipfile

import pytest

from trainbridge.orchestrator import archive
from trainbridge.orchestrator.archive import UnpackCache, UnsafeArchiveError, safe_extract


def make_zip(path, entries):
    with zipfile.ZipFile(path, "w") as z:
        for name, data in entries:
            z.writestr(name, data)
    return path


def test_normal_archive_unpacks(tmp_path):
    f = make_zip(tmp_path / "ok.fmu", [("modelDescription.xml", "<x/>"), ("resources/a.txt", "a")])
    out = safe_extract(f, tmp_path / "ok")
    assert (out / "resources" / "a.txt").read_text() == "a"


@pytest.mark.parametrize("name", ["../evil.txt", "resources/../../evil.txt", "/etc/evil", "C:/evil.txt"])
def test_escaping_entries_are_rejected(tmp_path, name):
    f = make_zip(tmp_path / "bad.fmu", [("modelDescription.xml", "<x/>"), (name, "x")])
    with pytest.raises(UnsafeArchiveError, match="escapes its folder"):
        safe_extract(f, tmp_path / "out")
    assert not (tmp_path / "evil.txt").exists()


def test_oversized_archive_is_rejected_before_writing(tmp_path):
    f = make_zip(tmp_path / "big.fmu", [("big.bin", b"\0" * 200_000)])
    with pytest.raises(UnsafeArchiveError, match="more than the limit"):
        safe_extract(f, tmp_path / "out", max_bytes=100_000)
    assert not (tmp_path / "out" / "big.bin").exists()


def test_not_a_zip(tmp_path):
    f = tmp_path / "junk.fmu"
    f.write_bytes(b"not a zip")
    with pytest.raises(UnsafeArchiveError, match="not a readable zip"):
        safe_extract(f, tmp_path / "out")


def blob_fmu(path, size, fill=b"a"):
    """An archive holding ``size`` bytes of ``fill`` (compressed to almost nothing)."""
    return make_zip(path, [("modelDescription.xml", "<x/>"), ("resources/blob.bin", fill * size)])


def test_the_limit_holds_for_all_fmus_of_a_run_and_unused_ones_make_room(tmp_path, monkeypatch):
    a, b = blob_fmu(tmp_path / "a.fmu", 60_000), blob_fmu(tmp_path / "b.fmu", 60_000, b"b")
    monkeypatch.setattr(archive, "MAX_UNPACKED_BYTES", 100_000)
    cache = UnpackCache()
    with cache.lease() as run:
        first = run.unpack(a)
        assert run.unpack(a) == first  # a second instance: the same folder, no second copy
        with pytest.raises(UnsafeArchiveError, match="bytes left of the limit of 100000 bytes for all the FMUs"):
            run.unpack(b)  # each fits alone, not both
        assert len(list(first.parent.iterdir())) == 1  # nothing of b was written
    with cache.lease() as run:  # a later run: a is no longer held, so it makes room for b
        assert (run.unpack(b) / "resources" / "blob.bin").stat().st_size == 60_000
        assert not first.exists() and cache.cached_bytes <= 100_000


def test_each_distinct_fmu_is_unpacked_once_per_process(tmp_path, monkeypatch):
    calls = []
    real = archive._unpack
    monkeypatch.setattr(archive, "_unpack", lambda fmu, *a: calls.append(fmu) or real(fmu, *a))
    f = blob_fmu(tmp_path / "v.fmu", 1000)
    cache = UnpackCache()
    with cache.lease() as run:
        folder = run.unpack(f)
    with cache.lease() as run:  # a later run of the same process
        assert run.unpack(f) == folder
    assert len(calls) == 1
    blob_fmu(f, 1000, b"c")  # rebuilt in place: new contents, a new folder
    with cache.lease() as run:
        assert run.unpack(f) != folder
        assert (run.unpack(f) / "resources" / "blob.bin").read_bytes()[:1] == b"c"
    assert len(calls) == 2


def test_unpack_folders_of_dead_processes_are_removed_and_live_ones_kept(tmp_path):
    import os
    import subprocess
    import sys

    from trainbridge.orchestrator.archive import ROOT_PREFIX, remove_orphans

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True)
    orphan = tmp_path / f"{ROOT_PREFIX}{dead.stdout.strip()}-abc"
    live = tmp_path / f"{ROOT_PREFIX}{os.getppid()}-def"  # our parent lives
    other = tmp_path / f"{ROOT_PREFIX}old-style"
    for folder in (orphan, live, other):
        (folder / "x").mkdir(parents=True)
    assert remove_orphans(tmp_path) == [orphan]
    assert not orphan.exists() and live.is_dir() and other.is_dir()


def test_an_entry_whose_content_does_not_match_its_header_is_rejected(tmp_path):
    """A stated size or CRC that lies (a hand-made or damaged archive) is the archive's fault, by name."""
    payload = b"0123456789" * 100
    f = make_zip(tmp_path / "damaged.fmu", [("modelDescription.xml", "<x/>"), ("resources/data.bin", payload)])
    raw = bytearray(f.read_bytes())
    at = raw.index(payload)
    raw[at + 500] ^= 0xFF  # stored, not deflated: the content changes and its CRC-32 no longer matches
    f.write_bytes(bytes(raw))
    with pytest.raises(UnsafeArchiveError, match=r"damaged entry 'resources/data.bin'"):
        safe_extract(f, tmp_path / "out")


def test_a_name_that_is_both_a_file_and_a_folder_is_rejected(tmp_path):
    f = make_zip(tmp_path / "clash.fmu", [("modelDescription.xml", "<x/>"), ("resources/a", "file"),
                                          ("resources/a/b.txt", "in a folder of the same name")])
    with pytest.raises(UnsafeArchiveError, match="'resources/a' both as a file and as a folder"):
        safe_extract(f, tmp_path / "out")
    assert not (tmp_path / "out" / "resources").exists()  # refused before anything is written
