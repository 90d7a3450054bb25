"""The detector as dependency-free C99 (``model.c`` + ``model.h`` of a bundle, SPEC §4).

Generated from the fitted parameters (``static const`` arrays in ``model.c``): a
:c:type:`transient_detector` holds every buffer at a size fixed at compile time, so nothing
is allocated after :c:func:`transient_init`; only libm is used (``exp``, ``tanh``).
:c:func:`transient_push` takes one raw sample of the detector's channels (in the manifest's
``channels`` order), preprocesses the window ending there as the numpy runtime does
(offset removal ``baseline`` or ``window``, per-channel scale), scores it in float64 and
applies the same trigger as :class:`core.runtime.Trigger` (threshold, arming, refractory
period, mode ``first`` latched until :c:func:`transient_reset`); it returns 1 when the
sample triggers a detection. :c:func:`transient_score_window` scores one preprocessed window
(flattened channel by channel, as ``test_vectors.npz`` holds them).

Decision functions: linear wᵀx + b (Stolt et al. eqs. 2, 5, 6), discrete AdaBoost over
stumps (III-E-3), the Gaussian-kernel SVM (eq. 8) and the Elman RNN (Karlsson et al.
eqs. 1–4, score o1 − o2).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np

from .runtime import Detector

SOURCE, HEADER = "model.c", "model.h"
_PER_LINE = 4

_HEADER = """\
/* Transient detector ({kind}), generated from its fitted parameters. C99, libm only.
 * Channels, in this order: {channels}. Sample rate {rate} Hz.
 * Window: npre={npre}, npost={npost} ({length} samples); offset removal "{offset}".
 * Trigger: score > {threshold}; mode "{mode}"; refractory {refractory} samples;
 * arming {arming} samples. transient_push returns 1 exactly where the job's stream
 * replay, `transient detect` and transient_runtime.py's push() detect.
 */
#ifndef TRANSIENT_MODEL_H
#define TRANSIENT_MODEL_H

#define TRANSIENT_CHANNELS {width}
#define TRANSIENT_WINDOW {length}
#define TRANSIENT_FEATURES ({width} * {length})
#define TRANSIENT_BASELINE {baseline}

typedef struct {{
    double ring[TRANSIENT_WINDOW][TRANSIENT_CHANNELS]; /* raw samples, ring buffer */
    double baseline_sum[TRANSIENT_CHANNELS];
    double offset[TRANSIENT_CHANNELS];                 /* baseline mean, once known */
    double window[TRANSIENT_FEATURES];                 /* preprocessed, channel by channel */
    double score;                                      /* last score, NAN before a window */
    long long count;                                   /* samples since init or reset */
    long long next_allowed;                            /* first sample that may trigger */
    int latched;                                       /* mode "first": detected already */
}} transient_detector;

extern const char *const transient_channel_names[TRANSIENT_CHANNELS];

/* Prepare a detector (no allocation anywhere); the same as transient_reset. */
void transient_init(transient_detector *d);
/* A new stream: the next sample is a recording's first; unlatches mode "first". */
void transient_reset(transient_detector *d);
/* Feed one raw sample (TRANSIENT_CHANNELS values, in the order above).
 * Returns 1 when it triggers a detection, else 0. */
int transient_push(transient_detector *d, const double *sample);
/* The score of the window ending at the last pushed sample (NAN before a window). */
double transient_last_score(const transient_detector *d);
/* The score of one preprocessed window, TRANSIENT_FEATURES values channel by channel. */
double transient_score_window(const double *window);

#endif
"""

_PUSH = """\
const char *const transient_channel_names[TRANSIENT_CHANNELS] = {{{names}}};

static const double SCALE[TRANSIENT_CHANNELS] = {{{scale}}};
static const double THRESHOLD = {threshold};
static const long long REFRACTORY = {refractory};
static const long long ARMING = {arming};
static const int MODE_FIRST = {first};
static const int OFFSET_BASELINE = {by_baseline};

void transient_reset(transient_detector *d)
{{
    int k, j;
    for (j = 0; j < TRANSIENT_WINDOW; ++j)
        for (k = 0; k < TRANSIENT_CHANNELS; ++k)
            d->ring[j][k] = 0.0;
    for (k = 0; k < TRANSIENT_CHANNELS; ++k) {{
        d->baseline_sum[k] = 0.0;
        d->offset[k] = 0.0;
    }}
    d->score = NAN;
    d->count = 0;
    d->next_allowed = ARMING;
    d->latched = 0;
}}

void transient_init(transient_detector *d) {{ transient_reset(d); }}

double transient_last_score(const transient_detector *d) {{ return d->score; }}

