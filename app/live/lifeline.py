"""Child processes of the service end with it: a watchdog thread exits when the parent is gone.

Worker and design processes are started with ``spawn``; if the service is killed (SIGKILL, a crash,
a container stop with a short grace period) nothing else would end them. Each child runs
:func:`exit_with_parent` first, which polls its parent id once a second; :func:`sigint_blocked` starts
children deaf to the Ctrl-C meant for their parent.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from contextlib import contextmanager


def exit_with_parent(parent_pid: int, period: float = 1.0, ignore_sigint: bool = True) -> None:
    if ignore_sigint:  # Ctrl-C reaches the whole process group: the parent ends its children in order
        import signal

        signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        while True:
            if os.getppid() != parent_pid:
                os._exit(0)
            time.sleep(period)

    threading.Thread(target=watch, name="maglev-lifeline", daemon=True).start()


@contextmanager
def sigint_blocked():
    """Processes started inside are born with SIGINT blocked (the signal mask survives fork and exec).

    A Ctrl-C reaches the whole process group; a ``spawn`` child spends its first seconds importing
    before it can ignore SIGINT itself (:func:`~app.live.lifeline.exit_with_parent`), and a Ctrl-C then
    printed a KeyboardInterrupt traceback from its imports. The standard library starts its resource
    tracker the same way; started first here, since starting it unblocks SIGINT in this thread.
    """
    if not hasattr(signal, "pthread_sigmask"):  # pragma: no cover - not POSIX
        yield
        return
    from multiprocessing import resource_tracker

    resource_tracker.ensure_running()
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
