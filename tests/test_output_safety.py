"""sgo_drake.output: one writer per output folder (the lock), stale lock and temporaries of
killed runs, targets that --force must never replace, an unwritable parent."""

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from sgo_drake import output
from sgo_drake.cli import main
from sgo_drake.output import (OutputExistsError, OutputLockedError, atomic_output_dir,
                              check_output_dir, clean_stale_temporaries, output_reservation,
                              release_reservations, reserve_output)

FILES = {"signals.csv", "metrics.json", "params.yaml", "plot.png"}
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(
    [str(Path(__file__).resolve().parents[1])] + os.environ.get("PYTHONPATH", "").split(
        os.pathsep)).rstrip(os.pathsep)}


def dead_pid() -> int:
    """The pid of a process that has exited (and been reaped)."""
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def write_lock(path: Path, **record) -> None:
    base = {"pid": dead_pid(), "host": output._HOST, "started": "2020-01-01T00:00:00+00:00",
            "proc_start": None, "token": "0" * 16}
    path.write_text(json.dumps({**base, **record}) + "\n")


@pytest.fixture(autouse=True)
def no_reservation_left():
    yield
    assert release_reservations() == []  # every test releases what it took


# ----------------------------------------------------------------------------------------
# One writer per folder


def test_second_reservation_is_refused_before_its_body_runs(tmp_path):
    out = tmp_path / "run"
    ran = []
    with reserve_output(out) as first:
        assert first.lock == tmp_path / ".run.lock" and first.lock.exists()
        record = json.loads(first.lock.read_text())
        assert record["pid"] == os.getpid() and record["host"] == output._HOST
        assert record["started"] and record["token"]
        with pytest.raises(OutputLockedError, match=r"being written by another run in this "
                           r"process \(pid \d+, started .*\); wait for it or choose another "
                           r"--out"):
            with reserve_output(out):
                ran.append("second")
        with pytest.raises(OutputLockedError):
            check_output_dir(out)
        with first.atomic_dir() as tmp:
            assert tmp.name.startswith(f".run.tmp-{os.getpid()}-")
            (tmp / "a.txt").write_text("a")
        assert first.lock.exists()  # held until the reservation ends, after the replace
    assert ran == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    assert issubclass(OutputLockedError, FileExistsError)


