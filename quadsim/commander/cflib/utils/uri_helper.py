"""cflib.utils.uri_helper: the URI from the CFLIB_URI environment variable, as cflib reads it."""

from __future__ import annotations

import os


def uri_from_env(env: str = "CFLIB_URI", default: str = "radio://0/80/2M/E7E7E7E7E7") -> str:
    return os.environ.get(env, default)


def address_from_env(env: str = "CFLIB_URI", default: int = 0xE7E7E7E7E7) -> int:
    uri = os.environ.get(env)
    return int(uri.rsplit("/", 1)[-1], 16) if uri else default
