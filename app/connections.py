"""Every connection bounded: a cap on open connections, a header timeout and a body read timeout.

uvicorn has neither a header timeout nor a cap that protects its file descriptors: 20,000
clients that each send half a request head hold 20,000 sockets until the process runs out of
descriptors (then nothing answers, and every failed ``accept`` logs a line). Here the h11
protocol (:class:`BoundedH11Protocol`) registers each connection with :class:`ConnectionLimits`:

* a connection waiting for a request (new, half-sent head, or idle keep-alive) is closed after
  ``header_timeout`` seconds; one sending a body is closed after ``read_timeout`` seconds without
  data;
* at ``cap`` open connections a new one closes the one that has waited longest for its request
  head (a slow or half-open client), so a new client is served; when every connection is busy
  with a request, the new one gets a 503 ``{"detail": ...}`` with ``Retry-After`` and is closed;
* a burst of such closes is logged twice: when it starts, and one summary when it is over.

:func:`raise_open_files_limit` lifts the soft descriptor limit to the hard one, and
:func:`connection_cap` keeps the cap below it with room for the database, files and the pool.
"""
from __future__ import annotations

import asyncio
import json
import logging
import resource
import socket
import time
from collections import OrderedDict

import uvicorn
from uvicorn.protocols.http.h11_impl import H11Protocol

log = logging.getLogger("armcal.connections")

RESERVED_FILES = 1024        # descriptors kept for the database, the pool, static files, the worker
QUIET_SECONDS = 5.0          # a burst is over when nothing was closed or refused this long
ACCEPT_BATCH = 64            # connections the event loop accepts per pass (uvicorn's ``backlog``)
KERNEL_BACKLOG = 4096        # connections the kernel queues for accept (at most net.core.somaxconn)


