"""HTTP routes of field updates: the list, accept (activate), decline and rollback."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from fastapi import APIRouter, Depends

from appliance.errors import BadInputError
from appliance.updates.errors import DowngradeRefused
from appliance.updates.staging import Updates


def update_routes(updates: Updates, read: list[Any], require_write: Callable[..., str],
                  http_error: Callable[[int, str], Exception]) -> APIRouter:
    """The /updates routes (mounted under the API prefix by the app)."""
    router = APIRouter(tags=["updates"])

    @router.get("/updates", dependencies=read, summary="Design versions: pending, active, good, "
                "inactive, refused, with who accepted them")
    def listing() -> dict[str, Any]:
        return updates.listing()

    @router.post("/updates/{entry_id}/accept", status_code=202,
                 summary="Activate a pending (or any stored) design or software at the next "
                 "safe point; software below the floor needs ?downgrade=<its version>")
    def accept(entry_id: int, who: str = Depends(require_write),
               downgrade: str | None = None) -> dict[str, Any]:
        try:
            entry = updates.accept(entry_id, who, downgrade)
        except DowngradeRefused as exc:
            raise http_error(409, exc.problem) from None
        except BadInputError as exc:
            raise http_error(404, exc.problem) from None
        return {"queued": True, "entry": entry.as_dict(), "who": who, "downgrade": downgrade}

    @router.post("/updates/{entry_id}/decline", summary="Turn a pending design down")
    def decline(entry_id: int, who: str = Depends(require_write)) -> dict[str, Any]:
        try:
            entry = updates.decline(entry_id, who)
        except BadInputError as exc:
            raise http_error(404, exc.problem) from None
        return {"declined": True, "entry": entry.as_dict()}

    @router.post("/updates/rollback", status_code=202,
                 summary="Go back to the design in force before the current one")
    def rollback(who: str = Depends(require_write)) -> dict[str, Any]:
        try:
            entry = updates.rollback(who)
        except BadInputError as exc:
            raise http_error(409, exc.problem) from None
        return {"queued": True, "entry": entry.as_dict(), "who": who}

    return router
