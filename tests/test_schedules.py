import math

import pytest

from radt.schedules import lr_at


def test_lambdalr_linear_warmup_then_constant():
    f = lambda s: lr_at(s, scheduler="lambdalr", lr=1e-4, warmup_steps=1000)  # noqa: E731
    assert f(0) == pytest.approx(1e-7)
    assert f(499) == pytest.approx(5e-5)
    assert f(999) == f(5000) == pytest.approx(1e-4)


def test_cosine_warm_restarts_cycles():
    f = lambda s: lr_at(s, scheduler="cosine_warm_restarts", lr=1e-4, warmup_steps=500, T_0=1000)  # noqa: E731
    assert f(0) == 0.0
    assert f(250) == pytest.approx(5e-5)
    assert f(500) == pytest.approx(1e-4)  # peak at the end of warmup
    assert f(750) == pytest.approx(1e-4 * (1 + math.cos(math.pi / 2)) / 2)
    assert f(999) < 1e-6
    assert f(1000) == 0.0 and f(1500) == pytest.approx(1e-4)  # restart
    assert f(1250) == pytest.approx(f(250))


def test_cosine_t_mult_lengthens_cycles():
    f = lambda s: lr_at(s, scheduler="cosine_warm_restarts", lr=1.0, warmup_steps=10, T_0=100, T_mult=2)  # noqa: E731
    assert f(100) == 0.0 and f(110) == pytest.approx(1.0)  # second cycle starts at 100 ...
    assert f(300) == 0.0  # ... and lasts 200 steps


def test_unknown_scheduler():
    with pytest.raises(ValueError, match="unknown scheduler"):
        lr_at(0, scheduler="step", lr=1, warmup_steps=1)
