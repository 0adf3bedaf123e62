"""HTTP routes of field updates: the list, accept (activate), decline and rollback."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from fastapi import APIRouter, Depends

from appliance.errors import BadInputError
from appliance.updates.staging import Updates


def update_routes(updates: Updates, read: list[Any], require_write: Callable[..., str],
                  http_error: Callable[[int, str], Exception]) -> APIRouter:
    """The /updates routes (mounted under the API prefix by the app)."""
    router = APIRouter(tags=["updates"])

    def _queued(entry_id: int, who: str, what: Callable[[int, str], Any]) -> dict[str, Any]:
        try:
            entry = what(entry_id, who)
        except BadInputError as exc:
            raise http_error(404, exc.problem) from None
        return {"queued": True, "entry": entry.as_dict(), "who": who}

    @router.get("/updates", dependencies=read, summary="Design versions: pending, active, good, "
                "inactive, refused, with who accepted them")
    def listing() -> dict[str, Any]:
        return updates.listing()

    @router.post("/updates/{entry_id}/accept", status_code=202,
                 summary="Activate a pending (or any stored) design at the next safe point")
    def accept(entry_id: int, who: str = Depends(require_write)) -> dict[str, Any]:
        return _queued(entry_id, who, updates.accept)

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
