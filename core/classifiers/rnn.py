"""Elman RNN sequence classifier (Karlsson et al., Sec. II-A and II-C, eqs. 1–6).

torch is imported only inside :meth:`ElmanRNN.fit`: a fitted model scores with numpy alone
(:func:`core.scoring.elman_logits`), as the runtime does.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from sklearn.utils.validation import check_is_fitted, check_random_state, validate_data

from core.classifiers._base import BinaryCostClassifier, check_count, check_positive
from core.scoring import elman_logits

#: Learning-rate halvings on loss plateaus before training stops.
_MAX_HALVINGS = 4


@dataclass(frozen=True)
class _TrainSettings:
    hidden_size: int
    max_epochs: int
    learning_rate: float
    tol: float
    n_iter_no_change: int
    seed: int


def _channel_standardisation(
    seq: np.ndarray, weight: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Weighted mean and std of each channel of ``seq`` (n, C, L) over samples and time."""
    w = weight / weight.sum()
    mean = np.einsum("n,ncl->c", w, seq) / seq.shape[2]
    var = np.einsum("n,ncl->c", w, (seq - mean[None, :, None]) ** 2) / seq.shape[2]
    std = np.sqrt(var)
    return mean, np.where(std > 1e-12 * max(1.0, float(np.abs(mean).max())), std, 1.0)


def _initial_params(n_channels: int, hidden: int, seed: int) -> dict[str, np.ndarray]:
    """U(−1/√H, 1/√H) for every weight and bias, like torch's RNN, from a numpy seed."""
    rng = np.random.RandomState(seed)
    k = 1.0 / np.sqrt(hidden)
    shapes = {"U": (hidden, n_channels), "W": (hidden, hidden), "b": (hidden,),
              "V": (2, hidden), "c": (2,)}
    return {name: rng.uniform(-k, k, size=shape) for name, shape in shapes.items()}


def _torch_forward(modules: Any, seq_ltc: Any) -> Any:
    """o(T) of K eqs. (1)–(3) for inputs (n, L, C): torch's tanh RNN, then the output layer.

    With h(0) = 0 and a zero hidden-to-hidden bias, torch's recurrence
    h(t) = tanh(U x(t) + b + W h(t−1)) is K eq. (1) at t = 1 and eq. (2) after.
    """
    rnn, head = modules
    _, h_last = rnn(seq_ltc)
    return head(h_last[0])


def _torch_modules(params: dict[str, np.ndarray]) -> Any:
    """torch modules holding ``params`` (float64); the redundant bias_hh is fixed at 0."""
    import torch

    hidden, n_channels = params["U"].shape
    with torch.random.fork_rng(devices=[]):  # leave the caller's torch RNG untouched
        rnn = torch.nn.RNN(n_channels, hidden, batch_first=True, dtype=torch.float64)
        head = torch.nn.Linear(hidden, 2, dtype=torch.float64)
    with torch.no_grad():
        rnn.weight_ih_l0.copy_(torch.from_numpy(params["U"]))
        rnn.weight_hh_l0.copy_(torch.from_numpy(params["W"]))
        rnn.bias_ih_l0.copy_(torch.from_numpy(params["b"]))
        rnn.bias_hh_l0.zero_()
        head.weight.copy_(torch.from_numpy(params["V"]))
        head.bias.copy_(torch.from_numpy(params["c"]))
    rnn.bias_hh_l0.requires_grad_(False)
    return rnn, head


def _train_elman(
    seq: np.ndarray, is_pos: np.ndarray, loss_weight: np.ndarray, norm: float,
    settings: _TrainSettings,
) -> tuple[dict[str, np.ndarray], int, float]:
    """Minimise the weighted cross-entropy (K eq. 6) with full-batch Adam in float64.

    ``seq`` is (n, C, L), standardised; ``loss_weight`` = w_rᵀy_d × cost × sample weight.
    When the loss has not decreased by ``tol`` for ``n_iter_no_change`` steps in a row the
    learning rate is halved; the plateau after the last of ``_MAX_HALVINGS`` halvings, or
    ``max_epochs`` steps, ends training. Returns the parameters of least loss, the number
    of steps and that loss.

    Runs torch on one thread (restored afterwards): these tensors are too small to gain
    from more, and a fixed thread count (MKL's dynamic threading otherwise varies it
    with the machine's load) makes the result reproducible bit for bit across processes.
    """
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return _adam(seq, is_pos, loss_weight, norm, settings)
    finally:
        torch.set_num_threads(threads)


