"""The joint state estimator: Kalman gains, noise reduction, disturbance, modes, dropouts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kapvik_controller.estimator import JointMode, JointStateEstimator, steady_state_covariance

DT = 0.01
SIGMA = math.radians(0.025)
MOVING, HELD, STUCK = int(JointMode.MOVING), int(JointMode.HELD), int(JointMode.STUCK)


def simulate(estimator, truth_acceleration, commanded, steps, rng, *, modes=None,
             drop=lambda k: False, q0=0.0, v0=0.0):
    """Drive a double integrator with truth_acceleration(k); return truth and estimates."""
    dof = estimator.dof
    q, qd = np.full(dof, q0), np.full(dof, v0)
    estimator.reset(q + rng.normal(0.0, SIGMA, dof))
    truth, estimates, rates = [], [], []
    for k in range(steps):
        a = truth_acceleration(k)
        q = q + DT * qd + 0.5 * DT ** 2 * a
        qd = qd + DT * a
        reading = None if drop(k) else q + rng.normal(0.0, SIGMA, dof)
        q_hat, qd_hat = estimator.update(reading, commanded(k), modes)
        truth.append((q.copy(), qd.copy()))
        estimates.append((q_hat.copy(), qd_hat.copy()))
        rates.append(estimator.disturbance.copy())
    true_q = np.array([t[0] for t in truth])
    true_qd = np.array([t[1] for t in truth])
    return (true_q, true_qd, np.array([e[0] for e in estimates]),
            np.array([e[1] for e in estimates]), np.array(rates))


def test_steady_state_matches_the_riccati_iteration():
    estimator = JointStateEstimator(1, DT, SIGMA, 1e-3, disturbance_drift=3e-4)
    transition = np.array([[1.0, DT, DT * DT / 2], [0.0, 1.0, DT], [0.0, 0.0, 1.0]])
    g = np.array([DT * DT / 2, DT, 0.0])
    noise = 1e-6 * np.outer(g, g) + np.diag([0.0, 0.0, 9e-8 * DT])
    prior = np.eye(3) * 1e-6
    for _ in range(200000):   # the plain recursion, slow but unarguable
        gain = prior[:, 0] / (prior[0, 0] + SIGMA ** 2)
        posterior = prior - np.outer(gain, prior[0])
        prior = transition @ posterior @ transition.T + noise
    solved = steady_state_covariance(transition, np.eye(3)[0], noise, SIGMA ** 2)
    assert solved == pytest.approx(prior, rel=1e-6)
    gains = estimator.gains
    assert gains.position_gain == pytest.approx(solved[0, 0] / (solved[0, 0] + SIGMA ** 2))
    assert gains.velocity_gain == pytest.approx(solved[1, 0] / (solved[0, 0] + SIGMA ** 2))
    assert 0.0 < gains.position_stddev < 0.25 * SIGMA


def test_moving_estimate_is_far_quieter_than_the_readings_and_does_not_lag():
    rng = np.random.default_rng(1)
    estimator = JointStateEstimator(4, DT, SIGMA)
    # a known acceleration profile, like an LSPB blend: the filter is told it
    acceleration = lambda k: np.full(4, 3.6e-3 if k < 1000 else -3.6e-3)   # noqa: E731
    true_q, true_qd, q_hat, qd_hat, _ = simulate(estimator, acceleration, acceleration, 2000,
                                                 rng)
    position_error = (q_hat - true_q)[300:]
    velocity_error = (qd_hat - true_qd)[300:]
    finite_difference_noise = math.sqrt(2.0) * SIGMA / DT
    assert position_error.std() < 0.3 * SIGMA
    assert abs(position_error.mean()) < 0.05 * SIGMA        # no lag
    assert velocity_error.std() < 0.01 * finite_difference_noise
    assert position_error.std() == pytest.approx(estimator.gains.position_stddev, rel=0.2)


def test_an_unknown_constant_acceleration_is_learned_as_the_disturbance():
    rng = np.random.default_rng(2)
    estimator = JointStateEstimator(4, DT, SIGMA)
    bias = np.array([4e-3, -4e-3, 2e-3, 0.0])     # what friction +-10 % does
    true_q, _, q_hat, _, disturbance = simulate(
        estimator, lambda k: bias, lambda k: np.zeros(4), 6000, rng)
    assert disturbance[-1] == pytest.approx(bias, abs=1e-3)
    assert np.abs((q_hat - true_q)[-2000:].mean(axis=0)).max() < 0.1 * SIGMA


def test_without_the_disturbance_state_a_bias_drags_the_estimate():
    """Why the filter has d: a plain (q, qd) filter lags a steady model error."""
    rng = np.random.default_rng(2)
    bias = np.full(1, 4e-3)
    plain = JointStateEstimator(1, DT, SIGMA, disturbance_drift=1e-12,
                                initial_disturbance_stddev=0.0)
    true_q, _, q_hat, _, _ = simulate(plain, lambda k: bias, lambda k: np.zeros(1), 6000, rng)
    with_d = JointStateEstimator(1, DT, SIGMA)
    true_q2, _, q_hat2, _, _ = simulate(with_d, lambda k: bias, lambda k: np.zeros(1), 6000,
                                        np.random.default_rng(2))
    lag_plain = abs((q_hat - true_q)[-2000:].mean())
    lag_with_d = abs((q_hat2 - true_q2)[-2000:].mean())
    assert lag_plain > 0.5 * SIGMA > 5 * lag_with_d


def test_missed_readings_predict_widen_and_recover():
    rng = np.random.default_rng(3)
    estimator = JointStateEstimator(2, DT, SIGMA)
    acceleration = lambda k: np.array([1e-3, -1e-3])   # noqa: E731
    stale_flags, widths = [], []
    q, qd = np.zeros(2), np.zeros(2)
    estimator.reset(q)
    for k in range(800):
        a = acceleration(k)
        q, qd = q + DT * qd + 0.5 * DT ** 2 * a, qd + DT * a
        lost = 500 <= k < 520
        estimator.update(None if lost else q + rng.normal(0.0, SIGMA, 2), a)
        stale_flags.append(estimator.stale)
        widths.append(estimator.position_stddev[0])
    assert stale_flags[519] and not stale_flags[520] and not stale_flags[499]
    assert estimator.missed_readings == 0
    assert widths[519] > 1.3 * widths[499]         # 20 blind periods widen the estimate
    assert widths[799] == pytest.approx(widths[499], rel=1e-3)   # and it comes back
    assert np.abs(estimator.positions - q).max() < 3 * widths[799]


def test_stuck_joint_averages_its_readings_and_knows_it_is_at_rest():
    rng = np.random.default_rng(4)
    estimator = JointStateEstimator(4, DT, SIGMA)
    estimator.reset(np.zeros(4) + rng.normal(0.0, SIGMA, 4))
    stuck = [STUCK] * 4
    errors = []
    for _ in range(400):
        q_hat, qd_hat = estimator.update(rng.normal(0.0, SIGMA, 4), np.full(4, 5.0), stuck)
        assert np.all(qd_hat == 0.0)               # at rest, exactly, whatever is commanded
        errors.append(q_hat.copy())
    final = np.array(errors[-1])
    assert np.abs(final).max() < 4 * SIGMA / math.sqrt(400)
    assert estimator.position_stddev[0] < 0.07 * SIGMA
    assert estimator.slipping == (False,) * 4


def test_a_stuck_joint_that_creeps_is_seen_slipping():
    rng = np.random.default_rng(5)
    estimator = JointStateEstimator(2, DT, SIGMA)
    estimator.reset(np.zeros(2))
    seen = None
    for k in range(300):
        creep = np.array([0.0, 1e-3 * max(k - 100, 0) * DT])   # 3.4 deg/min from 1 s on
        estimator.update(creep + rng.normal(0.0, SIGMA, 2), np.zeros(2), [STUCK, STUCK])
        if estimator.slipping[1] and seen is None:
            seen = k
        assert not estimator.slipping[0]
    assert seen is not None and 100 < seen < 300


def test_held_joints_neither_learn_nor_forget_the_disturbance():
    rng = np.random.default_rng(6)
    estimator = JointStateEstimator(1, DT, SIGMA)
    estimator.reset(np.zeros(1))
    estimator.set_disturbance(0, 2e-3)
    for _ in range(300):
        estimator.update(rng.normal(0.0, SIGMA, 1), np.zeros(1), [HELD])
    assert estimator.disturbance[0] == 2e-3
    estimator.update(rng.normal(0.0, SIGMA, 1), np.zeros(1), [STUCK])
    assert estimator.disturbance[0] == 2e-3


def test_breakaway_opens_the_disturbance_to_a_fast_correction():
    """A joint leaving rest learns a friction mismatch far faster than in steady motion."""
    def learned_after(steps, start_mode):
        rng = np.random.default_rng(7)
        estimator = JointStateEstimator(1, DT, SIGMA)
        q, qd = np.zeros(1), np.zeros(1)
        estimator.reset(q)
        for _ in range(600):   # settle the covariance in its mode at rest
            estimator.update(q + rng.normal(0.0, SIGMA, 1), np.zeros(1), [start_mode])
        bias = 5e-3
        for _ in range(steps):
            q, qd = q + DT * qd + 0.5 * DT ** 2 * bias, qd + DT * bias
            estimator.update(q + rng.normal(0.0, SIGMA, 1), np.zeros(1), [MOVING])
        return estimator.disturbance[0]
    assert learned_after(60, STUCK) > 2 * learned_after(60, MOVING)
    assert learned_after(60, STUCK) == pytest.approx(5e-3, rel=0.5)


def test_the_steady_shortcut_is_the_exact_filter():
    rng = np.random.default_rng(8)
    fast = JointStateEstimator(4, DT, SIGMA)
    exact = JointStateEstimator(4, DT, SIGMA)
    fast.reset(np.zeros(4))
    exact.reset(np.zeros(4))
    schedule = [([MOVING, HELD, STUCK, MOVING], 3000), ([STUCK, MOVING, HELD, HELD], 3000)]
    for modes, steps in schedule:
        for _ in range(steps):
            reading, command = rng.normal(0.0, SIGMA, 4), rng.normal(0.0, 1e-3, 4)
            fast.update(reading, command, modes)
            exact._all_converged = False          # force the covariance step every time
            exact.update(reading, command, modes)
        assert fast._all_converged
        for name in ('positions', 'velocities', 'disturbance'):
            assert np.abs(getattr(fast, name) - getattr(exact, name)).max() < 1e-15


def test_modes_may_be_a_list_a_tuple_an_array_or_members():
    # no stuck joint at first (its variance shrinks for long): the filter converges
    schedule = [[MOVING, HELD, MOVING, MOVING]] * 1000 + [[STUCK, MOVING, HELD, STUCK]] * 300 \
        + [[HELD, STUCK, MOVING, MOVING]] * 300
    results, steps = [], []
    for spell in (list, tuple, np.array, lambda modes: [JointMode(mode) for mode in modes]):
        rng = np.random.default_rng(9)
        estimator = JointStateEstimator(4, DT, SIGMA)
        estimator.reset(np.zeros(4))
        for k, modes in enumerate(schedule):
            reading = None if k % 97 == 0 and k > 1000 else rng.normal(0.0, SIGMA, 4)
            estimator.update(reading, rng.normal(0.0, 1e-3, 4), spell(modes))
        assert estimator.modes.tolist() == schedule[-1]
        results.append(np.concatenate([estimator.positions, estimator.velocities,
                                       estimator.disturbance, estimator.position_stddev]))
        steps.append(estimator._exact_steps)
    # the same filter, bit for bit, and the same switch to the steady shortcut: modes
    # that did not change are no mode change, however they are spelled
    for result in results[1:]:
        assert np.array_equal(result, results[0])
    assert steps == [steps[0]] * len(steps)


@pytest.mark.parametrize('arguments, message', [
    ({'dof': 0}, 'dof'),
    ({'dt': 0.0}, 'dt'),
    ({'position_noise_stddev': -1.0}, 'position_noise_stddev'),
    ({'acceleration_noise_stddev': math.nan}, 'acceleration_noise_stddev'),
    ({'disturbance_drift': 0.0}, 'disturbance_drift'),
    ({'rest_drift': math.inf}, 'rest_drift'),
])
def test_bad_parameters_are_refused_by_name(arguments, message):
    values = {'dof': 4, 'dt': DT, 'position_noise_stddev': SIGMA, **arguments}
    with pytest.raises(ValueError, match=message):
        JointStateEstimator(values.pop('dof'), values.pop('dt'),
                            values.pop('position_noise_stddev'), **values)


def test_bad_inputs_are_refused():
    estimator = JointStateEstimator(4, DT, SIGMA)
    with pytest.raises(ValueError, match='reading'):
        estimator.update(None, np.zeros(4))
    with pytest.raises(ValueError, match='reset positions'):
        estimator.reset([0.0, math.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match='reset positions'):
        estimator.reset([0.0, 0.0])
    estimator.reset(np.zeros(4))
    bad_modes = ([0, 1, 2, 7], [0, 1, 2], (0, 1, -1, 2), [0, 1, 2.5, 0], [[0], [1], [2], [0]])
    for modes in bad_modes:
        with pytest.raises(ValueError, match='modes'):
            estimator.update(np.zeros(4), np.zeros(4), modes)
    with pytest.raises(ValueError, match='finite'):
        estimator.set_disturbance(1, math.nan)
