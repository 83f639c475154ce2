"""Pydantic models of the HTTP API (server <-> browser), kept apart from the bus messages."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field


class CommandResult(BaseModel):
    """The controller's reply to a command (``accepted`` true: it was queued)."""

    command: str
    accepted: bool
    reason: str = ""
    data: dict = Field(default_factory=dict)


class ModeBody(BaseModel):
    mode: Literal["kinematic", "adaptive"]


class TeleopBody(BaseModel):
    """Tip velocity [m/s] (3,) and optional angular velocity [rad/s] (3,); the controller caps both."""

    linear: list[float] = Field(min_length=3, max_length=3)
    angular: list[float] | None = Field(default=None, min_length=3, max_length=3)


class LeaseInfo(BaseModel):
    holder: str | None
    expires_in_s: float | None = None
    you: str | None = None


class LoginBody(BaseModel):
    token: str = Field(min_length=1, max_length=512)


class Me(BaseModel):
    name: str
    role: Literal["viewer", "operator", "admin"]
    lease: LeaseInfo


class TrajectoryOut(BaseModel):
    """A validated trajectory: ``id`` and ``preview``.

    The preview has ≤ 200 points, bbox [m], duration [s], max speed [m/s].
    """

    id: str
    name: str
    owner: str
    preview: dict
