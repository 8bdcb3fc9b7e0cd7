"""The viewer's panel: the controls beside the shape, and the notices of a weights computation.

The panel only shows choices and reports them: each control calls back the
action it names, and the viewer (:class:`bbweights.viz.viewer.Viewer`) does
the work, so that the same actions are methods of the viewer too.
"""
from __future__ import annotations

from typing import Callable, Sequence

from .viewer_deform import SKINNING

__all__ = ["Panel", "ComputeNotice"]


class Panel:
    """The page's controls: weight shown, weight method, skinning type, follow, opacity, reset.

    Parameters
    ----------
    server : viser.ViserServer
    summary : str
        The panel's first line (markdown).
    handle_names : sequence of str
        The weight columns' names, in column order.
    handle : int
        The column shown first.
    methods : sequence of str
        The method list's entries.
    method : str
        Its first choice.
    skinning : str
        The first skinning type (a key of :data:`~bbweights.viz.viewer_deform.SKINNING`).
    on_handle : callable(int)
        Called with the column picked in the weight list.
    on_method : callable(str)
        Called with the method picked.
    on_skinning : callable(str)
        Called with the skinning type picked (a key of SKINNING).
    on_opacity : callable(float)
    on_reset : callable()

    Attributes
    ----------
    weight, method, skinning, follow, opacity, reset
        The viser controls.
    """

    def __init__(self, server, summary: str, handle_names: Sequence[str], handle: int, methods: Sequence[str],
                 method: str, skinning: str, on_handle: Callable[[int], None], on_method: Callable[[str], None],
                 on_skinning: Callable[[str], None], on_opacity: Callable[[float], None],
                 on_reset: Callable[[], None]):
        gui = server.gui
        gui.configure_theme(control_width="medium", show_share_button=False)
        gui.main_panel.dock_right()  # beside the shape, not over it
        gui.add_markdown(summary)
        self.handle_names = list(handle_names)
        self.methods = tuple(methods)
        self.weight = gui.add_dropdown("Weight", self.handle_names, initial_value=self.handle_names[handle])
        self.method = gui.add_dropdown("Method", list(self.methods), initial_value=method)
        self.skinning = gui.add_dropdown("Skinning", list(SKINNING.values()), initial_value=SKINNING[skinning])
        self.follow = gui.add_checkbox("Show the dragged handle", initial_value=True,
                                       hint="Colour by the weight of the handle being dragged")
        self.opacity = gui.add_slider("Opacity", min=0.1, max=1.0, step=0.05, initial_value=1.0)
        self.reset = gui.add_button("Reset pose")
        self.weight.on_update(lambda event: on_handle(self.handle_names.index(self.weight.value)))
        self.method.on_update(lambda event: on_method(self.method.value))
        self.skinning.on_update(lambda event: on_skinning(
            next(k for k, v in SKINNING.items() if v == self.skinning.value)))
        self.opacity.on_update(lambda event: on_opacity(float(self.opacity.value)))
        self.reset.on_click(lambda event: on_reset())


class ComputeNotice:
    """A notification on every connected page while weights are computed: progress, then done or failed."""

    def __init__(self, server, method: str, detail: str):
        self.method = method
        self._notes = [c.add_notification(f"Computing {method} weights", detail, loading=True,
                                          with_close_button=False)
                       for c in server.get_clients().values()]

    def progress(self, done: int, total: int, message: str = "") -> None:
        """Show a progress report (a :data:`~bbweights.methods.registry.Progress` callback)."""
        for n in self._notes:
            n.body = f"{done}/{total} {message}".strip()

    def ready(self) -> None:
        for n in self._notes:
            n.title, n.body, n.loading = f"{self.method} weights ready", "", False
            n.with_close_button, n.auto_close_seconds = True, 3.0

    def failed(self, exc: Exception) -> None:
        for n in self._notes:
            n.title, n.body, n.loading, n.color = f"{self.method} failed", str(exc), False, "red"
            n.with_close_button = True
