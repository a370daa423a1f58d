"""The panels of a lab view (app/live/view.py): each builds its widgets from the shared
:class:`~app.live.panels.context.ViewContext` and sends what changed at a frame; what needs no viser is
pure functions beside it. A panel imports the context and other panels, never app/live/view.py."""
