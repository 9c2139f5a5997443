"""
Ctrl-C during a batch run: stop after the render in progress, leave nothing half-written
========================================================================================

A Python signal handler cannot run while Cycles renders (C code), so
:class:`Interrupts` installs its own SIGINT handler for the run and a watcher
thread woken by the signal (``signal.set_wakeup_fd``; Cycles releases the GIL
while it renders). The first Ctrl-C is recorded, said on stderr (:data:`STOPPING`) and raises
:class:`Interrupted` at the next :meth:`Interrupts.check` (between renders);
the second removes the temporary files and exits 130 at once.

Public: :data:`STOPPING`, :class:`Interrupts`, :class:`Interrupted`, :func:`purge_session_tempdir`.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import sys
import threading

from .common import EXIT_INTERRUPTED

__all__ = ["STOPPING", "Interrupted", "Interrupts", "purge_session_tempdir"]

STOPPING = "kasumi batch: Ctrl-C: stopping after the render in progress (Ctrl-C again stops at once)"
"""The line the first Ctrl-C prints on stderr, before the run's last line ``kasumi batch: interrupted``."""


class Interrupted(Exception):
    """Ctrl-C: stop after the render in progress."""


class Interrupts:
    """SIGINT for the run: the first is recorded (checked between renders), the second exits 130 at once.

    A watcher thread reads the signal from ``signal.set_wakeup_fd``, so it
    acts even while Cycles renders (the main thread is in C code then, and
    Python's handler would only run afterwards). ``temp`` lists the files and
    folders to remove before exiting.
    """

    def __init__(self):
        self.count = 0
        self.temp: list = []
        self._lock = threading.Lock()
        self._exiting = False
        self._saved = None
        self._fds = None

    def install(self) -> None:
        try:
            self._saved = signal.signal(signal.SIGINT, self._on_main_thread)
            r, w = os.pipe()
            os.set_blocking(w, False)
            self._fds = (r, w, signal.set_wakeup_fd(w, warn_on_full_buffer=False))
        except (ValueError, OSError):  # not the main thread: Python's handler alone
            return
        threading.Thread(target=self._watch, args=(r,), name="kasumi-sigint", daemon=True).start()

    def uninstall(self) -> None:
        if self._fds is not None:
            signal.set_wakeup_fd(self._fds[2])
            os.close(self._fds[1])  # the watcher reads the end of the pipe and stops
            self._fds = None
        if self._saved is not None:
            signal.signal(signal.SIGINT, self._saved)
            self._saved = None

    def _on_main_thread(self, signum, frame):
        if self._fds is None:  # no watcher
            self._hit()

    def _watch(self, fd: int) -> None:
        try:
            while True:
                data = os.read(fd, 64)
                if not data:
                    return
                for _ in range(data.count(bytes([signal.SIGINT]))):
                    self._hit()
        except OSError:
            return
        finally:
            os.close(fd)

    def _hit(self) -> None:
        self.count += 1
        if self.count == 1:  # said at once (the watcher thread runs while Cycles renders): the TD sees it was heard
            sys.stderr.write(f"{STOPPING}\n")
            sys.stderr.flush()
        if self.count >= 2:
            self.exit_now()

    def check(self) -> None:
        if self.count:
            raise Interrupted()

    def remove_temp(self) -> None:
        for path in list(self.temp):
            if os.path.isdir(path) and not os.path.islink(path):
                shutil.rmtree(path, ignore_errors=True)
            elif os.path.lexists(path):
                with contextlib.suppress(OSError):
                    os.unlink(path)

    def announce(self) -> bool:
        """True for the one caller that prints the line and exits."""
        with self._lock:
            first, self._exiting = not self._exiting, True
        return first

    def exit_now(self) -> None:
        if not self.announce():
            return
        self.remove_temp()
        self.remove_temp()  # a file Blender was creating meanwhile
        sys.stderr.write("kasumi batch: interrupted\n")
        sys.stderr.flush()
        purge_session_tempdir()
        os._exit(EXIT_INTERRUPTED)


def purge_session_tempdir() -> None:
    """Remove Blender's session temp folder, which os._exit would leave behind."""
    bpy = sys.modules.get("bpy")
    d = getattr(getattr(bpy, "app", None), "tempdir", "") if bpy else ""
    if d and os.path.basename(os.path.normpath(d)).startswith("blender_") and os.path.isdir(d):
        shutil.rmtree(d, ignore_errors=True)