def test_threads_racing_for_one_folder_exactly_one_proceeds(tmp_path):
    out = tmp_path / "run"
    barrier, lock = threading.Barrier(4), threading.Lock()
    entered, refused = [], []

    def worker(i):
        barrier.wait()
        try:
            with reserve_output(out) as r:
                with lock:
                    entered.append(i)
                time.sleep(0.3)
                with r.atomic_dir() as tmp:
                    (tmp / "who.txt").write_text(str(i))
        except OutputLockedError:
            with lock:
                refused.append(i)

    threads = [threading.Thread(target=worker, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(entered) == 1 and len(refused) == 3
    assert (out / "who.txt").read_text() == str(entered[0])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


HOLD = """
import sys
from sgo_drake.output import reserve_output
held = reserve_output(sys.argv[1])
held.__enter__()   # never exited: released at process exit
print("held", flush=True)
sys.stdin.read()
"""


def test_a_reservation_of_another_process_is_refused_and_released_at_its_exit(tmp_path):
    out = tmp_path / "run"
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(out)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True, env=ENV)
    try:
        assert holder.stdout.readline().strip() == "held"
        ran = []
        with pytest.raises(OutputLockedError) as info:
            with reserve_output(out):
                ran.append(1)
        assert ran == []
        message = str(info.value)
        assert message.startswith(f"output folder {out} is being written by another "
                                  f"sgo-drake run (pid {holder.pid}, started ")
        assert message.endswith("); wait for it or choose another --out")
        assert info.value.pid == holder.pid
        with pytest.raises(OutputLockedError, match=f"pid {holder.pid}"):
            check_output_dir(out)  # what the CLI calls before simulating
    finally:
        holder.stdin.close()
        assert holder.wait(timeout=30) == 0
    assert not (tmp_path / ".run.lock").exists()  # the holder released it at exit
    with atomic_output_dir(out) as tmp:
        (tmp / "x").write_text("x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


RACE = """
import sys, time
from sgo_drake.output import OutputLockedError, reserve_output
start = float(sys.argv[2])
while time.time() < start:
    pass
try:
    with reserve_output(sys.argv[1]) as r:
        time.sleep(1.0)
        with r.atomic_dir() as tmp:
            (tmp / "who.txt").write_text(sys.argv[3])
    print("wrote")
except OutputLockedError as err:
    print("locked:", err)
"""


def test_processes_racing_for_one_folder_exactly_one_writes(tmp_path):
    out = tmp_path / "run"
    start = time.time() + 1.5
    procs = [subprocess.Popen([sys.executable, "-c", RACE, str(out), str(start), str(i)],
                              stdout=subprocess.PIPE, text=True, env=ENV) for i in range(3)]
    said = [p.communicate(timeout=60)[0].strip() for p in procs]
    assert [p.returncode for p in procs] == [0, 0, 0]
    assert sum(s == "wrote" for s in said) == 1, said
    assert sum(s.startswith("locked: output folder") for s in said) == 2, said
    winner = said.index("wrote")
    assert (out / "who.txt").read_text() == str(winner)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


@pytest.mark.slow
def test_two_simulate_commands_on_one_out_one_runs_the_other_is_refused(tmp_path):
    out = tmp_path / "same"
    cmd = [sys.executable, "-m", "sgo_drake.cli", "simulate", "descent-moon", "--t-final",
           "0.3", "--out", str(out)]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env=ENV, cwd=tmp_path) for _ in range(2)]
    outputs = [p.communicate(timeout=300) for p in procs]
    codes = sorted(p.returncode for p in procs)
    assert codes == [0, 2], outputs
    loser = next(i for i, p in enumerate(procs) if p.returncode != 0)
    winner = procs[1 - loser]
    err = outputs[loser][1]
    assert f"output folder {out} is being written by another sgo-drake run (pid " \
        f"{winner.pid}, started " in err and "wait for it or choose another --out" in err
    assert "Traceback" not in err and outputs[loser][0] == ""  # refused before simulating
    assert {p.name for p in out.iterdir()} == FILES
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["t_final"] == 0.3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["same"]  # no lock, no temporary


def test_check_output_dir_reserves_for_the_process_until_atomic_output_dir_ends(tmp_path):
    out = tmp_path / "run"
    assert check_output_dir(out) == out
    reservation = output_reservation(out)
    assert reservation is not None and reservation.pending
    assert (tmp_path / ".run.lock").exists()
    assert check_output_dir(out) == out  # again: the same reservation
    with atomic_output_dir(out) as tmp:
        assert output_reservation(out) is reservation and not reservation.pending
        (tmp / "a").write_text("a")
    assert output_reservation(out) is None and reservation.released
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_release_reservations_drops_a_check_whose_run_failed(tmp_path):
    out = tmp_path / "new" / "deeper" / "run"
    check_output_dir(out)
    assert (tmp_path / "new" / "deeper" / ".run.lock").exists()
    assert release_reservations() == [out]
    assert list(tmp_path.iterdir()) == []  # the lock and the parents it made are gone


def test_a_failed_body_leaves_no_lock_no_temporary_no_parent(tmp_path):
    out = tmp_path / "a" / "run"
    with pytest.raises(RuntimeError):
        with reserve_output(out) as r, r.atomic_dir() as tmp:
            (tmp / "half.csv").write_text("t\n")
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------------------
# Stale lock and temporaries of killed runs


def test_a_lock_of_a_dead_process_is_taken_over(tmp_path):
    out = tmp_path / "run"
    pid = dead_pid()
    write_lock(tmp_path / ".run.lock", pid=pid)
    with reserve_output(out) as r:
        assert f"took over the stale lock .run.lock (pid {pid}, started " \
            "2020-01-01T00:00:00+00:00, is no longer running)" in r.note_line()
        assert json.loads(r.lock.read_text())["pid"] == os.getpid()
    assert not (tmp_path / ".run.lock").exists()


