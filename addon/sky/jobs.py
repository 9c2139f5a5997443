"""
Long estimates in a worker thread, with progress and Esc
========================================================

The core is pure numpy and touches no Blender data, so an operator can run
it in a worker thread and stay responsive:

- :class:`Job`: ``work(progress, cancelled)`` in a thread. :meth:`Job.cancel`
  (Esc) makes the next ``progress`` call raise :class:`Cancelled`, so the
  work stops between the core's stages (``cancelled()`` is there for work that
  polls, such as a sequence between photos). Nothing the work returns is
  applied to the scene by the job: the operator applies it once the job is
  done, and not at all after Esc, so a cancelled job leaves everything as it
  was.
- :class:`SteppedJob`: the same interface for work that reads or changes
  Blender data (Set Up, Match the Lighting), which must stay on the main
  thread: a generator run one step per timer tick. It yields
  ``(fraction, message)`` between steps and changes Blender data only after its
  last yield, so a cancel (between steps) leaves everything as it was.
- :class:`ModalJobOperator`: the modal half every such operator shares
  (timer, progress bar, status text, Esc), calling the operator's
  ``job_finished(context, result)`` with the result.
- :func:`progress_bar`: the one way Kasumi drives the window manager's
  progress bar (:func:`record_progress` lets a test see every call).

- :func:`run_in_foreground`: the same work synchronously (background runs:
  batch, tests), with the progress bar and the same one-line reports.
- :func:`sidebar_words`: a core message in the sidebar's words (each
  command-line flag of the option schema becomes the field's label), the
  text of every report these operators make.
- :func:`refuse_linked`: a scene linked from a library is refused before
  anything changes (what Kasumi stored there would be lost on reload).

Public: :class:`Job`, :class:`SteppedJob`, :class:`Cancelled`, :class:`ModalJobOperator`,
:func:`progress_bar`, :func:`record_progress`,
:func:`one_line`, :func:`report_line`, :func:`refuse_linked`, :func:`sidebar_words`,
:func:`status_text`, :func:`run_in_foreground`.
"""

from __future__ import annotations

import contextlib
import re
import threading
from collections.abc import Generator, Iterator
from typing import TYPE_CHECKING, Any

# one_line: the one formatter of every interface (re-exported for the operators)
from ...core.errors import KasumiError, one_line
from ..compat import run_steps

__all__ = [
    "Cancelled",
    "Job",
    "ModalJobOperator",
    "SteppedJob",
    "SteppedJobOperator",
    "one_line",
    "progress_bar",
    "record_progress",
    "refuse_linked",
    "report_line",
    "run_in_foreground",
    "sidebar_words",
    "status_text",
]

_FILE_FLAGS = {"--sky": "Sky Photo", "--background": "Background Photo"}
"""The batch's file flags (not schema options) and the sidebar fields that hold them."""


def _labels() -> dict:
    """Every command-line flag of the option schema -> the label of its ``scene.kasumi`` field."""
    import bpy

    from ...core import options as O

    rna = (
        bpy.types.Scene.bl_rna.properties["kasumi"].fixed_type.properties if hasattr(bpy.types.Scene, "kasumi") else {}
    )
    out = dict(_FILE_FLAGS)
    for opt in O.OPTIONS:
        prop = rna.get(opt.prop or opt.key) if rna else None
        label = prop.name if prop is not None else (opt.label or opt.key.replace("_", " ").title())
        out.update({flag: label for flag in opt.flags})
    return out


def sidebar_words(text: str) -> str:
    """``text`` with each command-line flag replaced by its sidebar label: the core's refusal, as the batch
    gives it, in the words of the panel (``--tilt 95: ...`` -> ``Tilt 95: ...``)."""
    labels = _labels()
    pattern = "|".join(re.escape(f) for f in sorted(labels, key=len, reverse=True))
    return re.sub(rf"(?<![\w-])(?:{pattern})(?![\w-])", lambda m: labels[m.group(0)], str(text))


def report_line(exc: BaseException) -> str:
    """The one line an operator reports for ``exc``: :func:`one_line` in :func:`sidebar_words`."""
    return sidebar_words(one_line(exc))


