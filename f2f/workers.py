"""Worker processes that end with the job that started them.

A ``ProcessPoolExecutor`` worker whose parent is killed (SIGKILL, an OOM kill, a closed
terminal) is re-parented and goes on with its task: a training run keeps two cores busy for
hours after its ``f2f bench`` was stopped. ``exit_with_parent`` (a pool ``initializer``)
watches the parent from a daemon thread and ends the worker within ``interval`` seconds of
the parent's death. Whatever the worker was writing is left unfinished; the jobs that use it
resume (a run directory without results is trained again).
"""

from __future__ import annotations

import os
import threading
import time


def _watch(parent: int, interval: float) -> None:
    while True:
        time.sleep(interval)
        if os.getppid() != parent:
            os._exit(3)


def exit_with_parent(parent: int, interval: float = 1.0) -> None:
    """End this process when ``parent`` is no longer its parent (call it in the child)."""
    if os.getppid() != parent:
        os._exit(3)
    threading.Thread(target=_watch, args=(parent, interval), daemon=True,
                     name="f2f-exit-with-parent").start()
