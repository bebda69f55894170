"""`sgo-drake reproduce` stopped by a signal: the workers die with it, nothing is left
behind (no output, no temporary, no lock), and `reproduce()` leaves the signal handlers
as it found them."""

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from sgo_drake.output import Interrupted, OutputLockedError, reserve_output

ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(
    [str(Path(__file__).resolve().parents[1])] + os.environ.get("PYTHONPATH", "").split(
        os.pathsep)).rstrip(os.pathsep)}
SIGNALS = ("SIGTERM", "SIGHUP", "SIGINT")

needs_proc = pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs Linux /proc")
main_thread_only = pytest.mark.skipif(
    threading.current_thread() is not threading.main_thread(),
    reason="signal handlers can only be set from the main thread")


def _stat(pid):
    """(state, ppid, session id) of ``pid`` from /proc, or None if it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            text = fh.read()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()
    return fields[0], int(fields[1]), int(fields[3])


def session_processes(sid):
    """Live (not zombie) processes of session ``sid``."""
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            st = _stat(entry)
            if st is not None and st[2] == sid and st[0] not in ("Z", "X"):
                found.append(int(entry))
    return found


def spawn_workers(pid):
    """The pool's worker processes among the children of ``pid``."""
    workers = []
    for child in session_processes(pid):
        st = _stat(child)
        try:
            with open(f"/proc/{child}/cmdline", "rb") as fh:
                cmdline = fh.read()
        except OSError:
            continue
        if st is not None and st[1] == pid and b"spawn_main" in cmdline:
            workers.append(child)
    return workers


