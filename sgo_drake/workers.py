"""Worker processes that die with their parent, and a pool that can be stopped at once.

Used by ``reproduce`` and the studies: :func:`spawn_pool` starts a spawn process pool whose
workers are killed by the kernel when the parent dies (``PR_SET_PDEATHSIG``; a watcher
thread elsewhere) and leave Ctrl-C to the parent; :func:`stop_pool` cancels, terminates and
reaps them, so nothing writes into an output any more when it returns.
"""

from __future__ import annotations

import concurrent.futures
import os
import sys
import time


#: thread counts of the BLAS libraries numpy and scipy may load, set to 1 in each worker
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def spawn_pool(workers: int) -> concurrent.futures.ProcessPoolExecutor:
    """A ``ProcessPoolExecutor`` of ``workers`` spawned processes that die with this one."""
    import multiprocessing

    return concurrent.futures.ProcessPoolExecutor(
        max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
        initializer=worker_init, initargs=(os.getpid(),))




def die_with_parent() -> bool:
    """Ask the kernel to SIGKILL this process when its parent dies (Linux
    ``prctl(PR_SET_PDEATHSIG, SIGKILL)``); False where that is not available."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        return libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    except (OSError, AttributeError, TypeError):
        return False


def _watch_parent(parent_pid: int, period: float = 0.5) -> None:
    """Exit as soon as the parent is gone (this process re-parented): the fallback of
    :func:`die_with_parent`."""
    while os.getppid() == parent_pid:
        time.sleep(period)
    os._exit(1)


def worker_init(parent_pid: int) -> None:
    """Initializer of the pool's worker processes: die with the parent (the command's
    process) so that no worker goes on simulating and writing after it was killed; leave
    Ctrl-C (SIGINT, sent to the whole foreground process group) to the parent, which
    stops the workers itself."""
    import signal
    import threading

    # one BLAS thread a worker (before numpy loads): the pool already runs a process per
    # core, the linear algebra here is small (the OF-MPCs' QPs), and idle OpenBLAS threads
    # spin on the cores the other workers need (reproduce: 19 -> 18 s). A value the user
    # set is kept.
    for name in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if not die_with_parent():
        threading.Thread(target=_watch_parent, args=(parent_pid,),
                         name="sgo-drake-watch-parent", daemon=True).start()
    if os.getppid() != parent_pid:  # the parent died before the line above took effect
        os._exit(1)


def _exited(process) -> bool:
    from multiprocessing.connection import wait

    try:
        return process.exitcode is not None or bool(wait([process.sentinel], timeout=0))
    except (OSError, ValueError):  # the process object is closed
        return True


def _wait_exited(processes, timeout: float) -> list:
    """Wait up to ``timeout`` s for ``processes`` to exit; return those still running."""
    from multiprocessing.connection import wait

    deadline = time.monotonic() + timeout
    running = [p for p in processes if not _exited(p)]
    while running and (left := deadline - time.monotonic()) > 0:
        try:
            wait([p.sentinel for p in running], timeout=left)
        except (OSError, ValueError):
            time.sleep(0.05)
        running = [p for p in running if not _exited(p)]
    return running


def stop_pool(pool, grace: float = 2.0) -> None:
    """Stop a process pool now: cancel what has not started, SIGTERM the workers (SIGKILL
    those still running ``grace`` s later) and wait for them to exit, so that nothing
    writes into the output any more when this returns."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        try:
            p.terminate()
        except (OSError, ValueError, AttributeError):
            pass
    for p in _wait_exited(processes, grace):
        try:
            p.kill()
        except (OSError, ValueError, AttributeError):
            pass
    _wait_exited(processes, grace)
