"""The window-manager side of a modal operator, faked for the ``*_checks.py`` that drive a Kasumi job through
``modal()`` in a windowless bpy: a timer or key event, a window manager that records what the operator asked of
it, and the context that carries both (no bpy import, so pytest may collect this file)."""

__all__ = ["Context", "Event", "WindowManager"]


class Event:
    def __init__(self, kind, value="PRESS"):
        self.type, self.value = kind, value


class WindowManager:
    """Records the timer removal, every progress value and the progress bar's end, in order (``calls``)."""

    def __init__(self):
        self.calls = []

    def event_timer_remove(self, timer):
        self.calls.append("timer removed")

    def progress_update(self, value):
        self.calls.append(value)

    def progress_end(self):
        self.calls.append("end")


class Context:
    def __init__(self, scene):
        self.scene, self.window_manager, self.workspace = scene, WindowManager(), None