def test_a_stale_lock_of_another_user_is_replaced_or_named(tmp_path, monkeypatch):
    """A lock file this user cannot open for writing (another user's): read, and if stale
    replaced by a new one; if it cannot be removed either, the error says so."""
    real_open, real_unlink = os.open, os.unlink

    def read_only(path, flags, *args, **kwargs):
        if str(path).endswith(".lock") and flags & os.O_RDWR and not flags & os.O_CREAT:
            raise PermissionError(13, "Permission denied", str(path))
        return real_open(path, flags, *args, **kwargs)

    monkeypatch.setattr(os, "open", read_only)
    pid = dead_pid()
    write_lock(tmp_path / ".run.lock", pid=pid)
    with reserve_output(tmp_path / "run") as r:
        assert f"took over the stale lock .run.lock (pid {pid}," in r.note_line()
        assert json.loads(r.lock.read_text())["pid"] == os.getpid()
    write_lock(tmp_path / ".run.lock", pid=pid)

    def sticky(path, *args, **kwargs):
        if str(path).endswith(".lock"):
            raise PermissionError(1, "Operation not permitted", str(path))
        return real_unlink(path, *args, **kwargs)

    monkeypatch.setattr(os, "unlink", sticky)
    with pytest.raises(OutputLockedError, match=r"has a stale lock .*\.run\.lock \(pid "
                       r"\d+, started .*, is no longer running\) that cannot be removed "
                       r"\(Operation not permitted\): remove it or choose another --out"):
        check_output_dir(tmp_path / "run")


def test_a_lock_whose_pid_now_belongs_to_another_process_is_taken_over(tmp_path):
    write_lock(tmp_path / ".run.lock", pid=os.getpid(), proc_start="1")  # not our start
    with reserve_output(tmp_path / "run") as r:
        assert f"pid {os.getpid()} now belongs to another process" in r.note_line()


def test_a_lock_of_another_host_or_a_live_process_is_not_taken_over(tmp_path):
    write_lock(tmp_path / ".a.lock", host="elsewhere.example")
    with pytest.raises(OutputLockedError, match=r"another sgo-drake run \(pid \d+ on host "
                                                r"elsewhere\.example, started 2020-01-01"):
        check_output_dir(tmp_path / "a")
    parent = os.getppid()  # alive; its lock record has no start time to compare
    write_lock(tmp_path / ".b.lock", pid=parent)
    with pytest.raises(OutputLockedError, match=f"pid {parent}, started"):
        check_output_dir(tmp_path / "b")
    assert {p.name for p in tmp_path.iterdir()} == {".a.lock", ".b.lock"}  # left alone


def test_an_unreadable_lock_is_taken_over_only_once_old(tmp_path):
    lock = tmp_path / ".run.lock"
    lock.write_text("")
    with pytest.raises(OutputLockedError, match="is being created"):
        check_output_dir(tmp_path / "run")
    old = time.time() - 120
    os.utime(lock, (old, old))
    with reserve_output(tmp_path / "run") as r:
        assert "an unreadable lock file, 120 s old" in r.note_line()


