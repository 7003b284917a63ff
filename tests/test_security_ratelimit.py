"""Command rate limiting (missiond.daemon.ratelimit): token buckets with an explicit clock."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from missiond.daemon.ratelimit import DEFAULT_LIMITS, Limit, RateLimiter, TokenBucket


def test_a_burst_beyond_the_bucket_is_refused_with_a_retry_time() -> None:
    rl = RateLimiter()
    goto = DEFAULT_LIMITS["goto"]
    allowed = [rl.check("goto", 0.0).allowed for _ in range(20)]
    assert allowed.count(True) == goto.burst
    refused = rl.check("goto", 0.0)
    assert not refused.allowed
    assert refused.retry_after_s == pytest.approx(1.0 / goto.rate_per_s)
    assert refused.detail == (
        "rate limited: 'goto' allows 2/s (burst 5); retry in 0.50 s"
    )
    # after the retry time one more is allowed
    assert rl.check("goto", refused.retry_after_s).allowed


def test_land_abort_and_pause_are_never_limited_even_in_a_flood() -> None:
    rl = RateLimiter()
    for _ in range(5000):
        rl.check("status", 0.0)
        rl.check("nonsense", 0.0)
    for verb in ("land", "abort", "pause"):
        assert all(rl.check(verb, 0.0).allowed for _ in range(1000))


def test_each_verb_has_its_own_bucket_so_status_polling_cannot_starve_commands() -> None:
    rl = RateLimiter(total=None)
    while rl.check("status", 0.0).allowed:
        pass
    assert rl.check("start", 0.0).allowed


def test_the_total_bucket_bounds_all_limited_verbs_together() -> None:
    rl = RateLimiter(limits={}, default=Limit(1000, 1000), total=Limit(10, 10))
    results = [rl.check(f"verb{i % 3}", 0.0).allowed for i in range(30)]
    assert results.count(True) == 10
    refused = rl.check("verb0", 0.0)
    assert "all commands together allow 10/s" in refused.detail
    assert rl.refused == 21


def test_unknown_verbs_share_one_bucket() -> None:
    rl = RateLimiter(total=None)
    n = sum(rl.check(f"junk{i}", 0.0).allowed for i in range(100))
    assert n == rl.default.burst
    assert "(other verbs)" in rl.check("junk", 0.0).detail


def test_a_clock_that_steps_back_refills_nothing() -> None:
    b = TokenBucket(Limit(1.0, 2.0))
    assert b.take(10.0) == 0.0 and b.take(10.0) == 0.0
    assert b.take(5.0) > 0.0
    assert b.take(10.5) > 0.0
    assert b.take(11.0) == 0.0


@pytest.mark.parametrize(("rate", "burst"), [(0.0, 1.0), (-1.0, 1.0), (float("inf"), 1.0),
                                             (1.0, 0.5)])
def test_bad_limits_are_refused(rate: float, burst: float) -> None:
    with pytest.raises(ValueError):
        Limit(rate, burst)


@settings(max_examples=200, deadline=None)
@given(
    rate=st.floats(0.5, 100.0), burst=st.integers(1, 50),
    gaps=st.lists(st.floats(0.0, 2.0), min_size=1, max_size=200),
)
def test_allowed_commands_never_exceed_burst_plus_rate_times_elapsed(rate, burst, gaps) -> None:
    b = TokenBucket(Limit(rate, float(burst)))
    t = 0.0
    allowed = 0
    for g in gaps:
        t += g
        allowed += b.take(t) == 0.0
    assert allowed <= burst + rate * t + 1e-6
