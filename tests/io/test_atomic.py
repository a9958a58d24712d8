"""Whole-or-nothing writes: the file appears complete under its name, with a plain file's permissions, and a
failed write leaves neither a partial file nor a temporary one."""

from __future__ import annotations

import os
import stat

import pytest

from jaxss.io import atomic


def test_a_written_file_is_whole_and_has_a_plain_files_mode_and_keeps_its_own(tmp_path):
    umask = os.umask(0o022)
    try:
        p = atomic.write_text(tmp_path / "sub" / "a.txt", "hello")
        assert p.read_text() == "hello"
        assert stat.S_IMODE(p.stat().st_mode) == 0o644  # not the temporary file's private 0600
        p.chmod(0o600)  # an existing file keeps its own mode when it is rewritten
        atomic.write_text(p, "again")
        assert p.read_text() == "again" and stat.S_IMODE(p.stat().st_mode) == 0o600
    finally:
        os.umask(umask)
    assert [q.name for q in p.parent.iterdir()] == ["a.txt"]


def test_a_failed_write_leaves_the_old_file_and_no_temporary_one(tmp_path, monkeypatch):
    p = atomic.write_text(tmp_path / "a.json", "{}")

    def boom(*_):
        raise OSError("disk full")

    monkeypatch.setattr(atomic.os, "replace", boom)  # the rename fails
    with pytest.raises(OSError, match="disk full"):
        atomic.write_text(p, '{"half": ')
    assert p.read_text() == "{}" and [q.name for q in tmp_path.iterdir()] == ["a.json"]
