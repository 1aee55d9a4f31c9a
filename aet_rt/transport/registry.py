"""Which links are open right now, so tests can fail on a leak (pymodbus ``is_dirty()`` is the model)."""

from __future__ import annotations

import contextlib
from typing import Protocol


class Resource(Protocol):
    """Anything the registry tracks: an open link or a listening server."""

    @property
    def name(self) -> str: ...

    def abort(self) -> None: ...


_OPEN: dict[int, Resource] = {}


def register(resource: Resource) -> None:
    _OPEN[id(resource)] = resource


def unregister(resource: Resource) -> None:
    _OPEN.pop(id(resource), None)


def open_links() -> list[Resource]:
    """Every link and listener opened and not yet closed, oldest first."""
    return list(_OPEN.values())


def abort_one(resource: Resource) -> None:
    """Abort and forget one resource, best effort: its loop may already be closed."""
    with contextlib.suppress(RuntimeError):  # "Event loop is closed": the transport's finaliser releases the fd
        resource.abort()
    unregister(resource)


def abort_all() -> list[str]:
    """Abort every open resource (cleanup after a leak); returns their names."""
    names = []
    for resource in open_links():
        names.append(resource.name)
        abort_one(resource)
    return names