/* The window ending at sample n, preprocessed into d->window (channel by channel). */
static void prepare_window(transient_detector *d, long long n)
{{
    int k, j;
    long long first = n - TRANSIENT_WINDOW + 1;
    for (k = 0; k < TRANSIENT_CHANNELS; ++k) {{
        double *x = d->window + k * TRANSIENT_WINDOW;
        double mean = 0.0;
        for (j = 0; j < TRANSIENT_WINDOW; ++j) {{
            const double raw = d->ring[(first + j) % TRANSIENT_WINDOW][k];
            x[j] = OFFSET_BASELINE ? (raw - d->offset[k]) * SCALE[k] : raw * SCALE[k];
            mean += x[j];
        }}
        if (!OFFSET_BASELINE) {{
            mean /= TRANSIENT_WINDOW;
            for (j = 0; j < TRANSIENT_WINDOW; ++j)
                x[j] -= mean;
        }}
    }}
}}

int transient_push(transient_detector *d, const double *sample)
{{
    int k;
    const long long n = d->count++;
    for (k = 0; k < TRANSIENT_CHANNELS; ++k) {{
        d->ring[n % TRANSIENT_WINDOW][k] = sample[k];
        if (OFFSET_BASELINE && n < TRANSIENT_BASELINE)
            d->baseline_sum[k] += sample[k];
    }}
    if (OFFSET_BASELINE && n + 1 == TRANSIENT_BASELINE)
        for (k = 0; k < TRANSIENT_CHANNELS; ++k)
            d->offset[k] = d->baseline_sum[k] / TRANSIENT_BASELINE;
    if (n + 1 < TRANSIENT_WINDOW || (OFFSET_BASELINE && n + 1 < TRANSIENT_BASELINE)) {{
        d->score = NAN;
        return 0;
    }}
    prepare_window(d, n);
    d->score = transient_score_window(d->window);
    if (!(d->score > THRESHOLD) || d->latched || n < d->next_allowed)
        return 0;
    d->next_allowed = n + REFRACTORY;
    d->latched = MODE_FIRST;
    return 1;
}}
"""


def _number(value: float) -> str:
    text = repr(float(value))
    if text in ("inf", "-inf", "nan"):
        raise ValueError(f"a parameter is not finite ({text}); it has no C export")
    return text if any(c in text for c in ".e") else text + ".0"


def _list(values: Iterable, fmt: Callable = _number) -> str:
    items = [fmt(v) for v in values]
    if not items:
        items = [fmt(0)]  # C has no empty arrays; the loops below never read this one
    lines = [", ".join(items[i : i + _PER_LINE]) for i in range(0, len(items), _PER_LINE)]
    return "\n    " + ",\n    ".join(lines) + "\n"


def _array(name: str, values: np.ndarray, ctype: str = "double") -> str:
    flat = np.asarray(values).reshape(-1)
    fmt = (lambda v: str(int(v))) if ctype == "int" else _number
    return f"static const {ctype} {name}[{max(flat.size, 1)}] = {{{_list(flat, fmt)}}};\n"


def _scalar(params, name: str) -> str:
    return _number(np.asarray(params[name], dtype=np.float64).reshape(-1)[0])


def _linear(p) -> str:
    coef = np.asarray(p["coef"], dtype=np.float64)
    return (_array("COEF", coef) + f"static const double INTERCEPT = {_scalar(p, 'intercept')};\n"
            + """
double transient_score_window(const double *x)
{
    double s = 0.0;
    int i;
    for (i = 0; i < TRANSIENT_FEATURES; ++i)
        s += COEF[i] * x[i];
    return s + INTERCEPT;
}
""")


def _stumps(p) -> str:
    feature = np.asarray(p["feature"]).reshape(-1)
    return (_array("FEATURE", feature, "int")
            + _array("STUMP_THRESHOLD", np.asarray(p["threshold"], dtype=np.float64))
            + _array("POLARITY", np.asarray(p["polarity"], dtype=np.float64))
            + _array("ALPHA", np.asarray(p["alpha"], dtype=np.float64))
            + f"#define N_STUMPS {feature.size}\n" + """
double transient_score_window(const double *x)
{
    double s = 0.0;
    int m;
    for (m = 0; m < N_STUMPS; ++m)
        s += ALPHA[m] * (x[FEATURE[m]] > STUMP_THRESHOLD[m] ? POLARITY[m] : -POLARITY[m]);
    return s;
}
""")


def _kernel(p) -> str:
    sv = np.asarray(p["support_vectors"], dtype=np.float64)
    return (_array("SUPPORT", sv) + _array("DUAL", np.asarray(p["dual_coef"], dtype=np.float64))
            + f"#define N_SUPPORT {sv.shape[0]}\n"
            + f"static const double LENGTH_SCALE = {_scalar(p, 'length_scale')};\n"
            + f"static const double INTERCEPT = {_scalar(p, 'intercept')};\n" + """
