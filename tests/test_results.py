"""Atomic output writing shared by every module that writes files (fatigue_posture.io)."""

import math
import os
import stat

import pytest

from fatigue_posture.errors import InputError, OutputError
from fatigue_posture.io import atomic_write, atomic_write_text, check_output_file, decode_json, encode_json, write_json


def test_atomic_write_replaces_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "a.txt"
    atomic_write_text(target, "one")
    atomic_write_text(target, "two")
    assert target.read_text() == "two"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_a_failed_write_leaves_nothing(tmp_path):
    def broken(tmp):
        tmp.write_text("half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full") as exc:
        atomic_write(tmp_path / "b.png", broken)
    assert isinstance(exc.value, OutputError) and "b.png" in str(exc.value)  # the message names the file
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("make, fragment", [(lambda p: p, "is a directory"), (lambda p: p / "no" / "x.json", "does not exist")])
def test_unwritable_targets_are_named(tmp_path, make, fragment):
    with pytest.raises(ValueError, match=fragment):
        check_output_file(make(tmp_path), "--json")
    with pytest.raises(ValueError, match=fragment):
        atomic_write_text(make(tmp_path), "x")


def test_check_output_file_names_the_option_and_image_types(tmp_path):
    with pytest.raises(InputError, match="--plot .*unknown image type"):
        check_output_file(tmp_path / "x.unknown", "--plot", image=True)
    assert check_output_file(tmp_path / "x.svg", "--plot", image=True) == tmp_path / "x.svg"
    assert check_output_file(tmp_path / "x.unknown", "--json") == tmp_path / "x.unknown"  # not an image: any suffix
    assert list(tmp_path.iterdir()) == []  # checking creates nothing


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002, 0o027])
def test_written_files_get_ordinary_permissions(tmp_path, umask):
    """0666 & ~umask, as a plain open() gives (not the 0600 of a temporary file), also when replacing a file."""
    old = os.umask(umask)
    try:
        plain = tmp_path / "plain.txt"
        with open(plain, "w", encoding="utf-8") as fh:
            fh.write("x")
        written = atomic_write_text(tmp_path / "a.txt", "one")
        as_json = write_json(tmp_path / "r.json", {"T": math.inf})
        replaced = tmp_path / "old.txt"
        replaced.write_text("old")
        os.chmod(replaced, 0o600)
        atomic_write_text(replaced, "new")
    finally:
        os.umask(old)
    expected = 0o666 & ~umask
    assert stat.S_IMODE(plain.stat().st_mode) == expected  # the reference: what open() does
    for path in (written, as_json, replaced):
        assert stat.S_IMODE(path.stat().st_mode) == expected, (path.name, oct(path.stat().st_mode))
    assert replaced.read_text() == "new"


def test_json_encodes_infinity_both_ways(tmp_path):
    data = {"a": math.inf, "b": [-math.inf, 1.5, (2, "x")], "c": {"d": 0.0}}
    enc = encode_json(data)
    assert enc == {"a": "inf", "b": ["-inf", 1.5, [2, "x"]], "c": {"d": 0.0}}
    assert decode_json(enc) == {"a": math.inf, "b": [-math.inf, 1.5, [2, "x"]], "c": {"d": 0.0}}
    path = write_json(tmp_path / "j.json", data)
    assert '"inf"' in path.read_text() and "Infinity" not in path.read_text()