def refuse_linked(scene, what: str = "Kasumi's changes") -> None:
    """Raise KasumiInputError when ``scene`` is linked from a library (nothing changed yet)."""
    from ...core.errors import KasumiInputError

    lib = getattr(scene, "library", None)
    if lib is not None:
        raise KasumiInputError(
            f"scene {scene.name!r} is linked from {lib.filepath!r}: {what} would be lost on reload; make it "
            "local first (Make Local in the Outliner's right-click menu)"
        )


class Cancelled(Exception):
    """Raised inside the worker (by ``progress``) once Esc was pressed."""


def status_text(context, text) -> None:
    """Show (or with None clear) a line in the window's status bar, where there is one."""
    ws = getattr(context, "workspace", None)
    if ws is not None:
        with contextlib.suppress(AttributeError, RuntimeError, TypeError):
            ws.status_text_set(text)


_recorders: list[list[tuple[str, float]]] = []


def progress_bar(wm, stage: str, fraction: float = 0.0) -> None:
    """The status bar's progress: ``stage`` "begin", "update" (``fraction`` of the work done, 0-1) or "end".

    Every progress bar Kasumi shows goes through here (:func:`record_progress` records the calls)."""
    if stage == "begin":
        wm.progress_begin(0, 100)
    elif stage == "end":
        wm.progress_end()
    else:
        wm.progress_update(int(100 * min(max(float(fraction), 0.0), 1.0)))
    for calls in _recorders:
        calls.append((stage, float(fraction)))


@contextlib.contextmanager
def record_progress() -> Iterator[list[tuple[str, float]]]:
    """``with record_progress() as calls``: every :func:`progress_bar` call meanwhile, as (stage, fraction)."""
    calls: list[tuple[str, float]] = []
    _recorders.append(calls)
    try:
        yield calls
    finally:
        _recorders.remove(calls)


def run_in_foreground(op, context, work, failure: str):
    """``work(progress)`` now, with the progress bar: ``(True, result)``, or ``(False, {'CANCELLED'})`` after an
    error report (a KasumiError's own line; anything else as ``failure: ...``, never a traceback)."""
    from ...core.errors import KasumiError

    wm = context.window_manager
    progress_bar(wm, "begin")
    try:
        return True, work(lambda fraction, message="": progress_bar(wm, "update", fraction))
    except KasumiError as exc:
        op.report({"ERROR"}, report_line(exc))
    except Exception as exc:
        op.report({"ERROR"}, f"{failure}: {one_line(exc)}")
    finally:
        progress_bar(wm, "end")
    return False, {"CANCELLED"}


class Job:
    """``work(progress, cancelled)`` in a daemon thread; its result or its one-line error afterwards."""

    def __init__(self, work, failure: str = "estimation failed"):
        self.work, self.failure = work, failure
        self.fraction, self.message = 0.0, "starting"
        self.result: Any = None
        self.error: KasumiError | None = None
        self.cancel_requested = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def progress(self, fraction, message="") -> None:
        if self.cancel_requested.is_set():
            raise Cancelled
        self.fraction, self.message = float(fraction), str(message)

    def cancelled(self) -> bool:
        return self.cancel_requested.is_set()

    def _run(self) -> None:
        from ...core.errors import KasumiError, KasumiInputError

        try:
            self.progress(0.0, "starting")
            self.result = self.work(self.progress, self.cancelled)
        except Cancelled:
            self.result = None
        except KasumiError as exc:
            self.error = exc
        except Exception as exc:
            self.error = KasumiInputError(f"{self.failure}: {one_line(exc)}")

    def start(self) -> Job:
        self.thread.start()
        return self

    def step(self) -> None:
        """Nothing: the thread runs by itself (:meth:`SteppedJob.step` runs one step)."""

    def cancel(self) -> None:
        self.cancel_requested.set()

    def done(self) -> bool:
        return not self.thread.is_alive()


