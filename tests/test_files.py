"""File checksums (sandreg._files)."""

from __future__ import annotations

import hashlib

from sandreg import _files
from sandreg._files import sha256_file


def test_sha256_of_a_path_and_of_its_first_bytes(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(_files, "CHUNK", 7)  # many chunks, and a limit inside one
    data = bytes(range(256)) * 5
    path = tmp_path / "f.bin"
    path.write_bytes(data)
    assert sha256_file(path) == hashlib.sha256(data).hexdigest()
    assert sha256_file(str(path)) == hashlib.sha256(data).hexdigest()
    for limit in (0, 1, 7, 100, len(data), len(data) + 10):
        assert sha256_file(path, limit) == hashlib.sha256(data[:limit]).hexdigest()


def test_sha256_of_an_open_file_reads_it_from_its_start_and_leaves_it_open(tmp_path) -> None:
    data = b"sandreg" * 1000
    path = tmp_path / "f.bin"
    path.write_bytes(data)
    with open(path, "rb") as fh:
        fh.seek(100)
        assert sha256_file(fh, 50) == hashlib.sha256(data[:50]).hexdigest()
        assert not fh.closed and fh.tell() == 50
        assert sha256_file(fh) == hashlib.sha256(data).hexdigest()
