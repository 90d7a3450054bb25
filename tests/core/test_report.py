"""The training report (SPEC §5 GET /v1/jobs/{id}/report): one self-contained HTML page."""

from __future__ import annotations

import base64
import itertools
import re
from html.parser import HTMLParser

import numpy as np
import pytest

from core.config import DetectorConfig, Settings
from core.fitting import fit_detector
from core.recordings import Dataset, Recording
from core.report import render_report
from core.report._search_figures import JITTER, subset_jitter
from core.simulation import simulate

# user-chosen names: one is HTML, one is a broken matplotlib formula
CHANNELS = ("Fx", "Fy", "Fz", "$\\frac$", "Ty", "<script>")
INITIALS = ("ls", "boost", "ls+boost")
N_MAX, MAX_CHANNELS, SEEDS = 30, 4, 3
VOID = {"meta", "img", "br", "hr", "link", "input"}
PNG = b"\x89PNG\r\n\x1a\n"


def _mean_costs(rng: np.random.Generator, level: float) -> tuple[float, list[float]]:
    costs = [round(float(max(level + rng.normal(0.0, 1.0), 0.0)), 1) for _ in range(SEEDS)]
    return float(np.mean(costs)), costs


def _flag_best(rows: list[dict], key, score: str) -> None:
    groups: dict = {}
    for row in rows:
        groups.setdefault(key(row), []).append(row)
    for group in groups.values():
        min(group, key=lambda r: r[score])["best"] = True


def _channel_stage(rng) -> list[dict]:
    rows = []
    for initial in INITIALS:
        for size in range(1, len(CHANNELS) + 1):
            for subset in itertools.combinations(CHANNELS, size):
                cost, costs = _mean_costs(rng, 10.0 / size + (size > 4) * 2.0)
                rows.append({"initial": initial, "channels": list(subset), "n_channels": size,
                             "npre": N_MAX, "npost": N_MAX, "cost": cost, "costs": costs,
                             "best": False})
    _flag_best([r for r in rows if r["n_channels"] <= MAX_CHANNELS],
               lambda r: (r["initial"], r["n_channels"]), "cost")
    return rows


def _sweep(rng, configs, name: str, penalised: str, fixed: dict) -> list[dict]:
    rows = []
    for config in configs:
        for n in range(N_MAX + 1):
            cost, costs = _mean_costs(rng, 8.0 * np.exp(-n / 4.0))
            extra = 0.09 * n * n if name == "npost" else 0.5 * n
            window = {"npre": N_MAX, "npost": n} if name == "npost" else {
                "npre": n, "npost": fixed[config["initial"], tuple(config["channels"])]}
            rows.append({**config, **window, "cost": cost, "costs": costs,
                         penalised: cost + extra, "best": False})
    _flag_best(rows, lambda r: (r["initial"], tuple(r["channels"])), penalised)
    return rows


def _svm_point(rng, config, kind, P, length, grid) -> dict:
    level = (1.0 + 0.5 * (np.log10(P) - 1) ** 2 + 0.7 * (np.log10(length) - 2) ** 2
             if kind == "dual_svm" else 3.0 + (np.log10(P) - 0.5) ** 2)
    cost, costs = _mean_costs(rng, level)
    return {**config, "kind": kind, "P": float(P), "length_scale": length, "grid": grid,
            "cost": cost, "costs": costs, "best": False}


def _svm_stage(rng, configs) -> list[dict]:
    rows = []
    for config in configs:
        primal = [_svm_point(rng, config, "primal_svm", P, None, "coarse")
                  for P in np.logspace(-3, 3, 7)]
        best = min(primal, key=lambda r: r["cost"])["P"]
        primal += [_svm_point(rng, config, "primal_svm", best * 10 ** d, None, "refined")
                   for d in (-2 / 3, -1 / 3, 1 / 3, 2 / 3)]
        dual = [_svm_point(rng, config, "dual_svm", P, float(length), "coarse")
                for P in np.logspace(-2, 4, 7) for length in np.logspace(0, 4, 5)]
        top = min(dual, key=lambda r: r["cost"])
        dual += [_svm_point(rng, config, "dual_svm", top["P"] * 10 ** a,
                            top["length_scale"] * 10 ** b, "refined")
                 for a in (-0.5, 0.0, 0.5) for b in (-0.5, 0.0, 0.5) if (a, b) != (0, 0)]
        rows += primal + dual
    _flag_best(rows, lambda r: (r["initial"], tuple(r["channels"]), r["kind"]), "cost")
    return rows