def _adam(
    seq: np.ndarray, is_pos: np.ndarray, loss_weight: np.ndarray, norm: float,
    settings: _TrainSettings,
) -> tuple[dict[str, np.ndarray], int, float]:
    """The optimisation loop of :func:`_train_elman`."""
    import torch

    n_channels = seq.shape[1]
    modules = _torch_modules(_initial_params(n_channels, settings.hidden_size, settings.seed))
    params = [p for m in modules for p in m.parameters() if p.requires_grad]
    x = torch.from_numpy(np.ascontiguousarray(seq.transpose(0, 2, 1)))  # (n, L, C)
    target = torch.from_numpy(np.where(is_pos, 0, 1).astype(np.int64))  # index 0 = transient
    weight = torch.from_numpy(loss_weight / norm)
    optimiser = torch.optim.Adam(params, lr=settings.learning_rate)
    best, best_params, stale, halvings, steps = np.inf, None, 0, 0, 0
    while steps < settings.max_epochs:
        steps += 1
        optimiser.zero_grad()
        nll = torch.nn.functional.cross_entropy(
            _torch_forward(modules, x), target, reduction="none"
        )
        loss = (weight * nll).sum()
        value = float(loss.detach())
        if value < best - settings.tol:
            best, stale = value, 0
            best_params = [p.detach().clone() for p in params]
        elif value < best:  # a small gain: keep it, but it counts towards a plateau
            best, stale = value, stale + 1
            best_params = [p.detach().clone() for p in params]
        else:
            stale += 1
        if stale >= settings.n_iter_no_change:
            if halvings == _MAX_HALVINGS:
                break
            halvings, stale = halvings + 1, 0  # plateau or oscillation: smaller steps
            for group in optimiser.param_groups:
                group["lr"] *= 0.5
        loss.backward()
        optimiser.step()
    with torch.no_grad():  # the best parameters seen, not the last step's
        for p, kept in zip(params, best_params, strict=True):
            p.copy_(kept)
    rnn, head = modules
    fitted = {
        "U": rnn.weight_ih_l0, "W": rnn.weight_hh_l0, "b": rnn.bias_ih_l0,
        "V": head.weight, "c": head.bias,
    }
    return {k: v.detach().numpy().copy() for k, v in fitted.items()}, steps, best


