"""FastAPI dependencies: the settings, the simulation core and the live-lab manager of this app."""

from __future__ import annotations

from fastapi import Request

from app.settings import Settings


def get_app_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_engine(request: Request):
    return request.app.state.engine


def get_progress(request: Request):
    """The answers' store (:class:`app.progress.Progress`)."""
    return request.app.state.progress


def get_lab_manager(request: Request):
    return request.app.state.labs
