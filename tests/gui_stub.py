"""A stand-in for viser's GUI API, shared by the panel tests: it records every control a
panel adds (label -> handle, with slider ranges and dropdown options) and lets a test
play what viser does when a browser changes a control (:meth:`StubHandle.user_sets`)."""

from __future__ import annotations

import asyncio
import contextlib
import inspect
from types import SimpleNamespace


class StubHandle:
    def __init__(self, value=None, disabled=False):
        self.value, self.disabled, self.content, self.data = value, disabled, "", None
        self.visible = True
        self.options: tuple = ()
        self.cbs = []

    def on_update(self, cb):
        self.cbs.append(cb)

    on_click = on_upload = on_update

    def user_sets(self, value, client):
        """What viser does when a browser changes the control (a coroutine callback is
        awaited, on viser's loop; a plain one runs in viser's thread pool)."""
        self.value = value
        for cb in self.cbs:
            ev = SimpleNamespace(client=client, target=self)
            if inspect.iscoroutinefunction(cb):
                asyncio.run(cb(ev))
            else:
                cb(ev)


class StubForm(contextlib.nullcontext):
    """viser's form: a context whose submit callbacks are kept."""

    def __init__(self):
        super().__init__()
        self.cbs = []

    def __enter__(self):
        return self

    def on_submit(self, cb):
        self.cbs.append(cb)


class StubGui:
    def __init__(self):
        self.by_label: dict[str, StubHandle] = {}
        self.ranges: dict[str, tuple[float, float]] = {}

    def _add(self, label, value=None, disabled=False):
        h = StubHandle(value, disabled)
        self.by_label[label] = h
        return h

    def add_markdown(self, content):
        return self._add(f"md{len(self.by_label)}", content)

    def add_folder(self, label):
        return contextlib.nullcontext()

    def add_text(self, label, initial_value=""):
        return self._add(label, initial_value)

    def add_button(self, label, disabled=False, color=None):
        return self._add(label, False, disabled)

    def add_dropdown(self, label, options, initial_value=None, disabled=False):
        h = self._add(label, initial_value, disabled)
        h.options = tuple(options)
        return h

    def add_checkbox(self, label, initial_value=False, disabled=False):
        return self._add(label, initial_value, disabled)

    def add_slider(self, label, min, max, step, initial_value, disabled=False):
        self.ranges[label] = (min, max)
        return self._add(label, initial_value, disabled)

    def add_upload_button(self, label, disabled=False, mime_type="*/*"):
        return self._add(label, None, disabled)

    def add_uplot(self, **kw):
        return self._add(f"plot{len(self.by_label)}")

    def add_image(self, image, **kw):
        return self._add(f"image{len(self.by_label)}", image)

    def add_html(self, content, visible=True):
        h = self._add(f"html{len(self.by_label)}", content)
        h.content, h.visible = content, visible
        return h

    def add_form(self, label):
        return StubForm()