class ElmanRNN(BinaryCostClassifier):
    """Elman RNN of K eqs. (1)–(4), trained with the weighted cross-entropy of K eq. (6).

    A row of ``X`` is a window flattened channel by channel: ``X[:, k*L:(k+1)*L]`` is
    channel k, so x(t) = ``X[:, t::L]`` (C values). With H hidden units (H = C in K):
    h(1) = tanh(b + U x(1)), h(t) = tanh(b + W h(t−1) + U x(t)), o = c + V h(T),
    ŷ = softmax(o); ŷ1 is the probability of the positive class ``classes_[1]``.
    ``decision_function`` = o1 − o2 (> 0 exactly when ŷ1 > 0.5, K Sec. II-A).

    Loss (K eq. 6): L = −(1/Σ_d v_d) Σ_d v_d·c_d·(w_rᵀy_d)·log ŷ_{d, class of d}, with
    v_d the sample weight (1 without weights, so 1/Σ v_d is K's 1/D), c_d = ``cost_fp``
    on negatives and ``cost_fn`` on positives, and w_r = [r, 1] (r on positives, y_d one-hot
    as in K). r = ``class_weight_ratio``, or when None the ratio of negatives to positives
    in the training data (K Sec. II-C; counted with the sample weights).

    Training: inputs are standardised per channel (weighted mean and std over the
    training windows and time steps) and that affine map is folded exactly into U and b,
    so the exported parameters act on the raw windows. Weights start uniform in
    ±1/√H, drawn from ``random_state``. Full-batch Adam in float64, on one torch thread:
    when the loss has not decreased by ``tol`` for ``n_iter_no_change`` steps the learning
    rate is halved (at most 4 times, then training stops), and never more than
    ``max_epochs`` steps; the parameters of least loss are kept. An integer
    ``random_state`` gives the same parameters bit for bit on the same machine.

    Parameters
    ----------
    n_channels : int
        C, the number of channels each window is made of (K: nch = 7 joint torques).
    hidden_size : int or None
        H; None means H = C (K Sec. II-A).
    class_weight_ratio : float or None
        r of K eq. (6); None: the negatives-to-positives ratio of the training data.
    cost_fp, cost_fn : float
        Costs of a false positive and of a false negative (S eq. 1), > 0.
    max_epochs : int
        Maximum number of Adam steps (full batch: one step per epoch).
    learning_rate : float
        Adam's initial step size.
    tol, n_iter_no_change :
        The plateau rule above.
    random_state : int, RandomState or None
        Seed of the initial weights.

    Attributes
    ----------
    U_ (H, C), W_ (H, H), b_ (H,), V_ (2, H), c_ (2,) : ndarray
        The exported parameters of :func:`core.scoring.elman_logits`.
    class_weight_ratio_ : float
        The r used.
    n_iter_ : int
        Adam steps taken.
    loss_ : float
        The least training loss (K eq. 6), that of the kept parameters.
    classes_ : ndarray of shape (2,)
    """

    kind: ClassVar[str] = "rnn"
    _exported: ClassVar[dict[str, str]] = {"U": "U_", "W": "W_", "b": "b_", "V": "V_", "c": "c_"}

    def __init__(
        self,
        n_channels: int = 1,
        hidden_size: int | None = None,
        class_weight_ratio: float | None = None,
        cost_fp: float = 1.0,
        cost_fn: float = 1.0,
        max_epochs: int = 500,
        learning_rate: float = 0.05,
        tol: float = 1e-5,
        n_iter_no_change: int = 20,
        random_state: Any = 0,
    ) -> None:
        self.n_channels = n_channels
        self.hidden_size = hidden_size
        self.class_weight_ratio = class_weight_ratio
        self.cost_fp = cost_fp
        self.cost_fn = cost_fn
        self.max_epochs = max_epochs
        self.learning_rate = learning_rate
        self.tol = tol
        self.n_iter_no_change = n_iter_no_change
        self.random_state = random_state

    def fit(self, X: Any, y: Any, sample_weight: Any = None) -> ElmanRNN:
        """Train on windows ``X`` (n × C·L, channel by channel) with labels ``y``."""
        n_channels = check_count("n_channels", self.n_channels)
        hidden = n_channels if self.hidden_size is None else check_count(
            "hidden_size", self.hidden_size)
        settings = _TrainSettings(
            hidden_size=hidden,
            max_epochs=check_count("max_epochs", self.max_epochs),
            learning_rate=check_positive("learning_rate", self.learning_rate),
            tol=check_positive("tol", self.tol, allow_zero=True),
            n_iter_no_change=check_count("n_iter_no_change", self.n_iter_no_change),
            seed=int(check_random_state(self.random_state).randint(np.iinfo(np.int32).max)),
        )
        ratio = None
        if self.class_weight_ratio is not None:
            ratio = check_positive("class_weight_ratio", self.class_weight_ratio)
        X, y_pm, costs, weights = self._validate_training_data(X, y, sample_weight)
        if X.shape[1] % n_channels:
            raise ValueError(
                f"X has {X.shape[1]} features, not a multiple of n_channels={n_channels}"
            )
        is_pos = y_pm > 0
        if ratio is None:
            ratio = float(weights[~is_pos].sum() / weights[is_pos].sum())
        seq = X.reshape(X.shape[0], n_channels, -1)
        mean, std = _channel_standardisation(seq, weights)
        scaled = (seq - mean[None, :, None]) / std[None, :, None]
        loss_weight = costs * np.where(is_pos, ratio, 1.0)
        params, self.n_iter_, self.loss_ = _train_elman(
            scaled, is_pos, loss_weight, float(weights.sum()), settings
        )
        # U (x − μ)/σ + b = (U/σ) x + (b − (U/σ) μ): exact on raw windows.
        self.U_ = params["U"] / std[None, :]
        self.b_ = params["b"] - self.U_ @ mean
        self.W_, self.V_, self.c_ = params["W"], params["V"], params["c"]
        self.class_weight_ratio_ = ratio
        return self

    def predict_proba(self, X: Any) -> np.ndarray:
        """[ŷ2, ŷ1] per row (K eq. 4), ordered as ``classes_`` (positive class last)."""
        check_is_fitted(self)
        half = 0.5 * self.decision_function(X)  # softmax of 2 logits: ŷ1 = σ(o1 − o2)
        return np.column_stack([0.5 * (1.0 - np.tanh(half)), 0.5 * (1.0 + np.tanh(half))])

    def logits(self, X: Any) -> np.ndarray:
        """o(T) per row (K eq. 3), as the numpy runtime computes it; shape (n, 2)."""
        check_is_fitted(self)
        X = validate_data(self, X, dtype=np.float64, reset=False)
        return elman_logits(self._params(), X)
