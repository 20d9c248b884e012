"""Atomic output writing shared by every module that writes files."""

import pytest

from fatigue_posture.results import atomic_write, atomic_write_text, check_output_file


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

    with pytest.raises(OSError, match="disk full"):
        atomic_write(tmp_path / "b.png", broken)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("make, fragment", [(lambda p: p, "is a directory"), (lambda p: p / "no" / "x.json", "does not exist")])
def test_unwritable_targets_are_named(tmp_path, make, fragment):
    with pytest.raises(ValueError, match=fragment):
        check_output_file(make(tmp_path), "--json")
    with pytest.raises(ValueError, match=fragment):
        atomic_write_text(make(tmp_path), "x")
