"""Child processes of the service end with it: a watchdog thread exits when the parent is gone.

Worker and design processes are started with ``spawn``; if the service is killed (SIGKILL, a crash,
a container stop with a short grace period) nothing else would end them. Each child runs
:func:`exit_with_parent` first, which polls its parent id once a second.
"""

from __future__ import annotations

import os
import threading
import time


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
