"""The per-damper CUSUM: false-alarm rate on healthy evidence, detection, states."""

import math

import numpy as np
import pytest

from damperwatch.exceptions import InputDataError, ParameterError
from damperwatch.monitoring.evidence import loss_llr
from damperwatch.monitoring.sequential import SequentialTest, cusum

MU0 = np.array([0.95, 0.97, 1.0, 0.99])
SD = np.array([0.02, 0.025, 0.012, 0.02])


def healthy(rng, n):
    return MU0 + SD * rng.standard_normal((n, 4))


def test_loss_llr_is_the_gaussian_log_ratio():
    # Against scipy's normal densities, an independent route to the same ratio.
    from scipy.stats import norm
    r = np.array([[0.93, 0.99, 0.95, 1.0]])
    got = loss_llr(r, MU0, SD, 0.05)
    want = norm.logpdf(r, MU0 - 0.05, SD) - norm.logpdf(r, MU0, SD)
    np.testing.assert_allclose(got, want, rtol=1e-12)


@pytest.mark.parametrize("arl", [50.0, 200.0])
def test_false_alarm_rate_on_healthy_runs_within_the_bound(arl):
    """Lorden's bound: a CUSUM of the true LLR has ARL0 >= e^h, so in n healthy runs per
    damper the expected alarms are at most n / arl.  Drawn from the healthy model."""
    rng = np.random.default_rng(11)
    test = SequentialTest(arl=arl).fit(healthy(rng, 20000))  # baseline known to ~0.7 %
    n, vehicles = 5000, 4
    alarms = sum(len(t.alarms) for _ in range(vehicles)
                 for t in test.run(healthy(rng, n)))
    bound = vehicles * 4 * n / arl
    # Poisson noise on top of the bound: mean + 4 sd.
    assert alarms <= bound + 4 * math.sqrt(bound)
    # The test can fail: a far lower threshold on the same data alarms far more often.
    loose = SequentialTest(arl=2.0).fit(healthy(np.random.default_rng(1), 20000))
    more = sum(len(t.alarms) for t in loose.run(healthy(np.random.default_rng(2), n)))
    assert more > 4 * alarms / vehicles + 10


@pytest.mark.parametrize("reference", [20000, 50])
def test_default_threshold_no_alarm_in_1000_healthy_runs(reference):
    # Default arl 1e5: at most 4 * 1000 / 1e5 = 0.04 expected alarms per 1000-run
    # history with the baseline known; over 25 histories at most 1, so 4 or more has
    # probability < 2 %.  With the baseline from 50 runs (trend's default) the spread's
    # upper confidence bound keeps the count within the same limit (measured: 0.035 false
    # alarms per 1000-run history over 200 histories; 0.18 with 20 reference runs).
    rng = np.random.default_rng(5)
    alarms = 0
    for _ in range(25):
        test = SequentialTest().fit(healthy(rng, reference))
        alarms += sum(len(t.alarms) for t in test.run(healthy(rng, 1000)))
    assert alarms <= 3


def test_detects_a_design_loss_and_marks_the_onset():
    rng = np.random.default_rng(3)
    test = SequentialTest().fit(healthy(rng, 50))
    r = healthy(rng, 60)
    r[40:, 2] -= 0.05  # damper 21 loses 0.05 of c_b at run 40
    trends = test.run(r)
    t21 = trends[2]
    assert len(t21.alarms) == 1 and 41 <= t21.alarms[0] <= 45
    assert t21.status[-1] == "alarm"
    assert 38 <= 59 - t21.runs_since_change[-1] + 1 <= 42  # onset estimate near run 40
    assert abs(t21.remaining_mean[-1] - (MU0[2] - 0.05)) < 3 * t21.remaining_se[-1] + 0.005
    assert all(t.alarms == [] for k, t in enumerate(trends) if k != 2)


def test_one_odd_run_never_alarms_alone():
    test = SequentialTest().fit(healthy(np.random.default_rng(4), 50))
    r = np.tile(MU0, (10, 1))
    r[5, 0] = 0.2  # one absurd estimate
    t11 = test.run(r)[0]
    assert t11.alarms == [] and t11.status[5] == "watch"
    r[6, 0] = 0.2  # a second one in a row does
    assert test.run(r)[0].alarms == [6]


def test_cusum_states_and_latch():
    stat, status, alarms = cusum(np.array([3.0, 3.0, 3.0, -20.0, 1.0]), threshold=10.0,
                                 clip=1.0)
    np.testing.assert_allclose(stat, [3, 6, 9, 0, 1])
    assert list(status) == ["ok", "watch", "watch", "ok", "ok"] and alarms == []
    stat, status, alarms = cusum(np.array([6.0, 6.0, -4.0, -4.0, -9.0, 6.0, 6.0]), 10.0)
    # Clipped at 5.5 per run; alarm latched until S returns to 0, then a new one.
    assert alarms == [1, 6]
    assert list(status) == ["watch", "alarm", "alarm", "alarm", "ok", "watch", "alarm"]


def test_reference_runs_carry_no_evidence():
    test = SequentialTest().fit(healthy(np.random.default_rng(6), 50))
    r = np.tile(MU0 - 0.2, (8, 1))
    trends = test.run(r, start=5)
    assert all(t.alarms == [6] for t in trends)
    assert all((t.evidence[:5] == 0).all() for t in trends)