def test_stale_temporaries_of_dead_writers_are_removed_others_left_and_reported(tmp_path):
    dead, alive = dead_pid(), os.getppid()
    stale_dir = tmp_path / f".run.tmp-{dead}-0123abcd"
    (stale_dir / "runs" / "x").mkdir(parents=True)
    (stale_dir / "runs" / "x" / "signals.csv").write_text("t\n")
    (tmp_path / f".run.old-{dead}-beef0001").mkdir()
    (tmp_path / f".run.old-{dead}").mkdir()  # an older sgo-drake's .old name
    (tmp_path / f".run.tmp-{dead}-cafe0002").write_text("half a file")
    (tmp_path / ".run.tmp-1a2b3c4d").mkdir()  # an older sgo-drake's: no pid
    (tmp_path / f".run.tmp-{alive}-00000003").mkdir()  # a live pid
    (tmp_path / f".other.tmp-{dead}-00000004").mkdir()  # another output's: not ours
    (tmp_path / "run.tmp-5-ab").mkdir()  # not hidden: not a temporary
    with reserve_output(tmp_path / "run") as r:
        line = r.note_line()
    assert "removed 4 stale temporaries of killed runs" in line
    assert f".run.tmp-{dead}-0123abcd" in line and f".run.tmp-{dead}-cafe0002" in line
    assert "left 2 temporaries" in line
    assert ".run.tmp-1a2b3c4d (no pid in its name)" in line
    assert f".run.tmp-{alive}-00000003 (pid {alive} is running)" in line
    assert {p.name for p in tmp_path.iterdir()} == {
        ".run.tmp-1a2b3c4d", f".run.tmp-{alive}-00000003", f".other.tmp-{dead}-00000004",
        "run.tmp-5-ab"}
    assert clean_stale_temporaries(tmp_path, "other") == ([f".other.tmp-{dead}-00000004"], [])


def test_atomic_write_removes_stale_temporaries_of_the_same_file(tmp_path):
    dead = dead_pid()
    (tmp_path / f".d.svg.tmp-{dead}-00ab00cd").write_text("half")
    (tmp_path / ".d.svg.tmp-00ab00cd").write_text("old format: kept")
    output.atomic_write_text(tmp_path / "d.svg", "<svg/>")
    assert sorted(p.name for p in tmp_path.iterdir()) == [".d.svg.tmp-00ab00cd", "d.svg"]


def test_reproduce_prints_what_the_reservation_cleaned(tmp_path, monkeypatch):
    import io

    import sgo_drake.reproduction as rep
    from sgo_drake.analysis.simulate import SimulationError

    def boom(key, run_dir, backend="compiled"):
        raise SimulationError("simulation failed at t = 0 s: test", 0.0)

    monkeypatch.setattr(rep, "_execute", boom)
    dead = dead_pid()
    (tmp_path / f".rep.tmp-{dead}-0000abcd").mkdir()
    write_lock(tmp_path / ".rep.lock", pid=dead)
    progress = io.StringIO()
    with pytest.raises(SimulationError):
        rep.reproduce(tmp_path / "rep", only=["observer"], jobs=1, progress=progress)
    text = progress.getvalue()
    assert text.startswith("sgo-drake reproduce: took over the stale lock .rep.lock")
    assert f"removed 1 stale temporary of killed runs in {tmp_path}: .rep.tmp-{dead}" in text
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------------------
# Targets --force must never replace


@pytest.fixture
def inside(tmp_path, monkeypatch):
    """cwd = tmp_path/top/sub (with a file each), HOME = tmp_path/home."""
    sub = tmp_path / "top" / "sub"
    sub.mkdir(parents=True)
    (sub / "mine.txt").write_text("mine")
    (tmp_path / "top" / "also.txt").write_text("also")
    home = tmp_path / "home"
    home.mkdir()
    (home / ".profile").write_text("x")
    monkeypatch.chdir(sub)
    monkeypatch.setenv("HOME", str(home))
    return tmp_path


def _intact(root: Path):
    assert (root / "top" / "sub" / "mine.txt").read_text() == "mine"
    assert (root / "top" / "also.txt").read_text() == "also"
    assert (root / "home" / ".profile").exists()


@pytest.mark.parametrize("out, reason", [
    (".", "it is the current working folder"),
    ("..", "it contains the current working folder"),
    ("../..", "it contains the current working folder"),
    ("~", "it is your home folder"),
    ("/", "it is the filesystem root"),
    ("link-to-parent", "it contains the current working folder"),
])
def test_force_never_replaces_cwd_its_parents_home_or_root(inside, out, reason):
    os.symlink(inside / "top", "link-to-parent")
    target = os.path.expanduser(out)
    for call in (lambda: check_output_dir(target, force=True),
                 lambda: reserve_output(target, force=True).__enter__(),
                 lambda: atomic_output_dir(target, force=True).__enter__(),
                 lambda: check_output_dir(target)):
        with pytest.raises(ValueError) as info:
            call()
        message = str(info.value)
        assert message.startswith(f"--out {target} is refused") and reason in message
        assert "--force does not allow it: choose another --out" in message
    if out == "link-to-parent":
        assert f"(it resolves to {inside / 'top'})" in message
    _intact(inside)
    assert not list(inside.glob("**/.*.lock"))


