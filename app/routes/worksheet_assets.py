"""Files beside the worksheets: an image, PDF or data file of the labs folder, served at ``/worksheet/<path>``
(the route is app/routes/worksheets.py's last) and ``/labs/<name>`` (app/routes/pages.py)."""

from __future__ import annotations

from fastapi.responses import Response

from app.labs import labs_folder


def asset_response(settings, rel: str) -> Response:
    """An image, PDF or data file of the labs folder (:mod:`maglev.labs.assets`), or 404: never a
    worksheet's source, a hidden file, or anything out of the folder."""
    from fastapi.responses import FileResponse

    from maglev.labs.assets import ASSET_TYPES, SVG_CSP, asset_file

    folder = labs_folder(settings)
    f = asset_file(folder, rel) if folder is not None else None
    if f is None:
        return Response("not found", status_code=404, media_type="text/plain")
    headers = {"Cache-Control": "no-cache"}
    if f.suffix.lower() == ".svg":
        headers["Content-Security-Policy"] = SVG_CSP
    return FileResponse(f, media_type=ASSET_TYPES[f.suffix.lower()], headers=headers)