def _selection(svm: list[dict]) -> list[dict]:
    best = [r for r in svm if r["best"]]
    rows = []
    for initial, kind in itertools.product(INITIALS, ("primal_svm", "dual_svm")):
        r = min((b for b in best if b["initial"] == initial and b["kind"] == kind),
                key=lambda b: (b["cost"], b["n_channels"]))
        params = {"P": r["P"]} | ({"length_scale": r["length_scale"]} if r["length_scale"]
                                  else {})
        rows.append({k: r[k] for k in ("kind", "initial", "channels", "n_channels", "npre",
                                       "npost", "cost")} | {"params": params, "selected": False})
    min(rows, key=lambda r: r["cost"])["selected"] = True
    return rows


def staged_result(selected: dict) -> dict:
    """A deterministic result of the staged search of S III-F over six channels: 63 subsets
    × 3 initial trainings, npost and npre 0..30, a coarse + refined SVM grid."""
    rng = np.random.default_rng(0)
    channels = _channel_stage(rng)
    configs = [{k: r[k] for k in ("initial", "channels", "n_channels")}
               for r in channels if r["best"]]
    npost = _sweep(rng, configs, "npost", "j1", {})
    chosen = {(r["initial"], tuple(r["channels"])): r["npost"] for r in npost if r["best"]}
    npre = _sweep(rng, configs, "npre", "j2", chosen)
    windows = [{k: r[k] for k in ("initial", "channels", "n_channels", "npre", "npost")}
               for r in npre if r["best"]]
    svm = _svm_stage(rng, windows)
    stages = [("channels", channels), ("npost", npost), ("npre", npre), ("svm", svm),
              ("selection", _selection(svm))]
    return {
        "spec": {"event": "snap", "procedure": "staged", "profile": "quick", "seed": 0,
                 "settings": Settings().to_dict(),
                 "stage_settings": {"channels": {"n_max": N_MAX, "max_channels": MAX_CHANNELS},
                                    "npost": {"p1": 0.09}, "npre": {"p2": 0.5}}},
        "stages": [{"name": name, "title": f"Stage {name}", "rows": rows}
                   for name, rows in stages],
        "selected": selected,
        "timings": {"channels": 12.5, "svm": 30.25},
    }


K_TABLE_ONE = [  # K Table I: (stage, npre, npost, TP, TN, FP, FN, P, R, F1, ratio)
    ("rnn_grow", 1, 1, 20, 500, 0, 5, 1.0, 0.80, 0.89, 20),
    ("rnn_grow", 2, 2, 22, 500, 0, 3, 1.0, 0.88, 0.94, 20),
    ("rnn_grow", 3, 3, 23, 498, 2, 2, 0.92, 0.92, 0.92, 20),
    ("rnn_grow", 4, 4, 23, 500, 0, 2, 1.0, 0.92, 0.96, 20),
    ("rnn_grow", 5, 5, 25, 500, 0, 0, 1.0, 1.0, 1.0, 20),
    ("rnn_lower", 5, 4, 25, 500, 0, 0, 1.0, 1.0, 1.0, 20),
    ("rnn_lower", 5, 3, 25, 500, 0, 0, 1.0, 1.0, 1.0, 20),
    ("rnn_lower", 5, 2, 22, 500, 0, 3, 1.0, 0.88, 0.94, 20),
    ("rnn_final", 5, 3, 25, 2500, 0, 0, 1.0, 1.0, 1.0, 100),
]


def rnn_result(selected: dict) -> dict:
    keys = ("npre", "npost", "tp", "tn", "fp", "fn", "precision", "recall", "f1", "ratio")
    stages: dict[str, list] = {}
    for name, *values in K_TABLE_ONE:
        stages.setdefault(name, []).append(dict(zip(keys, values, strict=True)))
    return {
        "spec": {"event": "snap", "procedure": "rnn", "profile": "quick", "seed": 0,
                 "settings": Settings().to_dict(), "stage_settings": {}},
        "stages": [{"name": n, "title": n, "rows": rows} for n, rows in stages.items()],
        "selected": selected | {"kind": "rnn", "initial": None, "npre": 5, "npost": 3},
    }


def _renamed(dataset: Dataset) -> Dataset:
    recordings = tuple(Recording(r.name, r.data, CHANNELS, r.sample_rate_hz, r.group, r.events)
                       for r in dataset)
    return Dataset(recordings, name="simulated <i>snap</i>")


