"""Token auth for every route: ``Authorization: Bearer <TOKEN>`` or ``?token=`` (browsers).

Two roles: the write token may do anything; the read token (optional) may only read. A
missing or wrong token is 401, a read token on a write route 403; neither says which tokens
exist. Comparisons are constant-time.
"""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import Depends, HTTPException, Request, WebSocket

from gcs.server.settings import Settings


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def _presented(authorization: str | None, query_token: str | None) -> str | None:
    if authorization and authorization.lower().startswith("bearer "):
        return authorization[7:].strip()
    return query_token


def role_of(settings: Settings, token: str | None) -> str | None:
    """``write``, ``read`` or None for a presented token."""
    if not token:
        return None
    if hmac.compare_digest(token.encode(), settings.token.encode()):
        return "write"
    if settings.read_token and hmac.compare_digest(token.encode(), settings.read_token.encode()):
        return "read"
    return None


def _role(request: Request) -> str:
    s: Settings = request.app.state.settings
    role = role_of(s, _presented(request.headers.get("authorization"),
                                 request.query_params.get("token")))
    if role is None:
        raise HTTPException(401, "a valid token is required (Authorization: Bearer <TOKEN> "
                            "or ?token=)", headers={"WWW-Authenticate": "Bearer"})
    return role


def require_read(request: Request) -> str:
    return _role(request)


def require_write(request: Request) -> str:
    role = _role(request)
    if role != "write":
        raise HTTPException(403, "this token may only read")
    return role


def websocket_role(ws: WebSocket) -> str | None:
    s: Settings = ws.app.state.settings
    return role_of(s, _presented(ws.headers.get("authorization"), ws.query_params.get("token")))


Reader = Annotated[str, Depends(require_read)]
Writer = Annotated[str, Depends(require_write)]
