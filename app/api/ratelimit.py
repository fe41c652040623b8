"""Per-key rate limit on the hot routes: a token bucket per presented API key.

Only /compensate, /compensate/batch and the 840D exchange are limited: they are what a
controller's HMI calls in a loop, and a runaway loop on one cell must not starve the others.
Each key gets a bucket of ``burst`` tokens refilled at ``rate_per_s``; a request takes one
token or is answered 429 (problem+json) with ``Retry-After`` (whole seconds, rounded up).

A batch counts its items: a route sets ``request.state.rate_limit_items`` (n poses), and once
it has answered, the key is charged ``ceil(n / batch_items_per_token) - 1`` more tokens (the
one it was let in with is the first). The charge may take the bucket below zero: the batch is
answered whole (it was admitted), and the key waits for the refill before its next request.
A token is about one single /compensate's service time, so ``batch_items_per_token`` (50 by
default) makes a batch cost roughly what its frames cost the server.

Without Redis the limiter is **in process**: with several replicas (or uvicorn workers) each
one counts its own requests, so a key may send up to ``replicas x rate_per_s`` in total. With
``ROBOPCS_RATE_LIMIT_REDIS_URL`` set, :class:`SharedLimiter` counts in Redis with the ``limits``
library (a moving window of ``burst`` requests per ``ceil(burst / rate_per_s)`` seconds: the
same burst, a sustained rate of at most ``rate_per_s``), so the limit holds across replicas.
It is opt-in: by default the /compensate path stays free of Redis and the database
(docs/design.md). When set, it puts one Redis round trip (async, on the event loop) on each
limited request; if Redis fails or is slower than its socket timeout, the request is counted
by the in-process bucket instead and Redis is left alone for :data:`REDIS_RETRY_S` (a Redis
outage never blocks /compensate).

Buckets are keyed by the SHA-256 of the presented key (the form keys are stored in), checked
before authentication so a limited key costs no key lookup; a request without a key passes
through (its route answers 401). The table of buckets is a bounded LRU, so a flood of made-up
keys cannot grow memory: evicting a bucket only hands that key a fresh burst.
"""

from __future__ import annotations

import hashlib
import logging
import math
import re
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from fastapi import FastAPI
from starlette.types import ASGIApp, Receive, Scope, Send

from app.api.errors import PROBLEM_JSON, problem_response

# /api/v1/robots/{robot_id}/compensate[/batch] and /api/v1/pcs/840d/{robot_id}/exchange
LIMITED_PATHS = re.compile(
    r"^/api/v1/(robots/[^/]+/compensate(/batch)?|pcs/840d/[^/]+/exchange)/?$"
)
MAX_BUCKETS = 10_000


@dataclass
class Decision:
    allowed: bool
    retry_after_s: float  # 0 when allowed: time until one token is available otherwise
    remaining: int


