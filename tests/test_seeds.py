"""kinik.seeds: a seed table saved and loaded bit for bit, and the disk cache of the default tables
(keyed by the model, limits and frame; rebuilt when unreadable; skipped when it cannot be written)."""

import os

import numpy as np
import pytest

import kinik
from kinik.seeds import SeedTable, cache_dir, default_table


@pytest.fixture(scope="module")
def robot():
    return kinik.load("kinova_j2n6s300")


def same_table(a: SeedTable, b: SeedTable) -> bool:
    return (all(np.array_equal(x, y) for x, y in zip(a.arrays(), b.arrays()))
            and np.array_equal(a.log_manipulability, b.log_manipulability)
            and np.array_equal(a.limit_margin, b.limit_margin) and (a.w, a.m, a.l) == (b.w, b.m, b.l))


def test_a_saved_table_loads_the_same_bit_for_bit(robot, tmp_path):
    table = SeedTable(robot, n=3000, clusters=16, orientation_weight=0.1)
    table.save(tmp_path / "t.npz")
    loaded = SeedTable.load(tmp_path / "t.npz")
    assert same_table(loaded, table) and loaded.w == 0.1
    for i in range(10):
        T = robot.fk(robot.random_configuration(i))
        np.testing.assert_array_equal(loaded.nearest(T), table.nearest(T))
        assert all(np.array_equal(a, b) for a, b in zip(loaded.candidates(T, 4), table.candidates(T, 4)))


def test_load_says_what_is_wrong_with_a_file(tmp_path):
    with pytest.raises(FileNotFoundError):
        SeedTable.load(tmp_path / "none.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a table")
    with pytest.raises(ValueError, match="not a kinik seed table"):
        SeedTable.load(tmp_path / "junk.npz")
    np.savez(tmp_path / "other.npz", q=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="not a kinik seed table"):
        SeedTable.load(tmp_path / "other.npz")


def test_cache_dir_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("KINIK_CACHE_DIR", str(tmp_path / "c"))
    assert cache_dir() == tmp_path / "c"
    monkeypatch.setenv("KINIK_CACHE_DIR", "")
    assert cache_dir() is None
    monkeypatch.delenv("KINIK_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
    assert cache_dir() == tmp_path / "x" / "kinik"


def test_the_default_table_is_stored_once_then_read_from_disk(robot, monkeypatch, tmp_path):
    monkeypatch.setenv("KINIK_CACHE_DIR", str(tmp_path))
    robot = kinik.load("kinova_j2n6s300")  # (one of this test's own: it keeps its table)
    built = robot.seed_table()
    files = list((tmp_path / "seed-tables").glob("*.npz"))
    assert len(files) == 1 and not list((tmp_path / "seed-tables").glob("*.part*"))
    assert same_table(built, SeedTable(robot))  # what the cache holds is the table SeedTable builds
    # a new process (here: a new Robot of the same model) reads the file: swap in another table to see it
    SeedTable(robot, n=1000, clusters=4).save(files[0])
    again = kinik.load("kinova_j2n6s300")
    assert len(again.seed_table().q) == 1000
    assert len(robot.seed_table().q) == 100_000  # (a Robot keeps the table it has)


def test_other_limits_or_another_frame_get_their_own_table(robot, monkeypatch, tmp_path):
    monkeypatch.setenv("KINIK_CACHE_DIR", str(tmp_path))
    default_table(robot)
    narrow = robot.with_limits(upper=np.minimum(robot.upper, robot.lower + 1.0))
    t = default_table(narrow)
    assert (t.q <= narrow.upper + 1e-12).all()
    default_table(robot, "link_4")
    assert len(list((tmp_path / "seed-tables").glob("*.npz"))) == 3


def test_an_unreadable_cache_file_is_rebuilt_and_replaced(robot, monkeypatch, tmp_path):
    monkeypatch.setenv("KINIK_CACHE_DIR", str(tmp_path))
    default_table(robot)
    (path,) = (tmp_path / "seed-tables").glob("*.npz")
    path.write_bytes(b"\0" * 100)
    assert same_table(default_table(robot), SeedTable(robot))
    assert same_table(SeedTable.load(path), SeedTable(robot))


def test_no_disk_cache_when_it_is_off_or_cannot_be_written(robot, monkeypatch, tmp_path):
    monkeypatch.setenv("KINIK_CACHE_DIR", "")
    assert len(default_table(robot).q) == 100_000
    (tmp_path / "a file").write_text("")
    monkeypatch.setenv("KINIK_CACHE_DIR", str(tmp_path / "a file"))  # (mkdir fails under a file)
    assert same_table(default_table(robot), SeedTable(robot))


def test_the_cache_keeps_the_most_recently_used_tables(robot, monkeypatch, tmp_path):
    from kinik.seeds import CACHED_TABLES

    monkeypatch.setenv("KINIK_CACHE_DIR", str(tmp_path))
    folder = tmp_path / "seed-tables"
    folder.mkdir()
    small = SeedTable(robot, n=10, clusters=2)
    for i in range(CACHED_TABLES + 3):  # older tables (of earlier kinik versions, say), oldest first
        small.save(folder / f"old{i:02d}.npz")
        os.utime(folder / f"old{i:02d}.npz", (1000 + i, 1000 + i))
    (folder / "other.999.part.npz").write_bytes(b"")  # another process's table, half written
    os.utime(folder / "other.999.part.npz", (10, 10))
    default_table(robot)  # builds and stores one more: the oldest four go, the file being written stays
    names = sorted(p.name for p in folder.glob("*.npz") if ".part" not in p.name)
    assert len(names) == CACHED_TABLES and "old00.npz" not in names and "old03.npz" not in names
    assert (folder / "other.999.part.npz").exists()
    assert "old04.npz" in names and len(default_table(robot).q) == 100_000