def test_bad_parameters_and_input():
    with pytest.raises(ParameterError, match="arl"):
        SequentialTest(arl=1).fit(np.ones((5, 4)))
    with pytest.raises(ParameterError, match="design_loss"):
        SequentialTest(design_loss=0).fit(np.ones((5, 4)))
    with pytest.raises(InputDataError, match="at least 3"):
        SequentialTest().fit(np.ones((2, 4)))
    with pytest.raises(InputDataError, match="shape"):
        SequentialTest().fit(np.ones((5, 3)))


# The rear pair's healthy spread of the estimate (docs/monitoring.md, current bank).
REAR_SD = np.array([0.08, 0.08, 0.08, 0.08])


def test_threshold_is_shared_by_the_losses_tested():
    # K CUSUMs at ln(K arl) each: their union's false-alarm rate stays within 1 / arl.
    ref = healthy(np.random.default_rng(7), 50)
    assert SequentialTest(arl=1e5).fit(ref).threshold_ == pytest.approx(math.log(2e5))
    assert SequentialTest(arl=1e5, severe_loss=None).fit(ref).threshold_ == \
        pytest.approx(math.log(1e5))


def test_a_failed_damper_is_alarmed_in_two_runs_where_the_mild_test_alone_is_slower():
    """With a noisy estimate (sd 0.08 of c_b) a damper at 0 of c_b moves the mild test's
    statistic by only (0.03 / s^2) (mu0 - r) - 0.03^2 / (2 s^2), about 4 nats a run against
    a threshold of 11.5; the severe test's increment is clipped at 0.55 h, so two runs."""
    rng = np.random.default_rng(8)
    ref = MU0 + REAR_SD * rng.standard_normal((50, 4))
    r = np.vstack([MU0 + REAR_SD * rng.standard_normal((10, 4)),
                   MU0 + REAR_SD * rng.standard_normal((6, 4))])
    r[10:, 3] = 0.05 * rng.standard_normal(6)  # damper 22 fails at run 10
    both = SequentialTest().fit(ref).run(r)
    mild = SequentialTest(severe_loss=None).fit(ref).run(r)
    assert both[3].alarms == [11]
    assert mild[3].alarms and mild[3].alarms[0] > 11
    assert all(t.alarms == [] for t in both[:3])


def test_a_run_that_names_a_damper_raises_no_other_damper():
    """Beside a failed damper the single-fault bank's estimates of the others drop too;
    runs whose verdict names damper 22 may lower, never raise, damper 11's statistics."""
    rng = np.random.default_rng(9)
    test = SequentialTest().fit(MU0 + REAR_SD * rng.standard_normal((50, 4)))
    r = np.tile(MU0, (8, 1))
    r[4:, 3] = 0.1   # damper 22 failed
    r[4:, 0] = 0.3   # damper 11 read low beside it
    verdicts = ["none"] * 4 + ["22"] * 4
    ungated = test.run(r)
    gated = test.run(r, verdicts=verdicts)
    assert ungated[0].alarms, "the cross-talk alone alarms damper 11"
    assert gated[0].alarms == [] and gated[0].statistic.max() == 0.0
    assert gated[3].alarms == ungated[3].alarms == [5]
    # A run with verdict "none" is not gated: the same evidence as without verdicts.
    np.testing.assert_array_equal(gated[0].evidence[:4], ungated[0].evidence[:4])
    assert (gated[0].evidence[4:] <= 0).all() and (ungated[0].evidence[4:] > 0).all()
    with pytest.raises(InputDataError, match="one per run"):
        test.run(r, verdicts=verdicts[:-1])


def test_cusum_of_several_losses_latches_on_any_and_releases_on_all():
    llr = np.array([[6.0, -1.0], [6.0, -1.0], [-20.0, 6.0], [-1.0, -20.0]])
    stat, status, alarms = cusum(llr, threshold=10.0)
    # Column 0 reaches 10 at run 1 (clip 5.5 per run); column 1 keeps the alarm at run 2.
    np.testing.assert_allclose(stat, [5.5, 11.0, 5.5, 0.0])
    assert alarms == [1] and list(status) == ["watch", "alarm", "alarm", "ok"]


def test_bad_severe_loss():
    for bad in (0.01, 1.0, "x"):
        with pytest.raises(ParameterError, match="severe_loss"):
            SequentialTest(severe_loss=bad).fit(np.ones((5, 4)))


def test_the_baseline_bound_lowers_the_baseline_by_z_spreads_over_root_n():
    from scipy.stats import norm
    ref = healthy(np.random.default_rng(11), 25)
    plain = SequentialTest(baseline_bound=False).fit(ref)
    bound = SequentialTest(baseline_bound=True).fit(ref)
    np.testing.assert_array_equal(bound.scale_, plain.scale_)
    np.testing.assert_allclose(plain.baseline_ - bound.baseline_,
                               norm.ppf(0.9) * plain.scale_ / 5.0, rtol=1e-12)
    np.testing.assert_array_equal(plain.baseline_margin(), np.zeros(4))


def test_the_bounded_baseline_overestimates_the_healthy_mean_rarely():
    # Short references of a known Gaussian: the plain baseline sits above the true mean in
    # about half of them, the bound in at most about the 10 % its tail allows.
    rng = np.random.default_rng(12)
    above = {False: 0, True: 0}
    n_refs = 2000
    for _ in range(n_refs):
        ref = healthy(rng, 10)
        for bound in above:
            above[bound] += int(SequentialTest(baseline_bound=bound).fit(ref).baseline_[0]
                                > MU0[0])
    assert 0.45 < above[False] / n_refs < 0.55
    assert above[True] / n_refs < 0.12