def start_reproduce(tmp_path):
    """`python -m sgo_drake.cli reproduce --only descent-d1 --jobs 2` in its own session,
    returned once a run has finished (so the temporary output holds files) and the two
    workers are busy with the others."""
    out = tmp_path / "D"
    proc = subprocess.Popen(
        [sys.executable, "-m", "sgo_drake.cli", "reproduce", "--only", "descent-d1",
         "--out", str(out), "--jobs", "2"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=ENV,
        cwd=tmp_path.parent, start_new_session=True)
    lines, first_run = [], threading.Event()

    def read():
        for line in proc.stderr:
            lines.append(line)
            if "run 1 of" in line:
                first_run.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    deadline = time.monotonic() + 120
    while not first_run.wait(0.2):
        assert proc.poll() is None and time.monotonic() < deadline, "".join(lines)
    workers = spawn_workers(proc.pid)
    assert len(workers) == 2, (workers, "".join(lines))
    assert list(tmp_path.glob(".D.tmp-*/runs/*/signals.csv"))  # partial output exists
    assert (tmp_path / ".D.lock").exists()
    return proc, workers, lines, reader


def assert_session_ends(sid, within=5.0):
    deadline = time.monotonic() + within
    while session_processes(sid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert session_processes(sid) == [], "processes of the run survived it"


@needs_proc
@pytest.mark.slow
@pytest.mark.parametrize("name, codes, to_group", [
    ("SIGINT", {130, -signal.SIGINT}, True),     # Ctrl-C: the whole process group
    ("SIGTERM", {143, -signal.SIGTERM}, False),  # `kill PID`: the parent only
])
def test_reproduce_stopped_by_a_signal_leaves_no_process_and_no_output(tmp_path, name,
                                                                       codes, to_group):
    proc, workers, lines, reader = start_reproduce(tmp_path)
    signum = getattr(signal, name)
    sent = time.monotonic()
    if to_group:
        os.killpg(proc.pid, signum)
    else:
        os.kill(proc.pid, signum)
    rc = proc.wait(timeout=10)
    took = time.monotonic() - sent
    reader.join(5)
    assert rc in codes, (rc, "".join(lines))
    assert took < 5.0
    assert_session_ends(proc.pid)
    assert all(_stat(w) is None or _stat(w)[0] in "ZX" for w in workers)
    assert list(tmp_path.iterdir()) == []  # no D, no .D.tmp-*, no .D.lock


@needs_proc
@pytest.mark.slow
def test_workers_die_with_a_killed_parent_and_the_next_run_cleans_up(tmp_path):
    proc, workers, lines, reader = start_reproduce(tmp_path)
    os.kill(proc.pid, signal.SIGKILL)  # no cleanup possible in the parent
    assert proc.wait(timeout=10) == -signal.SIGKILL
    assert_session_ends(proc.pid)  # PR_SET_PDEATHSIG: the workers went with it
    left = sorted(p.name for p in tmp_path.iterdir())
    assert len(left) == 2 and left[0] == ".D.lock" and \
        left[1].startswith(f".D.tmp-{proc.pid}-")
    with reserve_output(tmp_path / "D") as r:
        line = r.note_line()
    assert f"took over the stale lock .D.lock (pid {proc.pid}, started " in line
    assert f"removed 1 stale temporary of killed runs in {tmp_path}: {left[1]}" in line
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------------------
# In-process


def _handlers():
    return {name: signal.getsignal(getattr(signal, name)) for name in SIGNALS}


@main_thread_only
@pytest.mark.slow
def test_reproduce_restores_the_signal_handlers(tmp_path):
    from sgo_drake.reproduction import reproduce

    before = _handlers()
    claims = reproduce(tmp_path / "obs", only=["observer"], jobs=1, progress=None)
    assert len(claims) == 2 and _handlers() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["obs"]


@main_thread_only
def test_reproduce_keeps_an_applications_handler_and_restores_after_failure(tmp_path,
                                                                            monkeypatch):
    import sgo_drake.reproduction as rep
    from sgo_drake.analysis.simulate import SimulationError

    seen = {}

    def boom(key, run_dir, backend="compiled"):
        seen["handler"] = signal.getsignal(signal.SIGTERM)
        raise SimulationError("simulation failed at t = 0 s: test", 0.0)

    def mine(signum, frame):
        pass

    monkeypatch.setattr(rep, "_execute", boom)
    old = signal.signal(signal.SIGTERM, mine)
    try:
        before = _handlers()
        with pytest.raises(SimulationError):
            rep.reproduce(tmp_path / "rep", only=["observer"], jobs=1, progress=None)
        assert seen["handler"] is mine  # left in charge while reproduce ran
        assert _handlers() == before
    finally:
        signal.signal(signal.SIGTERM, old)
    before = _handlers()
    with pytest.raises(SimulationError):
        rep.reproduce(tmp_path / "rep", only=["observer"], jobs=1, progress=None)
    assert seen["handler"] is not signal.SIG_DFL  # the default was converted meanwhile
    assert _handlers() == before
    assert list(tmp_path.iterdir()) == []


@main_thread_only
def test_sigterm_during_reproduce_raises_interrupted_and_leaves_nothing(tmp_path,
                                                                        monkeypatch):
    import sgo_drake.reproduction as rep

    started = threading.Event()

    def slow(key, run_dir, backend="compiled"):
        Path(run_dir).mkdir(parents=True)
        (Path(run_dir) / "signals.csv").write_text("t\n")  # a partial output
        started.set()
        # short sleeps, as a run returns to the interpreter often: the kernel may hand the
        # signal to the killer thread, and then a single long sleep of the main thread is
        # not interrupted; the Python handler runs at its next bytecode
        for _ in range(600):
            time.sleep(0.05)
        raise AssertionError("not interrupted")

    monkeypatch.setattr(rep, "_execute", slow)
    before = _handlers()
    if before["SIGTERM"] is not signal.SIG_DFL:
        pytest.skip("SIGTERM has a handler here")
    killer = threading.Thread(target=lambda: started.wait(10) and
                              os.kill(os.getpid(), signal.SIGTERM))
    killer.start()
    t0 = time.monotonic()
    with pytest.raises(Interrupted) as info:
        rep.reproduce(tmp_path / "rep", only=["observer"], jobs=1, progress=None)
    killer.join()
    assert time.monotonic() - t0 < 10
    assert info.value.code == 143 and info.value.signum == signal.SIGTERM
    assert str(info.value) == "interrupted by SIGTERM" and isinstance(info.value, SystemExit)
    assert _handlers() == before
    assert list(tmp_path.iterdir()) == []


def test_reproduce_refuses_a_folder_another_run_writes_before_simulating(tmp_path,
                                                                         monkeypatch):
    import sgo_drake.reproduction as rep

    calls = []
    monkeypatch.setattr(rep, "_execute", lambda *a: calls.append(a))
    monkeypatch.setattr(rep, "run_config", lambda k: calls.append(k))
    with reserve_output(tmp_path / "rep"):
        with pytest.raises(OutputLockedError, match="is being written by another run"):
            rep.reproduce(tmp_path / "rep", only=["observer"], jobs=1, progress=None)
    assert calls == []


def test_reproduce_outside_the_main_thread_sets_no_handler(tmp_path, monkeypatch):
    import sgo_drake.reproduction as rep
    from sgo_drake.analysis.simulate import SimulationError

    def boom(key, run_dir, backend="compiled"):
        raise SimulationError("simulation failed at t = 0 s: test", 0.0)

    monkeypatch.setattr(rep, "_execute", boom)
    before, errors = _handlers(), []

    def run():
        try:
            rep.reproduce(tmp_path / "rep", only=["observer"], jobs=1, progress=None)
        except BaseException as err:  # noqa: BLE001 - carried to the test's thread
            errors.append(err)

    t = threading.Thread(target=run)
    t.start()
    t.join()
    assert len(errors) == 1 and isinstance(errors[0], SimulationError)
    assert _handlers() == before and list(tmp_path.iterdir()) == []


def test_worker_initializer_asks_to_die_with_the_parent():
    """The initializer leaves Ctrl-C to the parent and, on Linux, has the kernel SIGKILL
    the worker when the parent dies (read back with PR_GET_PDEATHSIG)."""
    code = ("import ctypes, os, signal, sys; from sgo_drake.workers import worker_init; "
            "worker_init(os.getppid()); v = ctypes.c_int(-1); linux = "
            "sys.platform.startswith('linux'); "
            "linux and ctypes.CDLL(None).prctl(2, ctypes.byref(v)); "
            "print(signal.getsignal(signal.SIGINT) is signal.SIG_IGN, v.value)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=ENV, check=True).stdout.split()
    assert out[0] == "True"  # Ctrl-C is left to the parent
    if sys.platform.startswith("linux"):
        assert out[1] == str(int(signal.SIGKILL))


def test_a_worker_runs_one_blas_thread_unless_the_user_set_a_count():
    """Each pool worker is one process per core: its BLAS gets one thread (idle OpenBLAS
    threads spin on the other workers' cores), set before numpy loads; a count the user
    set stays."""
    code = ("import os, sys; from sgo_drake.workers import worker_init; "
            "worker_init(os.getppid()); import numpy; "
            "print(os.environ['OPENBLAS_NUM_THREADS'], os.environ['OMP_NUM_THREADS'])")
    env = {k: v for k, v in ENV.items() if not k.endswith("_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, check=True).stdout.split()
    assert out == ["1", "1"]
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**env, "OMP_NUM_THREADS": "3"}, check=True).stdout.split()
    assert out == ["1", "3"]
