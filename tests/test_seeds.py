"""kinik.seeds: a seed table saved and loaded bit for bit, and the disk cache of the default tables
(keyed by the model, limits and frame; rebuilt when unreadable; skipped when it cannot be written)."""

import os
import re
import warnings

import numpy as np
import pinocchio as pin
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
    with pytest.warns(RuntimeWarning, match="not usable .*rebuilt and replaced it"):
        assert same_table(default_table(robot), SeedTable(robot))
    assert same_table(SeedTable.load(path), SeedTable(robot))


def test_no_disk_cache_when_it_is_off_or_cannot_be_written(robot, monkeypatch, tmp_path):
    monkeypatch.setenv("KINIK_CACHE_DIR", "")
    assert len(default_table(robot).q) == 100_000
    (tmp_path / "a file").write_text("")
    monkeypatch.setenv("KINIK_CACHE_DIR", str(tmp_path / "a file"))  # (mkdir fails under a file)
    with pytest.warns(RuntimeWarning, match="cannot write the seed-table cache file .*working without the disk cache"):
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


# ----------------------------------------------------------------------------- faults in the disk cache
# A cache file is never trusted: each fault below is refused when read (SeedTable.load says why), and the
# default table is rebuilt with a one-line RuntimeWarning naming the file. The answers are checked against
# Pinocchio's FK and the joint limits, and the table used against the one SeedTable builds.

def cache_file(robot) -> "os.PathLike":
    from kinik.seeds import _table_key

    return cache_dir() / "seed-tables" / f"{_table_key(robot, robot.frame_id())}.npz"


def write_table(path, robot, change=None, digest=True) -> None:
    """A small table of robot written to path, its arrays first changed by change(arrays); with digest=False
    the digest is of the arrays before the change (a file damaged after it was written)."""
    from kinik.seeds import FILE_FORMAT, _digest

    arrays = {k: v.copy() for k, v in SeedTable(robot, n=2000, clusters=8)._stored().items()}
    before = _digest(arrays)
    fmt = FILE_FORMAT
    if change is not None:
        fmt = change(arrays) or fmt
    with open(path, "wb") as fh:
        np.savez(fh, format=np.array(fmt, np.int64), digest=_digest(arrays) if digest else before, **arrays)


def set_entry(name, index, value):
    def change(arrays):
        arrays[name][index] = value
    return change


def huge_header(path, robot):
    """A well-formed .npz whose q header claims 10^12 rows (8 TB): refused before anything is allocated."""
    import io
    import zipfile

    write_table(path, robot)
    with zipfile.ZipFile(path) as z:
        members = {n: z.read(n) for n in z.namelist()}
    head = io.BytesIO()
    np.lib.format.write_array_header_1_0(head, {"descr": "<f8", "fortran_order": False, "shape": (10**12, 6)})
    members["q.npy"] = head.getvalue() + b"\0" * 64
    with zipfile.ZipFile(path, "w") as z:
        for n, data in members.items():
            z.writestr(n, data)