@pytest.fixture(scope="module")
def fitted():
    dataset = _renamed(simulate("snap", parts=6, per_part=3))
    return dataset, fit_detector(dataset, "snap", DetectorConfig("ls", ("Fz", "Ty"), 8, 2))


@pytest.fixture(scope="module")
def staged_html(fitted) -> str:
    dataset, fit = fitted
    validation = dataset.select(fit.validation_names).recordings[0]
    hostile = Recording("<b>part03</b>.csv", validation.data, validation.channels,
                        validation.sample_rate_hz, validation.group, validation.events)
    return render_report(staged_result(fit.selected("ls")), dataset=dataset,
                         train_names=fit.train_names, detector=fit.detector,
                         baseline=fit.baseline, replay_recording=hostile, label="snap")


class _Page(HTMLParser):
    """Checks that tags balance and collects images, headings and table rows."""

    def __init__(self) -> None:
        super().__init__()
        self.stack: list[str] = []
        self.errors: list[str] = []
        self.images: list[str] = []
        self.h2: list[str] = []
        self.rows: list[list[str]] = []
        self.tables: list[tuple[str, list[list[str]]]] = []  # (caption, body rows)
        self._text: list[str] | None = None
        self._cell: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.images.append(dict(attrs)["src"])
        if tag not in VOID:
            self.stack.append(tag)
        if tag in ("h2", "caption"):
            self._text = []
        if tag == "table":
            self.tables.append(("", []))
        if tag == "tr":
            self.rows.append([])
            self.tables[-1][1].append(self.rows[-1])
        if tag in ("td", "th"):
            self._cell = []

    def handle_endtag(self, tag):
        if not self.stack or self.stack.pop() != tag:
            self.errors.append(f"unbalanced </{tag}>")
        if tag == "h2" and self._text is not None:
            self.h2.append("".join(self._text))
        if tag == "caption" and self._text is not None:
            self.tables[-1] = ("".join(self._text), self.tables[-1][1])
        if tag in ("h2", "caption"):
            self._text = None
        if tag in ("td", "th") and self._cell is not None:
            self.rows[-1].append("".join(self._cell))
            self._cell = None

    def handle_data(self, data):
        for sink in (self._text, self._cell):
            if sink is not None:
                sink.append(data)


def _parse(page: str) -> _Page:
    parser = _Page()
    parser.feed(page)
    parser.close()
    assert not parser.errors and not parser.stack, (parser.errors, parser.stack)
    return parser


def _assert_self_contained(page: str) -> None:
    assert page.startswith("<!DOCTYPE html>") and page.count("<html") == 1
    assert page.rstrip().endswith("</html>")
    text = re.sub(r"data:image/png;base64,[A-Za-z0-9+/=]+", "", page)
    assert "http:" not in text and "https:" not in text and "//" not in text
    assert not re.search(r"src\s*=\s*(?![\"']?data:image/png;base64,)", page)
    assert "<script" not in page.lower() and "<link" not in page.lower()


def test_a_staged_report_is_one_self_contained_page_with_the_papers_plots(staged_html):
    _assert_self_contained(staged_html)
    page = _parse(staged_html)
    for heading in ("Selected detector", "Job specification", "Training recordings",
                    "Channel subsets", "Window sizes", "Initial training", "SVM grid", "Selection",
                    "Validation replay"):
        assert any(h.startswith(heading) for h in page.h2), (heading, page.h2)
    # aligned, channels, windows, 4 SVM grids, replay
    assert len(page.images) >= 8
    for src in page.images:
        assert base64.b64decode(src.removeprefix("data:image/png;base64,")).startswith(PNG)
    assert len(staged_html.encode()) < 2_000_000
    assert "S Table I:" in staged_html and "S Table II:" in staged_html


def test_user_strings_are_escaped(staged_html):
    assert "&lt;script&gt;" in staged_html
    assert "&lt;b&gt;part03&lt;/b&gt;.csv" in staged_html
    assert "simulated &lt;i&gt;snap&lt;/i&gt;" in staged_html
    assert "<b>" not in staged_html and "<i>" not in staged_html


def _table(page: _Page, caption: str) -> list[list[str]]:
    found = [rows for cap, rows in page.tables if cap.startswith(caption)]
    assert len(found) == 1, caption
    return found[0][1:]  # without the header row