class SteppedJob:
    """:class:`Job`'s interface for work on Blender's main thread: ``steps`` (a generator yielding
    ``(fraction, message)``, returning the result) advanced by :meth:`step`, one step per timer tick.

    The generator reads what it needs and computes between its yields, and changes Blender data only after
    the last one (it may tidy up what it made in a ``finally``): :meth:`cancel` closes it at its next yield,
    so a cancelled job changes nothing. ``cancelled()`` is True only when the cancel stopped the work."""

    def __init__(self, steps: Generator[tuple[float, str], None, Any], failure: str = "failed"):
        self._steps, self.failure = steps, failure
        self.fraction, self.message = 0.0, "starting"
        self.result: Any = None
        self.error: KasumiError | None = None
        self._cancel = self._stopped = self._done = False

    def start(self) -> SteppedJob:
        return self

    def step(self) -> None:
        """Run the next step (or stop the work when a cancel came first)."""
        from ...core.errors import KasumiInputError

        if self._done:
            return
        if self._cancel:
            self._steps.close()
            self._stopped = self._done = True
            return
        try:
            fraction, message = next(self._steps)
        except StopIteration as stop:
            self.result, self._done = stop.value, True
        except KasumiError as exc:
            self.error, self._done = exc, True
        except Exception as exc:
            self.error, self._done = KasumiInputError(f"{self.failure}: {one_line(exc)}"), True
        else:
            self.fraction, self.message = float(fraction), str(message)

    def cancel(self) -> None:
        self._cancel = True

    def cancelled(self) -> bool:
        return self._stopped

    def done(self) -> bool:
        return self._done


class ModalJobOperator:
    """Mixin of the operators that run a :class:`Job`: ``start_job`` in ``invoke``, then ``modal`` until done.

    The operator defines ``job_finished(context, result) -> set`` (apply the
    result and report) and ``job_title`` (the status bar's words).
    """

    job_title = "working"
    cancelled_report = "cancelled; nothing changed"
    _job = None
    _timer = None

    if TYPE_CHECKING:  # what the operator class brings (bpy.types.Operator and the operator itself)

        def report(self, type: set[str], message: str) -> None: ...

        def job_finished(self, context: Any, result: Any) -> set[str]: ...

    def start_job(self, context, job: Job | SteppedJob) -> set:
        self._job = job.start()
        wm = context.window_manager
        progress_bar(wm, "begin")
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.modal_handler_add(self)
        status_text(context, f"Kasumi: {self.job_title}… (Esc cancels)")
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        job = self._job
        if job is None:  # no job started (modal without start_job)
            return {"CANCELLED"}
        if event.type == "ESC" and event.value == "PRESS":
            job.cancel()
        elif event.type != "TIMER":
            return {"PASS_THROUGH"}
        job.step()  # a SteppedJob's next step; a thread's Job runs by itself
        progress_bar(context.window_manager, "update", job.fraction)
        status_text(context, f"Kasumi: {job.message} ({100 * job.fraction:.0f}%; Esc cancels)")
        if not job.done():
            return {"RUNNING_MODAL"}
        return self.end_job(context, job)

    def end_job(self, context, job: Job | SteppedJob) -> set:
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        progress_bar(wm, "end")
        status_text(context, None)
        if job.cancelled():  # Esc: nothing applied, even when the worker had just finished
            self.report({"WARNING"}, self.cancelled_report)
            return {"CANCELLED"}
        if job.error is not None:
            self.report({"ERROR"}, report_line(job.error))
            return {"CANCELLED"}
        return self.job_finished(context, job.result)


class SteppedJobOperator(ModalJobOperator):
    """A :class:`ModalJobOperator` whose work is a :class:`SteppedJob`: the operator defines ``job_steps(scene)``
    (the generator) and ``job_failure`` (the words before an unexpected error). ``invoke`` runs it as a modal job
    that Esc cancels; ``execute`` (scripts, ``--background``, no window) runs it at once with the progress bar."""

    job_failure = "failed"

    if TYPE_CHECKING:

        @staticmethod
        def job_steps(scene: Any) -> Generator[tuple[float, str], None, Any]: ...

    @classmethod
    def stepped_job(cls, scene: Any) -> SteppedJob:
        """The operator's work on ``scene`` as a :class:`SteppedJob` (what ``invoke`` starts)."""
        return SteppedJob(cls.job_steps(scene), failure=cls.job_failure)

    def execute(self, context):
        ok, res = run_in_foreground(
            self, context, lambda progress: run_steps(self.job_steps(context.scene), progress), self.job_failure
        )
        return self.job_finished(context, res) if ok else res

    def invoke(self, context, event):
        import bpy

        if bpy.app.background or context.window is None:
            return self.execute(context)
        return self.start_job(context, self.stepped_job(context.scene))