FAULTS = {  # name: (make the fault at path, what the refusal says)
    "q NaN": (lambda p, r: write_table(p, r, set_entry("q", (5, 2), np.nan)), "'q' has NaN or inf"),
    "q +inf": (lambda p, r: write_table(p, r, set_entry("q", (7, 0), np.inf)), "'q' has NaN or inf"),
    "q 100 rad": (lambda p, r: write_table(p, r, set_entry("q", (3, 1), 100.0)),
                  r"sample 3 has q\[1\] = 100.0, outside the limits"),
    "cluster bound past the rows": (lambda p, r: write_table(p, r, set_entry("bounds", (-1, 1), 10**6)),
                                    "cluster bounds"),
    "negative cluster bound": (lambda p, r: write_table(p, r, set_entry("bounds", (0, 0), -5)), "cluster bounds"),
    "row order out of range": (lambda p, r: write_table(p, r, set_entry("order", 0, 2000)),
                               "not a permutation"),
    "row order repeated": (lambda p, r: write_table(p, r, lambda a: a["order"].__setitem__(0, a["order"][1])),
                           "not a permutation"),
    "an entry in column 13": (lambda p, r: write_table(p, r, set_entry("X", (4, 13), 0.5)), "columns 13 and 14"),
    "changed after written": (lambda p, r: write_table(p, r, set_entry("q", (0, 0), 0.5), digest=False),
                              "digest does not match"),
    "another file format": (lambda p, r: write_table(p, r, lambda a: 1), "file format 1"),
    "another robot's samples": (lambda p, r: write_table(p, r, set_entry("X", (slice(None), 3), 0.0)),
                                "not the FK of its q"),
    "truncated to 0 bytes": (lambda p, r: p.write_bytes(b""), "empty"),
    "truncated halfway": (lambda p, r: (write_table(p, r), p.write_bytes(p.read_bytes()[:len(p.read_bytes()) // 2])),
                          "not a readable .npz"),
    "random bytes": (lambda p, r: p.write_bytes(np.random.default_rng(5).bytes(50_000)), "not a readable .npz"),
    "a header claiming 8 TB": (huge_header, "more than the file holds"),
    "a FIFO": (lambda p, r: os.mkfifo(p), "not a regular file but a FIFO"),
    "a device": (lambda p, r: os.symlink("/dev/zero", p), "not a regular file but a character device"),
    "a folder": (lambda p, r: p.mkdir(), "not a regular file but a folder"),
}


@pytest.fixture
def no_hang():
    """A test that blocks (opening a FIFO, reading /dev/zero) fails after 120 s instead of hanging."""
    import signal

    def timeout(*_):
        raise TimeoutError("the test hung")

    old = signal.signal(signal.SIGALRM, timeout)
    signal.alarm(120)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


@pytest.fixture(scope="module")
def reference(robot):
    return SeedTable(robot)  # what the default table is


def target_of(robot, seed):
    return robot.fk(robot.random_configuration(seed))


def assert_solves(robot, T, res):
    """res reached T (Pinocchio's FK of res.q) within the limits."""
    assert res.success, res
    reached = robot.fk(res.q)
    assert np.linalg.norm(reached.translation - T.translation) < 1e-5
    assert np.linalg.norm(pin.log3(reached.rotation.T @ T.rotation)) < 1e-5
    assert robot.within_limits(res.q)


@pytest.mark.parametrize("fault", FAULTS)
def test_load_refuses_a_bad_file_saying_why(fault, robot, tmp_path, no_hang):
    make, why = FAULTS[fault]
    path = tmp_path / "t.npz"
    make(path, robot)
    with pytest.raises(kinik.SeedTableError, match=f"^{tmp_path}/t.npz is not a kinik seed table for robot .*{why}"):
        SeedTable.load(path, robot=robot, frame=robot.ee)


@pytest.mark.parametrize("fault", FAULTS)
def test_a_bad_cache_file_is_rebuilt_with_a_warning_and_the_answer_is_right(fault, reference, monkeypatch, tmp_path,
                                                                             no_hang):
    monkeypatch.setenv("KINIK_CACHE_DIR", str(tmp_path))
    robot = kinik.load("kinova_j2n6s300")  # (its own: a Robot keeps its table)
    path = cache_file(robot)
    path.parent.mkdir(parents=True)
    make, why = FAULTS[fault]
    make(path, robot)
    T = target_of(robot, 3)
    with pytest.warns(RuntimeWarning) as caught:
        res = kinik.solve(robot, T, backend="pinocchio")
    (warning,) = [str(w.message) for w in caught]
    assert str(path) in warning and re.search(why, warning) and "\n" not in warning
    assert_solves(robot, T, res)
    assert same_table(robot.seed_table(), reference)  # the table used is the one SeedTable builds
    assert not list(path.parent.glob("*.part*"))
    if fault == "a folder":  # (never deleted: the file cannot be replaced, and kinik works without it)
        assert path.is_dir() and "cannot be replaced" in warning
    else:  # replaced by a good table, read from then on without a warning
        assert "rebuilt and replaced it" in warning
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            again = kinik.load("kinova_j2n6s300")
            assert same_table(again.seed_table(), reference)


@pytest.mark.parametrize("fault", ["cluster bound past the rows", "q 100 rad"])
def test_the_default_solve_on_the_kernel_never_uses_a_bad_cache_file(fault, reference, monkeypatch, tmp_path):
    """The compiled kernel reads the table without bounds checks: a bound past the rows would read other memory."""
    monkeypatch.setenv("KINIK_CACHE_DIR", str(tmp_path))
    robot = kinik.load("kinova_j2n6s300")
    path = cache_file(robot)
    path.parent.mkdir(parents=True)
    FAULTS[fault][0](path, robot)
    T = target_of(robot, 4)
    with pytest.warns(RuntimeWarning, match="rebuilt and replaced it"):
        res = kinik.solve(robot, T)  # (the default: plain LM on the compiled kernel, seeded by the table)
    assert res.backend == "compiled"
    assert_solves(robot, T, res)
    assert same_table(robot.seed_table(), reference)


def full_disk_save(monkeypatch, after: int):
    """SeedTable.save writing to a disk that fills up after `after` bytes (OSError ENOSPC)."""
    import errno

    real_save = SeedTable.save

    class FullDisk:
        def __init__(self, fh):
            self.fh, self.written = fh, 0

        def write(self, data):
            if self.written + len(data) > after:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            self.written += len(data)
            return self.fh.write(data)

        def __getattr__(self, name):
            return getattr(self.fh, name)

    monkeypatch.setattr(SeedTable, "save", lambda self, fh: real_save(self, FullDisk(fh)))


def test_a_full_disk_leaves_no_file_and_the_answer_is_right(reference, monkeypatch, tmp_path):
    monkeypatch.setenv("KINIK_CACHE_DIR", str(tmp_path))
    full_disk_save(monkeypatch, after=1_000_000)
    robot = kinik.load("kinova_j2n6s300")
    T = target_of(robot, 5)
    with pytest.warns(RuntimeWarning, match="cannot write the seed-table cache file .*No space left on device"):
        res = kinik.solve(robot, T, backend="pinocchio")
    assert_solves(robot, T, res)
    assert same_table(robot.seed_table(), reference)
    assert list((tmp_path / "seed-tables").iterdir()) == []  # no table, no half-written part


def test_a_full_disk_keeps_the_old_file_until_the_new_one_is_whole(reference, robot, monkeypatch, tmp_path):
    monkeypatch.setenv("KINIK_CACHE_DIR", str(tmp_path))
    path = cache_file(robot)
    path.parent.mkdir(parents=True)
    write_table(path, robot, set_entry("q", (0, 0), np.nan))
    damaged = path.read_bytes()
    full_disk_save(monkeypatch, after=10_000)
    with pytest.warns(RuntimeWarning, match="not usable .*NaN.* and cannot be replaced .*No space left"):
        assert same_table(default_table(robot), reference)
    assert path.read_bytes() == damaged and sorted(path.parent.iterdir()) == [path]  # untouched, nothing added


def test_a_read_only_cache_folder_means_working_without_it(reference, monkeypatch, tmp_path):
    """The folder made read-only (as root, whom permissions do not stop: its files cannot be created, as
    a read-only folder's)."""
    import errno
    import tempfile

    monkeypatch.setenv("KINIK_CACHE_DIR", str(tmp_path))
    robot = kinik.load("kinova_j2n6s300")
    path = cache_file(robot)
    path.parent.mkdir(parents=True)
    write_table(path, robot, set_entry("q", (3, 1), 100.0))  # a bad file it cannot replace
    path.parent.chmod(0o555)
    if os.geteuid() == 0:
        def read_only(*args, **kwargs):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(path.parent))
        monkeypatch.setattr(tempfile, "mkstemp", read_only)
    try:
        T = target_of(robot, 6)
        with pytest.warns(RuntimeWarning, match=f"{path} is not usable .*outside the limits.* and cannot be "
                                                "replaced .*Permission denied.*working without the disk cache"):
            res = kinik.solve(robot, T, backend="pinocchio")
        assert_solves(robot, T, res)
        assert same_table(robot.seed_table(), reference)
        assert sorted(path.parent.iterdir()) == [path]
    finally:
        path.parent.chmod(0o755)


def test_a_good_cache_file_is_read_without_a_warning(reference, monkeypatch, tmp_path):
    monkeypatch.setenv("KINIK_CACHE_DIR", str(tmp_path))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        kinik.load("kinova_j2n6s300").seed_table()
        assert same_table(kinik.load("kinova_j2n6s300").seed_table(), reference)
