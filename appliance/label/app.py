"""The labelling page's HTTP interface (FastAPI; the same stack as the status page)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from appliance.label.session import LabelSession

STATIC = Path(__file__).parent / "static"


def create_label_app(session: LabelSession) -> Any:
    """The page, the frames (overlaid JPEG), the design image and the labels API."""
    from fastapi import Body, FastAPI, HTTPException, Response
    from fastapi.responses import FileResponse
    from fastapi.staticfiles import StaticFiles

    app = FastAPI(title="Framewright labelling", docs_url=None, redoc_url=None)
    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    @app.get("/", include_in_schema=False)
    def index() -> FileResponse:
        return FileResponse(STATIC / "index.html")

    @app.get("/api/session")
    def summary() -> dict[str, Any]:
        return session.summary()

    @app.get("/frame/{number}.jpg")
    def frame(number: int) -> Response:
        image = session.images.get(number)
        if image is None:
            raise HTTPException(404, f"no frame {number}")
        return Response(image, media_type="image/jpeg")

    @app.get("/design.png")
    def design() -> Response:
        return Response(session.design_png, media_type="image/png")

    @app.put("/api/labels/{number}")
    def put_labels(number: int, marks: dict[str, str] = Body(...)) -> dict[str, Any]:  # noqa: B008
        try:
            saved = session.set(number, marks)
        except ValueError as exc:
            raise HTTPException(422, str(exc)) from None
        return {"frame": number, "labels": saved, "saved": str(session.labels_path)}

    return app
