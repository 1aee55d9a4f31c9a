"""The access layer's one error: a directory, socket or secret file that may not be used, with the reason."""

from __future__ import annotations


class AccessError(Exception):
    """Raised before anything is served: the message names the path and what is wrong with it."""
