"""The request_ids of admitted commands, per client: a replayed command is recognised.

``SeenRequests(max_clients, per_client, ttl_s)`` remembers, per client id, the request_ids of
the commands admitted (daemon.service.command_gate), at most ``per_client`` per client and
``max_clients`` clients (least recently heard from forgotten first), each for ``ttl_s`` (on
the gate's monotonic clock): ``daemon.config.CommandLimits.request_ids_per_client``,
``max_clients``, ``request_id_ttl_s``. A command without a request_id is never a duplicate.
Not thread-safe: the gate calls it under its lock.
"""

from __future__ import annotations

from collections import OrderedDict


class SeenRequests:
    """See the module docstring."""

    def __init__(self, max_clients: int, per_client: int, ttl_s: float) -> None:
        self.max_clients = max_clients
        self.per_client = per_client
        self.ttl_s = ttl_s
        self._by_client: OrderedDict[str, OrderedDict[str, float]] = OrderedDict()

    def first(self, client_id: str, request_id: str | None, now_s: float) -> bool:
        """True (and remembered) when ``request_id`` is new for ``client_id`` at ``now_s``;
        False for a replay within ``ttl_s``."""
        if request_id is None:
            return True
        ids = self._by_client.get(client_id)
        if ids is None:
            ids = self._by_client[client_id] = OrderedDict()
            while len(self._by_client) > self.max_clients:
                self._by_client.popitem(last=False)
        else:
            self._by_client.move_to_end(client_id)
        while ids:  # oldest first: the expired ones go
            oldest_s = next(iter(ids.values()))
            if now_s - oldest_s <= self.ttl_s:
                break
            ids.popitem(last=False)
        if request_id in ids:
            return False
        ids[request_id] = now_s
        while len(ids) > self.per_client:
            ids.popitem(last=False)
        return True

    def forget(self, client_id: str, request_id: str | None) -> None:
        """``request_id`` never ran (refused busy): the client may send it again."""
        ids = self._by_client.get(client_id)
        if ids is not None and request_id is not None:
            ids.pop(request_id, None)

    def __len__(self) -> int:
        return sum(len(ids) for ids in self._by_client.values())


__all__ = ["SeenRequests"]