/* ||x - z||^2 in four partial sums: one running sum would wait on every addition. */
static double squared_distance(const double *x, const double *z)
{
    double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0, d;
    int f = 0;
    for (; f + 4 <= TRANSIENT_FEATURES; f += 4) {
        d = x[f] - z[f];
        s0 += d * d;
        d = x[f + 1] - z[f + 1];
        s1 += d * d;
        d = x[f + 2] - z[f + 2];
        s2 += d * d;
        d = x[f + 3] - z[f + 3];
        s3 += d * d;
    }
    for (; f < TRANSIENT_FEATURES; ++f) {
        d = x[f] - z[f];
        s0 += d * d;
    }
    return (s0 + s1) + (s2 + s3);
}

double transient_score_window(const double *x)
{
    double s = 0.0;
    int i;
    for (i = 0; i < N_SUPPORT; ++i)
        s += DUAL[i] * exp(-squared_distance(x, SUPPORT + (long)i * TRANSIENT_FEATURES)
                           / LENGTH_SCALE);
    return s + INTERCEPT;
}
""")


def _elman(p) -> str:
    U = np.asarray(p["U"], dtype=np.float64)
    return (_array("U", U) + _array("W", np.asarray(p["W"], dtype=np.float64))
            + _array("B", np.asarray(p["b"], dtype=np.float64))
            + _array("V", np.asarray(p["V"], dtype=np.float64))
            + _array("C", np.asarray(p["c"], dtype=np.float64))
            + f"#define HIDDEN {U.shape[0]}\n" + """
/* h(1) = tanh(b + U x(1)); h(t) = tanh(b + W h(t-1) + U x(t)); score = o1 - o2,
 * o = c + V h(T); x(t) is sample t of every channel. */
double transient_score_window(const double *x)
{
    double h[HIDDEN], next[HIDDEN], o0, o1;
    int t, i, k;
    for (t = 0; t < TRANSIENT_WINDOW; ++t) {
        for (i = 0; i < HIDDEN; ++i) {
            double a = B[i];
            for (k = 0; k < TRANSIENT_CHANNELS; ++k)
                a += U[i * TRANSIENT_CHANNELS + k] * x[k * TRANSIENT_WINDOW + t];
            if (t > 0)
                for (k = 0; k < HIDDEN; ++k)
                    a += W[i * HIDDEN + k] * h[k];
            next[i] = tanh(a);
        }
        for (i = 0; i < HIDDEN; ++i)
            h[i] = next[i];
    }
    o0 = C[0];
    o1 = C[1];
    for (i = 0; i < HIDDEN; ++i) {
        o0 += V[i] * h[i];
        o1 += V[HIDDEN + i] * h[i];
    }
    return o0 - o1;
}
""")


_SCORERS: dict[str, Callable] = {
    "ls": _linear, "primal_svm": _linear, "boost": _stumps, "dual_svm": _kernel, "rnn": _elman,
}


def _settings(det: Detector) -> dict:
    return {
        # the names go into a comment: a "*/" in one must not end it
        "kind": det.kind, "channels": ", ".join(det.channels).replace("*/", "* /"),
        "rate": det.sample_rate_hz,
        "npre": det.npre, "npost": det.npost, "length": det.window_length,
        "offset": det.preprocessing.offset, "threshold": _number(det.threshold),
        "mode": det.mode, "refractory": det.refractory, "arming": det.arming,
        "width": len(det.channels), "baseline": det.preprocessing.baseline_samples,
    }


def c_header(detector: Detector) -> str:
    """``model.h``: sizes, the detector's state and the five functions."""
    return _HEADER.format(**_settings(detector))


def c_source(detector: Detector) -> str:
    """``model.c``: the parameters as constants, the decision function, push and reset."""
    try:
        scorer = _SCORERS[detector.kind]
    except KeyError:
        raise ValueError(f"kind {detector.kind!r} has no C export") from None
    s = _settings(detector)
    names = ", ".join('"' + c.replace("\\", "\\\\").replace('"', '\\"') + '"'
                      for c in detector.channels)
    scale = ", ".join(_number(v) for v in detector.preprocessing.scale[
        list(detector.channel_indices)])
    head = (f"/* Transient detector ({s['kind']}): see model.h. Generated; do not edit. */\n"
            '#include <math.h>\n#include "model.h"\n\n')
    push = _PUSH.format(names=names, scale=scale, threshold=s["threshold"],
                        refractory=s["refractory"], arming=s["arming"],
                        first=int(detector.mode == "first"),
                        by_baseline=int(detector.preprocessing.offset == "baseline"))
    return head + scorer(detector.params) + "\n" + push