def raise_open_files_limit() -> int:
    """Lift the soft RLIMIT_NOFILE to the hard limit; returns the soft limit now in force."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    target = hard if hard != resource.RLIM_INFINITY else max(soft, 1 << 20)
    if soft != resource.RLIM_INFINITY and soft < target:
        try:
            resource.setrlimit(resource.RLIMIT_NOFILE, (target, hard))
            soft = target
        except (ValueError, OSError) as exc:
            log.warning("the open files limit stays at %d: %s", soft, exc)
    return soft


def connection_cap(wanted: int, open_files: int) -> int:
    """At most ``wanted`` connections, and few enough that the accepted ones, those accepted in
    one pass before the oldest are closed, and :data:`RESERVED_FILES` fit in ``open_files``."""
    return max(16, min(wanted, open_files - ACCEPT_BATCH - RESERVED_FILES))


def _busy_answer() -> bytes:
    body = json.dumps({"detail": "server: every connection is busy; retry shortly"}).encode()
    return (b"HTTP/1.1 503 Service Unavailable\r\ncontent-type: application/json\r\nretry-after: 1\r\n"
            b"connection: close\r\ncontent-length: " + str(len(body)).encode() + b"\r\n\r\n" + body)


class ConnectionLimits:
    """The server's open connections: waiting ones (no request in progress) oldest first, busy
    ones with the time of their last data; the timers run from a sweep once a second."""

    def __init__(self, cap: int, header_timeout: float, read_timeout: float):
        self.cap, self.header_timeout, self.read_timeout = cap, header_timeout, read_timeout
        self.waiting: OrderedDict[H11Protocol, float] = OrderedDict()
        self.busy: dict[H11Protocol, float] = {}
        self._sweeping = False
        self._burst: dict | None = None

    def __len__(self) -> int:
        return len(self.waiting) + len(self.busy)

    def admit(self, conn: H11Protocol, loop: asyncio.AbstractEventLoop) -> bool:
        """Register a new connection; False when it must be refused (every other one is busy)."""
        if not self._sweeping:
            self._sweeping = True
            loop.call_later(1.0, self._sweep, loop)
        if len(self) >= self.cap:
            if not self.waiting:
                self._note("refused")
                return False
            oldest, _ = self.waiting.popitem(last=False)
            oldest.transport.abort()
            self._note("closed")
        self.waiting[conn] = time.monotonic()
        return True

    def update(self, conn: H11Protocol) -> None:
        """After the protocol handled data or finished a response: waiting or busy now?"""
        if conn not in self.waiting and conn not in self.busy:
            return                                  # closed already
        busy = conn.cycle is not None and not conn.cycle.response_complete
        if busy and conn in self.waiting:
            del self.waiting[conn]
            self.busy[conn] = time.monotonic()
        elif not busy and conn in self.busy:
            del self.busy[conn]
            self.waiting[conn] = time.monotonic()

    def touch(self, conn: H11Protocol) -> None:
        if conn in self.busy:
            self.busy[conn] = time.monotonic()

    def remove(self, conn: H11Protocol) -> None:
        self.waiting.pop(conn, None)
        self.busy.pop(conn, None)

    def _note(self, what: str) -> None:
        now = time.monotonic()
        if self._burst is None:
            self._burst = {"start": now, "closed": 0, "refused": 0, "timed out": 0}
            log.warning("connections: %s (%d open, cap %d); closing the clients that wait longest for "
                        "their request first, refusing with 503 when all are busy (one summary follows)",
                        {"closed": "the cap is reached", "refused": "the cap is reached",
                         "timed out": "clients are too slow to send their request"}[what], len(self), self.cap)
        self._burst[what] += 1
        self._burst["last"] = now

    def _sweep(self, loop: asyncio.AbstractEventLoop) -> None:
        now = time.monotonic()
        while self.waiting:
            conn, since = next(iter(self.waiting.items()))
            if now - since < self.header_timeout:
                break
            del self.waiting[conn]
            conn.transport.abort()
            self._note("timed out")
        for conn, last in list(self.busy.items()):
            if conn.cycle is not None and conn.cycle.more_body and now - last > self.read_timeout:
                del self.busy[conn]
                conn.transport.abort()
                self._note("timed out")
        burst = self._burst
        if burst is not None and now - burst["last"] > QUIET_SECONDS:
            log.warning("connections: burst over after %.1f s: %d waiting clients closed at the cap, %d refused "
                        "with 503, %d timed out (header %g s, body %g s); %d open now",
                        burst["last"] - burst["start"], burst["closed"], burst["refused"], burst["timed out"],
                        self.header_timeout, self.read_timeout, len(self))
            self._burst = None
        loop.call_later(1.0, self._sweep, loop)


class BoundedH11Protocol(H11Protocol):
    """uvicorn's h11 protocol whose connections :class:`ConnectionLimits` bounds (see the module)."""

    limits: ConnectionLimits

    def connection_made(self, transport) -> None:  # noqa: ANN001 - asyncio's signature
        super().connection_made(transport)
        if not self.limits.admit(self, self.loop):
            transport.write(_busy_answer())
            transport.close()

    def data_received(self, data: bytes) -> None:
        self.limits.touch(self)
        super().data_received(data)

    def handle_events(self) -> None:
        super().handle_events()
        self.limits.update(self)

    def on_response_complete(self) -> None:
        super().on_response_complete()
        self.limits.update(self)

    def connection_lost(self, exc: Exception | None) -> None:
        self.limits.remove(self)
        super().connection_lost(exc)


def protocol_class(limits: ConnectionLimits) -> type[BoundedH11Protocol]:
    """The protocol class to give uvicorn (``http=``), bound to ``limits``."""
    return type("BoundedH11Protocol", (BoundedH11Protocol,), {"limits": limits})


class BoundedServer(uvicorn.Server):
    """uvicorn's server, its listening sockets with a long kernel queue (:data:`KERNEL_BACKLOG`)
    while the event loop accepts :data:`ACCEPT_BATCH` connections per pass (asyncio takes both
    from one ``backlog``): between passes it reads what the connections accepted so far sent, so
    a client that sends its request at once is busy (never closed at the cap) before hundreds
    more are accepted behind it."""

    async def startup(self, sockets=None) -> None:
        await super().startup(sockets)
        for server in getattr(self, "servers", []):
            for listening in server.sockets:
                with socket.fromfd(listening.fileno(), listening.family, listening.type) as dup:
                    dup.listen(KERNEL_BACKLOG)