def test_the_tables_follow_s_tables_one_and_two(staged_html):
    page = _parse(staged_html)
    table_one = _table(page, "S Table I:")
    assert len(table_one) == len(INITIALS) * MAX_CHANNELS
    assert [(r[0], int(r[1])) for r in table_one[:MAX_CHANNELS]] == [
        ("Least squares", n) for n in range(1, MAX_CHANNELS + 1)]
    assert all(0 <= int(r[4]) <= N_MAX and 0 <= int(r[6]) <= N_MAX for r in table_one)
    table_two = _table(page, "S Table II:")
    assert [(r[0], r[1]) for r in table_two[:2]] == [
        ("Least squares", "Primal SVM"), ("Least squares", "Dual SVM")]
    assert len(table_two) == len(INITIALS) * 2
    assert table_two[0][7] == "–"  # the primal SVM has no length scale
    selection = _table(page, "Candidates of the selection")
    assert sum(r[-1] == "yes" for r in selection) == 1


def test_an_rnn_report_renders_k_table_one_and_no_channel_stage(fitted):
    dataset, fit = fitted
    page_html = render_report(rnn_result(fit.selected()), dataset=dataset,
                              train_names=fit.train_names, detector=fit.detector,
                              baseline=None, label="snap")
    _assert_self_contained(page_html)
    page = _parse(page_html)
    assert any(h.startswith("RNN window search") for h in page.h2)
    assert not any(h.startswith(("Channel subsets", "SVM grid", "Window sizes"))
                   for h in page.h2)
    assert "K Table I" in page_html
    k_rows = _table(page, "K Table I")
    assert len(k_rows) == len(K_TABLE_ONE)
    # the effective ratio: a dash for a result from before it was recorded
    assert k_rows[-1] == ["final", "5", "3", "25", "2500", "0", "0", "1", "1", "1", "100", "–"]
    assert len(page.images) >= 3  # aligned, RNN metrics, replay


def test_absent_stages_and_detector_degrade_gracefully(fitted):
    dataset, _ = fitted
    result = {"spec": {}, "stages": [{"name": "custom", "title": "<Custom> stage",
                                      "rows": [{"a": 1, "b": "<x>"}]}]}
    page_html = render_report(result, dataset=dataset, train_names=(), label="snap")
    _assert_self_contained(page_html)
    page = _parse(page_html)
    assert "&lt;Custom&gt; stage" in page_html and "&lt;x&gt;" in page_html
    assert "Validation replay" not in page.h2
    assert "No detector was selected." in page_html


def test_subset_jitter_is_small_and_deterministic():
    values = [subset_jitter(s) for s in itertools.combinations(CHANNELS, 2)]
    assert values == [subset_jitter(s) for s in itertools.combinations(CHANNELS, 2)]
    assert max(map(abs, values)) <= JITTER and len(set(values)) == len(values)


def test_a_result_without_best_flags_is_reduced_as_the_search_would(fitted):
    dataset, fit = fitted
    result = staged_result(fit.selected("ls"))
    for entry in result["stages"]:
        for row in entry["rows"]:
            row.pop("best", None)
    result["stages"] = [s for s in result["stages"] if s["name"] in ("channels", "svm")]
    page = _parse(render_report(result, dataset=dataset, train_names=fit.train_names,
                                label="snap"))
    # every size 1..6 gets its best subset; no window stages, so npre/npost are missing
    assert len(_table(page, "S Table I:")) == len(INITIALS) * len(CHANNELS)
    assert len(_table(page, "S Table II:")) == len(INITIALS) * 2
    assert not any(h.startswith("Window sizes") for h in page.h2)
    assert any(h.startswith("Initial training") for h in page.h2)


def test_the_report_plots_the_threshold_curve_with_the_chosen_point(fitted):
    dataset, fit = fitted
    selected = fit.selected("ls")
    assert len(selected["threshold_curve"]) >= 2
    result = staged_result(selected)
    result["spec"]["settings"] = {**result["spec"]["settings"], "max_false_alarms_per_hour": 2.0}
    page_html = render_report(result, dataset=dataset, train_names=fit.train_names,
                              label="snap")
    _assert_self_contained(page_html)
    page = _parse(page_html)
    assert "Operating point" in page.h2
    assert "budget of 2 false alarms per hour" in page_html
    without = render_report(staged_result(selected | {"threshold_curve": None}),
                            dataset=dataset, train_names=fit.train_names, label="snap")
    assert "Operating point" not in _parse(without).h2
