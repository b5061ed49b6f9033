"""Sample stamps: integer-ns periods, exact for the thesis' sample rates (section 5.4.4)."""

from haptic_common.timing import period_ns, sample_stamp_ns


def test_stamp_periods_are_exact_for_the_thesis_rates():
    for rate, period in ((1000.0, 1_000_000), (800.0, 1_250_000), (500.0, 2_000_000),
                         (200.0, 5_000_000)):
        assert period_ns(rate) == period
        assert all(k * period == sample_stamp_ns(k, rate) for k in (1, 7, 10**6, 10**9))
