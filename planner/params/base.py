"""The base of every parameter model: pydantic, validated, immutable (``frozen``) and strict
(``extra="forbid"``: a misspelt key in a config file is an error that names it)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict

__all__: list[str] = []


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
