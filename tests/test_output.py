"""Tests of symmo.io.output: a file is written completely or not at all."""

import os

import pytest

from symmo.errors import OutputPathError
from symmo.io.output import atomic_output, write_bytes_atomic, write_text_atomic


def test_atomic_output_renames_complete_file(tmp_path):
    target = tmp_path / "out.txt"
    with atomic_output(target) as tmp:
        assert tmp.parent == tmp_path
        assert tmp != target
        tmp.write_text("12345")
        assert not target.exists()  # nothing visible before the body finishes
    assert target.read_text() == "12345"
    assert sorted(os.listdir(tmp_path)) == ["out.txt"]


def test_atomic_output_keeps_suffix_for_extension_sniffing_writers(tmp_path):
    with atomic_output(tmp_path / "figure.png") as tmp:
        assert tmp.suffix == ".png"
        tmp.write_bytes(b"x")


def test_failure_deletes_temp_and_leaves_no_file(tmp_path):
    target = tmp_path / "out.txt"
    with pytest.raises(RuntimeError, match="boom"):
        with atomic_output(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("boom")
    assert os.listdir(tmp_path) == []


def test_failure_keeps_previous_file_intact(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old complete content")
    with pytest.raises(KeyboardInterrupt):
        with atomic_output(target) as tmp:
            tmp.write_text("new")
            raise KeyboardInterrupt
    assert target.read_text() == "old complete content"
    assert os.listdir(tmp_path) == ["out.txt"]


def test_missing_folder_says_which_and_how_to_fix(tmp_path):
    missing = tmp_path / "no" / "such"
    with pytest.raises(OutputPathError) as info:
        with atomic_output(missing / "out.txt"):
            pytest.fail("the body must not run")
    message = str(info.value)
    assert str(missing) in message
    assert "does not exist" in message and "mkdir -p" in message
    assert not missing.exists()


def test_directory_as_output_path_is_refused(tmp_path):
    with pytest.raises(OutputPathError, match="is a folder"):
        write_text_atomic(tmp_path, "x")


def test_written_file_has_umask_permissions_not_private_tempfile_ones(tmp_path):
    mask = os.umask(0o022)
    try:
        path = write_text_atomic(tmp_path / "page.html", "<html></html>")
    finally:
        os.umask(mask)
    # mkstemp would give 0o600; the module computes the mode from the umask at import.
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask


def test_write_text_and_bytes_round_trip(tmp_path):
    text_path = write_text_atomic(tmp_path / "a.txt", "héllo\n")
    assert text_path == tmp_path / "a.txt"
    assert (tmp_path / "a.txt").read_text(encoding="utf-8") == "héllo\n"
    write_bytes_atomic(tmp_path / "b.bin", bytes(range(256)))
    assert (tmp_path / "b.bin").read_bytes() == bytes(range(256))
