"""Command rate limiting: a token bucket per verb, plus one shared by all limited verbs.

Pure: the caller passes the time (``time.monotonic()`` in the daemon). A command over its
limit is still *answered*, ``{"ok": false, "error": "rate limited: ..."}`` with
``retry_after_s``; nothing is dropped silently.

Verbs that make the vehicle safer (``land``, ``abort``, ``pause``) are never limited: a
flood of other queries must not lock the operator out of stopping the vehicle. ``status`` has
its own generous bucket so a dashboard polling it cannot starve commands, and commands that
start planning or move the vehicle (``load``, ``plan``, ``start``, ``goto``, ``resume``) get a
small one: each may cost a planner run.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field


@dataclass(frozen=True, slots=True)
class Limit:
    """``rate_per_s`` tokens per second refill a bucket of ``burst`` tokens."""

    rate_per_s: float
    burst: float

    def __post_init__(self) -> None:
        if not (self.rate_per_s > 0 and math.isfinite(self.rate_per_s)):
            raise ValueError(f"rate_per_s: expected a positive rate, got {self.rate_per_s!r}")
        if not self.burst >= 1:
            raise ValueError(f"burst: expected at least 1 token, got {self.burst!r}")


@dataclass(slots=True)
class TokenBucket:
    limit: Limit
    tokens: float = math.nan
    last_s: float | None = None

    def take(self, now_s: float, cost: float = 1.0) -> float:
        """Take ``cost`` tokens: 0.0 when allowed, else the seconds until they are there."""
        if self.last_s is None or math.isnan(self.tokens):
            self.tokens = self.limit.burst
        else:
            # a clock that steps back refills nothing (and never goes negative)
            elapsed = max(0.0, now_s - self.last_s)
            self.tokens = min(self.limit.burst, self.tokens + elapsed * self.limit.rate_per_s)
        self.last_s = now_s if self.last_s is None else max(self.last_s, now_s)
        if self.tokens >= cost:
            self.tokens -= cost
            return 0.0
        return (cost - self.tokens) / self.limit.rate_per_s

    def refund(self, cost: float = 1.0) -> None:
        self.tokens = min(self.limit.burst, self.tokens + cost)


@dataclass(frozen=True, slots=True)
class RateDecision:
    allowed: bool
    retry_after_s: float = 0.0
    detail: str = ""


UNLIMITED = frozenset({"land", "abort", "pause"})
DEFAULT_LIMITS: Mapping[str, Limit] = {
    "status": Limit(50.0, 100.0),
    "load": Limit(1.0, 3.0),
    "map": Limit(1.0, 3.0),
    "plan": Limit(1.0, 3.0),
    "start": Limit(1.0, 3.0),
    "goto": Limit(2.0, 5.0),
    "view": Limit(2.0, 5.0),
    "resume": Limit(2.0, 5.0),
}
DEFAULT_VERB_LIMIT = Limit(5.0, 10.0)  # any other verb (unknown verbs are answered too)
DEFAULT_TOTAL_LIMIT = Limit(200.0, 400.0)


@dataclass(slots=True)
class RateLimiter:
    """Per-verb buckets and a total bucket; ``check(verb, now_s)`` takes from both."""

    limits: Mapping[str, Limit] = field(default_factory=lambda: dict(DEFAULT_LIMITS))
    default: Limit = DEFAULT_VERB_LIMIT
    total: Limit | None = DEFAULT_TOTAL_LIMIT
    unlimited: frozenset[str] = UNLIMITED
    _buckets: dict[str, TokenBucket] = field(default_factory=dict)
    _total: TokenBucket | None = None
    refused: int = 0

    def check(self, verb: str, now_s: float) -> RateDecision:
        if verb in self.unlimited:
            return RateDecision(True)
        key = verb if verb in self.limits else "*"
        bucket = self._buckets.get(key)
        if bucket is None:
            bucket = self._buckets[key] = TokenBucket(self.limits.get(key, self.default))
        wait = bucket.take(now_s)
        if wait > 0.0:
            self.refused += 1
            lim = bucket.limit
            what = f"'{verb}'" if key != "*" else f"'{verb}' (other verbs)"
            return RateDecision(False, wait, f"rate limited: {what} allows {lim.rate_per_s:g}/s "
                                f"(burst {lim.burst:g}); retry in {wait:.2f} s")
        if self.total is not None:
            if self._total is None:
                self._total = TokenBucket(self.total)
            wait = self._total.take(now_s)
            if wait > 0.0:
                bucket.refund()
                self.refused += 1
                return RateDecision(False, wait, f"rate limited: all commands together allow "
                                    f"{self.total.rate_per_s:g}/s (burst {self.total.burst:g}); "
                                    f"retry in {wait:.2f} s")
        return RateDecision(True)


__all__ = ["DEFAULT_LIMITS", "Limit", "RateDecision", "RateLimiter", "TokenBucket", "UNLIMITED"]