def test_force_never_replaces_a_mount_point():
    mount = next((m for m in ("/proc", "/sys", "/dev") if os.path.ismount(m)), None)
    if mount is None:
        pytest.skip("no mount point to try")
    with pytest.raises(ValueError, match=f"--out {mount} is refused: it is a mount point"):
        check_output_dir(mount, force=True)


def test_force_never_replaces_a_folder_holding_a_mount_point(tmp_path, monkeypatch):
    (tmp_path / "a" / "m").mkdir(parents=True)
    monkeypatch.setattr(output.targets, "_mount_points",
                        lambda: [Path("/"), tmp_path / "a" / "m"])
    with pytest.raises(ValueError, match=r"it contains the mount point .*/a/m; replacing "):
        check_output_dir(tmp_path / "a", force=True)
    assert (tmp_path / "a" / "m").is_dir()


def test_cli_out_parent_with_force_is_refused_and_deletes_nothing(inside, capsys):
    rc = main(["simulate", "descent-moon", "--t-final", "0.05", "--out", "..", "--force"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "--out .. is refused" in err and "contains the current working folder" in err
    _intact(inside)


def test_out_that_resolves_to_a_file_is_refused_even_with_force(tmp_path):
    f = tmp_path / "data.csv"
    f.write_text("1\n")
    os.symlink(f, tmp_path / "link")
    with pytest.raises(OutputExistsError, match="data.csv exists and is not a folder"):
        check_output_dir(f, force=True)
    with pytest.raises(OutputExistsError, match=r"link exists and is not a folder \(it "
                                                r"resolves to .*data\.csv\)"):
        reserve_output(tmp_path / "link", force=True).__enter__()
    with pytest.raises(NotADirectoryError, match="data.csv is not a folder"):
        check_output_dir(f / "run", force=True)
    assert f.read_text() == "1\n" and {p.name for p in tmp_path.iterdir()} == {"data.csv",
                                                                               "link"}


def test_force_replaces_through_a_symlink_to_an_ordinary_folder(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    (real / "old.txt").write_text("old")
    os.symlink(real, tmp_path / "link")
    with atomic_output_dir(tmp_path / "link", force=True) as tmp:
        (tmp / "new.txt").write_text("new")
    assert (tmp_path / "link").is_symlink() and [p.name for p in real.iterdir()] == ["new.txt"]


def test_unwritable_parent_is_refused_with_a_clear_message(tmp_path, monkeypatch):
    real_open = os.open

    def deny(path, flags, *args, **kwargs):
        if str(path).endswith(".run.lock"):
            raise PermissionError(13, "Permission denied", str(path))
        return real_open(path, flags, *args, **kwargs)

    monkeypatch.setattr(os, "open", deny)
    with pytest.raises(PermissionError, match=f"cannot write in {tmp_path / 'a'} "
                                              r"\(permission denied\): choose another --out"):
        check_output_dir(tmp_path / "a" / "run")
    assert list(tmp_path.iterdir()) == []  # the parent it made is removed again


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0,
                    reason="root writes into read-only folders")
def test_read_only_parent_is_refused_before_any_work(tmp_path):
    parent = tmp_path / "ro"
    parent.mkdir()
    parent.chmod(0o555)
    try:
        with pytest.raises(PermissionError, match="permission denied"):
            check_output_dir(parent / "run")
        with pytest.raises(PermissionError, match="permission denied"):
            check_output_dir(parent / "new" / "run")
    finally:
        parent.chmod(0o755)
    assert list(parent.iterdir()) == []
