"""ElmanRNN (Karlsson et al. eqs. 1–6): numpy runtime = torch training forward; it learns;
it is reproducible."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from numpy.testing import assert_allclose, assert_array_equal

from core.classifiers import ElmanRNN
from core.classifiers.rnn import _torch_forward, _torch_modules
from core.scoring import elman_logits


def random_params(rng: np.random.Generator, C: int, H: int) -> dict[str, np.ndarray]:
    return {"U": rng.normal(size=(H, C)), "W": rng.normal(size=(H, H)) / np.sqrt(H),
            "b": rng.normal(size=H), "V": rng.normal(size=(2, H)), "c": rng.normal(size=2)}


@pytest.mark.parametrize(("C", "H", "L"), [(7, 7, 11), (3, 5, 1), (1, 4, 20)])
def test_numpy_forward_equals_the_torch_forward(C, H, L):
    rng = np.random.default_rng(C * 100 + H)
    params = random_params(rng, C, H)
    X = rng.normal(size=(64, C * L)) * 2.0  # flattened channel by channel
    with torch.no_grad():
        seq = torch.from_numpy(X.reshape(64, C, L).transpose(0, 2, 1).copy())
        expected = _torch_forward(_torch_modules(params), seq).numpy()
    assert_allclose(elman_logits(params, X), expected, rtol=1e-6, atol=1e-9)


def test_numpy_forward_follows_eqs_1_to_3_step_by_step():
    rng = np.random.default_rng(0)
    C, H, L = 2, 3, 4
    p = random_params(rng, C, H)
    X = rng.normal(size=(5, C * L))
    x = [X[:, t::L] for t in range(L)]  # x(t): sample t of every channel
    h = np.tanh(p["b"] + x[0] @ p["U"].T)  # eq. (1)
    for t in range(1, L):
        h = np.tanh(p["b"] + h @ p["W"].T + x[t] @ p["U"].T)  # eq. (2)
    assert_allclose(elman_logits(p, X), p["c"] + h @ p["V"].T, rtol=1e-12)  # eq. (3)


def order_problem(n: int, seed: int, C: int = 3, L: int = 9) -> tuple[np.ndarray, np.ndarray]:
    """A rise-then-fall transient (positive) against the same values time-reversed (negative).

    Every time step has the same distribution in both classes' union; only the order
    tells them apart, so a classifier has to use the recurrence.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(L)
    shape = np.where(t < L // 2, t / (L // 2), np.exp(-(t - L // 2)))  # slow rise, fast fall
    y = np.where(rng.random(n) < 0.25, 1, -1)
    amp = rng.uniform(0.5, 2.0, size=(n, C, 1))
    waves = amp * np.where(y[:, None, None] > 0, shape, shape[::-1])
    waves = waves + 0.05 * rng.normal(size=(n, C, L)) + rng.normal(size=(n, C, 1))  # offsets
    return (waves * np.array([1.0, 30.0, 0.2])[None, :C, None]).reshape(n, C * L), y


def test_learns_a_separable_sequence_problem(errors):
    X, y = order_problem(600, seed=0)
    X_val, y_val = order_problem(600, seed=1)
    model = ElmanRNN(n_channels=3, random_state=0).fit(X, y)
    assert model.class_weight_ratio_ == pytest.approx(np.sum(y < 0) / np.sum(y > 0))
    fp, fn = errors(y_val, model.decision_function(X_val))
    assert fp + fn <= 3, (fp, fn)
    proba = model.predict_proba(X_val)
    assert_allclose(proba.sum(axis=1), 1.0)
    assert_array_equal(model.classes_[np.argmax(proba, axis=1)], model.predict(X_val))


def test_same_random_state_gives_identical_parameters():
    X, y = order_problem(200, seed=2)
    fits = [ElmanRNN(n_channels=3, max_epochs=60, random_state=s).fit(X, y).export_params()
            for s in (7, 7, 8)]
    for name in ("U", "W", "b", "V", "c"):
        assert_array_equal(fits[0][name], fits[1][name])
    assert not np.array_equal(fits[0]["U"], fits[2]["U"])


def test_exported_shapes_and_hidden_size():
    X, y = order_problem(100, seed=3)
    params = ElmanRNN(n_channels=3, hidden_size=5, max_epochs=5).fit(X, y).export_params()
    assert {k: v.shape for k, v in params.items()} == {
        "U": (5, 3), "W": (5, 5), "b": (5,), "V": (2, 5), "c": (2,)}
    default = ElmanRNN(n_channels=3, max_epochs=5).fit(X, y).export_params()
    assert default["W"].shape == (3, 3)  # K: hidden size = number of channels


def test_windows_must_split_into_the_channels():
    X, y = order_problem(50, seed=4)
    with pytest.raises(ValueError, match="multiple of n_channels=4"):
        ElmanRNN(n_channels=4).fit(X, y)


def test_class_weight_ratio_weights_the_positives(errors):
    """K eq. (6): w_r = [r, 1]; a larger r trades false negatives for false positives."""
    rng = np.random.default_rng(5)
    n = 800
    y = np.where(rng.random(n) < 0.1, 1, -1)
    X = rng.normal(size=(n, 4)) + 1.0 * (y[:, None] > 0)  # 1 channel, overlapping
    low = ElmanRNN(class_weight_ratio=1.0, max_epochs=200).fit(X, y)
    high = ElmanRNN(class_weight_ratio=30.0, max_epochs=200).fit(X, y)
    fp_low, fn_low = errors(y, low.predict(X))
    fp_high, fn_high = errors(y, high.predict(X))
    assert fn_high < fn_low and fp_high > fp_low


def test_fit_does_not_touch_the_global_torch_rng():
    X, y = order_problem(50, seed=6)
    torch.manual_seed(123)
    expected = torch.rand(3)
    torch.manual_seed(123)
    ElmanRNN(n_channels=3, max_epochs=3).fit(X, y)
    assert torch.equal(torch.rand(3), expected)