class TokenBuckets:
    """Token buckets by key; thread-safe. ``clock`` is injectable for tests."""

    def __init__(
        self,
        rate_per_s: float,
        burst: int,
        *,
        max_keys: int = MAX_BUCKETS,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if rate_per_s <= 0 or burst < 1:
            raise ValueError("rate_per_s must be > 0 and burst >= 1")
        self.rate_per_s = float(rate_per_s)
        self.burst = int(burst)
        self.max_keys = max_keys
        self._clock = clock
        self._lock = threading.Lock()
        self._buckets: OrderedDict[str, tuple[float, float]] = OrderedDict()  # tokens, at

    def take(self, key: str) -> Decision:
        """One token for a request: allowed while the bucket holds at least one."""
        now = self._clock()
        with self._lock:
            tokens = self._refilled(key, now)
            if tokens >= 1.0:
                tokens -= 1.0
                decision = Decision(True, 0.0, int(tokens))
            else:
                decision = Decision(False, (1.0 - tokens) / self.rate_per_s, 0)
            self._store(key, tokens, now)
        return decision

    def charge(self, key: str, tokens: float) -> None:
        """Take ``tokens`` more from an admitted request (a batch's items), below zero if
        need be: the key's next request waits until the bucket is back above one."""
        now = self._clock()
        with self._lock:
            self._store(key, self._refilled(key, now) - tokens, now)

    def _refilled(self, key: str, now: float) -> float:
        tokens, at = self._buckets.pop(key, (float(self.burst), now))
        return min(float(self.burst), tokens + (now - at) * self.rate_per_s)

    def _store(self, key: str, tokens: float, now: float) -> None:
        self._buckets[key] = (tokens, now)
        while len(self._buckets) > self.max_keys:
            self._buckets.popitem(last=False)


REDIS_RETRY_S = 5.0
"""After a Redis failure, the in-process bucket decides alone for this long."""
REDIS_TIMEOUT_S = 0.1
"""Socket timeout of the rate limit's Redis calls (a connect gets 2.5 x this)."""

log = logging.getLogger("robopcs.ratelimit")


class SharedLimiter:
    """The per-key limit counted in Redis (``limits``' moving window), shared by every replica
    configured with the same URL and namespace; ``fallback`` decides while Redis is away."""

    def __init__(
        self, url: str, rate_per_s: float, burst: int, *, namespace: str, fallback: TokenBuckets
    ) -> None:
        from limits import RateLimitItemPerSecond
        from limits.aio.storage import RedisStorage
        from limits.aio.strategies import MovingWindowRateLimiter

        self.rate_per_s, self.burst = fallback.rate_per_s, fallback.burst
        self.fallback = fallback
        window_s = max(1, math.ceil(burst / rate_per_s))
        self.item = RateLimitItemPerSecond(burst, window_s)
        self.storage = RedisStorage(
            "async+" + url,
            implementation="redispy",
            key_prefix=f"{namespace}:ratelimit",
            wrap_exceptions=True,
            socket_timeout=REDIS_TIMEOUT_S,
            socket_connect_timeout=2.5 * REDIS_TIMEOUT_S,
        )
        self.limiter = MovingWindowRateLimiter(self.storage)
        self._skip_until = 0.0

    async def take(self, key: str) -> Decision:
        if time.monotonic() < self._skip_until:
            return self.fallback.take(key)
        try:
            if await self.limiter.hit(self.item, key):
                return Decision(True, 0.0, 0)
            stats = await self.limiter.get_window_stats(self.item, key)
        except Exception as exc:  # StorageError, timeouts: never block the hot path on Redis
            self._skip_until = time.monotonic() + REDIS_RETRY_S
            log.warning(
                "rate limit: Redis unavailable (%s); counting in process for %g s",
                type(exc).__name__,
                REDIS_RETRY_S,
            )
            return self.fallback.take(key)
        return Decision(False, max(0.0, stats.reset_time - time.time()), 0)

    async def charge(self, key: str, tokens: float) -> None:
        """:meth:`TokenBuckets.charge` in Redis: a moving window cannot go below empty, so
        the charge is capped at what the window has left (it then refuses until entries
        expire)."""
        cost = math.ceil(tokens)
        if cost <= 0:
            return
        if time.monotonic() < self._skip_until:
            self.fallback.charge(key, tokens)
            return
        try:
            stats = await self.limiter.get_window_stats(self.item, key)
            if stats.remaining > 0:
                await self.limiter.hit(self.item, key, cost=min(cost, stats.remaining))
        except Exception as exc:  # as in take: never fail an answered request on Redis
            self._skip_until = time.monotonic() + REDIS_RETRY_S
            log.warning("rate limit: Redis unavailable (%s) while charging a batch",
                        type(exc).__name__)  # fmt: skip
            self.fallback.charge(key, tokens)


ITEMS_STATE = "rate_limit_items"
"""``request.state`` attribute a batch route sets to its item count (see the module doc)."""


class RateLimitMiddleware:
    """429 problem+json once a key's bucket is empty, on the limited paths only."""

    def __init__(
        self,
        app: ASGIApp,
        buckets: TokenBuckets | SharedLimiter,
        batch_items_per_token: int = 50,
    ) -> None:
        self.app = app
        self.buckets = buckets
        self.batch_items_per_token = batch_items_per_token

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or not LIMITED_PATHS.match(scope.get("path", "")):
            await self.app(scope, receive, send)
            return
        key = _header(scope, b"x-api-key")
        if not key:
            await self.app(scope, receive, send)
            return
        digest = hashlib.sha256(key).hexdigest()
        if isinstance(self.buckets, TokenBuckets):
            decision = self.buckets.take(digest)
        else:
            decision = await self.buckets.take(digest)
        if decision.allowed:
            await self.app(scope, receive, send)
            items = (scope.get("state") or {}).get(ITEMS_STATE)
            if isinstance(items, int) and items > self.batch_items_per_token:
                extra = math.ceil(items / self.batch_items_per_token) - 1
                if isinstance(self.buckets, TokenBuckets):
                    self.buckets.charge(digest, extra)
                else:
                    await self.buckets.charge(digest, extra)
            return
        retry = max(1, math.ceil(decision.retry_after_s))
        response = problem_response(
            429,
            f"rate limit of {self.buckets.rate_per_s:g} requests/s per API key "
            f"(burst {self.buckets.burst}) exceeded; retry after {retry} s",
            code="rate_limited",
            title="Too Many Requests",
            headers={"Retry-After": str(retry)},
        )
        await response(scope, receive, send)


def _header(scope: Scope, name: bytes) -> bytes | None:
    for k, v in scope.get("headers") or []:
        if k.lower() == name:
            return v
    return None


RESPONSE_429: dict[str, Any] = {
    "description": "Too Many Requests: this API key's rate limit is exhausted (see Retry-After)",
    "headers": {"Retry-After": {"description": "seconds to wait", "schema": {"type": "integer"}}},
    "content": {PROBLEM_JSON: {"schema": {"$ref": "#/components/schemas/Problem"}}},
}


def install(
    app: FastAPI,
    *,
    rate_per_s: float,
    burst: int,
    redis_url: str | None = None,
    namespace: str = "robopcs",
    batch_items_per_token: int = 50,
) -> TokenBuckets | SharedLimiter | None:
    """Add the middleware (nothing when ``rate_per_s`` is 0): counted in Redis when
    ``redis_url`` is given, else in process. The limited routes declare
    ``responses={429: RESPONSE_429}`` themselves, so the OpenAPI document lists it."""
    app.state.rate_limits = None
    if rate_per_s <= 0:
        return None
    local = TokenBuckets(rate_per_s, burst)
    buckets: TokenBuckets | SharedLimiter = local
    if redis_url:
        buckets = SharedLimiter(redis_url, rate_per_s, burst, namespace=namespace, fallback=local)
    app.add_middleware(
        RateLimitMiddleware, buckets=buckets, batch_items_per_token=batch_items_per_token
    )
    app.state.rate_limits = buckets
    return buckets
