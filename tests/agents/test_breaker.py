"""Circuit breaker: opens after consecutive failures, probes once after the reset time."""

from __future__ import annotations

import pytest

from appliance.agents.breaker import CircuitBreaker


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_breaker_opens_after_the_configured_consecutive_failures():
    b = CircuitBreaker(failures=3, reset_s=10, clock=Clock())
    for _ in range(2):
        b.record_failure()
        assert b.allow()
    b.record_failure()
    assert b.state == "open" and not b.allow() and b.opened_count == 1


def test_a_success_resets_the_failure_count():
    b = CircuitBreaker(failures=2, reset_s=10, clock=Clock())
    b.record_failure()
    b.record_success()
    b.record_failure()
    assert b.state == "closed"


def test_half_open_lets_exactly_one_probe_through_and_success_closes():
    clock = Clock()
    b = CircuitBreaker(failures=1, reset_s=10, clock=clock)
    b.record_failure()
    clock.t += 9.9
    assert not b.allow() and b.retry_in() == pytest.approx(0.1)
    clock.t += 0.1
    assert b.state == "half_open"
    assert b.allow() and not b.allow()  # one probe only
    b.record_success()
    assert b.state == "closed" and b.allow()


def test_a_failed_probe_opens_the_breaker_again_for_a_full_period():
    clock = Clock()
    b = CircuitBreaker(failures=3, reset_s=10, clock=clock)
    for _ in range(3):
        b.record_failure()
    clock.t += 10
    assert b.allow()
    b.record_failure()
    assert b.state == "open" and b.retry_in() == pytest.approx(10) and b.opened_count == 2


def test_breaker_rejects_nonsense_limits():
    with pytest.raises(ValueError):
        CircuitBreaker(failures=0)


def test_a_probe_that_was_never_sent_is_given_back():
    clock = Clock()
    b = CircuitBreaker(failures=1, reset_s=10, clock=clock)
    b.record_failure()
    clock.t += 10
    assert b.allow() and not b.allow()
    b.release()
    assert b.allow()
