"""Labels as other tools write them (SPEC §2): the one parser of events and attributes.

Every way labels come in — ``labels.json`` of a folder or zip, the ``events`` and
``attributes`` fields of an upload, a ``PATCH`` — goes through these functions, so the
same input is accepted or refused the same way everywhere.

- An event gives ``label`` and ``index`` (sample), ``t`` (seconds from the first sample)
  or both; both must agree to within half a sample period.
- Keys the format does not know, on an event or a recording, are kept as that object's
  ``attributes``: JSON scalars (string, number, boolean, null). A non-scalar is an error
  naming the key. An explicit ``attributes`` object is merged with them.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .model import Event, RecordingError

#: The keys of an event; every other key is an attribute.
EVENT_KEYS = frozenset({"label", "index", "t", "attributes"})
#: Longest label and attribute key accepted.
MAX_NAME = 100

Scalar = str | int | float | bool | None


@dataclass(frozen=True)
class EventSpec:
    """An event as given: its label, ``index`` and/or ``t`` (seconds) and its attributes."""

    label: str
    index: int | None
    t: float | None
    attributes: Mapping[str, Scalar] = field(default_factory=dict, hash=False)


def attributes_of(obj: Mapping, known: Collection[str], *, file: str | None,
                  where: str = "") -> dict[str, Scalar]:
    """The attributes of a labels object: its unknown keys plus its ``attributes`` object.

    An unknown key that looks like a misspelt known one (``resampel``) is refused rather
    than kept. ``where`` prefixes the field named in errors (e.g. ``events[2].``).
    """
    out: dict[str, Scalar] = {}
    explicit = obj.get("attributes")
    if explicit is not None:
        if not isinstance(explicit, Mapping):
            raise RecordingError(f"attributes must be an object, got {kind(explicit)}",
                                 file=file, field=f"{where}attributes")
        out.update(check_attributes(explicit, file=file, where=f"{where}attributes."))
    extra = {key: value for key, value in obj.items()
             if key not in known and key != "attributes"}
    for key in extra:
        near = difflib.get_close_matches(str(key), sorted(known), n=1, cutoff=0.8)
        if near:
            raise RecordingError(f"unknown key {short(key)}: did you mean {near[0]!r}? (other "
                                 "keys are kept as attributes)", file=file,
                                 field=f"{where}{key}")
    for key, value in check_attributes(extra, file=file, where=where).items():
        if key in out and out[key] != value:
            raise RecordingError(f"attribute {key!r} is given twice with different values",
                                 file=file, field=f"{where}{key}")
        out[key] = value
    return out


def check_attributes(values: object, *, file: str | None, where: str = "attributes."
                     ) -> dict[str, Scalar]:
    """``values`` as a dict of JSON scalars, else an error naming the first bad key."""
    if not isinstance(values, Mapping):
        raise RecordingError(f"attributes must be a JSON object, got {kind(values)}",
                             file=file, field=where.rstrip("."))
    out: dict[str, Scalar] = {}
    for key, value in values.items():
        if not isinstance(key, str) or not key.strip() or len(key) > MAX_NAME:
            raise RecordingError(f"attribute name {short(key)} must be a non-blank string "
                                 f"of at most {MAX_NAME} characters", file=file,
                                 field=f"{where}{key}")
        if isinstance(value, np.generic):
            value = value.item()
        if isinstance(value, float) and not math.isfinite(value):
            raise RecordingError(f"attribute {key!r} must be finite, got {value!r}",
                                 file=file, field=f"{where}{key}")
        if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 1 << 63:
            raise RecordingError(f"attribute {key!r} does not fit in 64 bits", file=file,
                                 field=f"{where}{key}")
        if value is not None and not isinstance(value, str | int | float | bool):
            raise RecordingError(
                f"attribute {key!r} must be a JSON scalar (string, number, boolean or "
                f"null), got {kind(value)}", file=file, field=f"{where}{key}")
        out[key] = value
    return out


def parse_events(events: object, file: str | None,
                 prefix: str = "events") -> tuple[EventSpec, ...]:
    """Check the structure of an events list; fields are named ``events[k].key``."""
    if isinstance(events, str | bytes) or not isinstance(events, Sequence):
        raise RecordingError(f"events must be a list, got {kind(events)}", file=file,
                             field=prefix)
    return tuple(_parse_event(event, file, f"{prefix}[{k}]") for k, event in enumerate(events))


def _parse_event(event: object, file: str | None, where: str) -> EventSpec:
    if not isinstance(event, Mapping):
        raise RecordingError(f"an event must be an object, got {kind(event)}", file=file,
                             field=where)
    label = event.get("label")
    if not isinstance(label, str) or not label.strip() or len(label) > MAX_NAME:
        raise RecordingError(
            "missing label" if label is None
            else f"label must be a non-blank string of at most {MAX_NAME} characters, "
                 f"got {short(label)}",
            file=file, field=f"{where}.label",
        )
    index = event.get("index")
    t = event.get("t")
    if index is None and t is None:
        raise RecordingError("give index (sample) or t (seconds from the first sample)",
                             file=file, field=where)
    if index is not None:
        if isinstance(index, bool) or not isinstance(index, int | np.integer):
            raise RecordingError(f"index must be an integer, got {short(index)}",
                                 file=file, field=f"{where}.index")
        index = int(index)
    if t is not None:
        if isinstance(t, bool) or not isinstance(t, int | float | np.integer | np.floating):
            raise RecordingError(f"t must be a number of seconds, got {short(t)}",
                                 file=file, field=f"{where}.t")
        try:
            t = float(t)
        except OverflowError:
            t = math.inf
        if not math.isfinite(t):
            raise RecordingError(f"t must be finite, got {short(event['t'])}", file=file,
                                 field=f"{where}.t")
    return EventSpec(label, index, t, attributes_of(event, EVENT_KEYS, file=file,
                                                    where=f"{where}."))


def resolve_events(specs: Sequence[EventSpec], n_samples: int, sample_rate_hz: float,
                   file: str | None, prefix: str = "events",
                   t0: float = 0.0) -> tuple[Event, ...]:
    """Sample indices of the events: ``index``, or the sample nearest to ``t * rate``.

    ``t`` counts seconds from the first sample. A ``t`` that lies outside the recording
    that way but inside it on the file's own clock (``t0``, the time column's first
    value, e.g. epoch stamps of a bag) is read on that clock. When an event gives both,
    the position of ``t`` must be within half a sample of ``index``.
    """
    resolved: list[Event] = []
    seen: dict[tuple[str, int], int] = {}
    last = n_samples - 1
    for k, spec in enumerate(specs):
        where = f"{prefix}[{k}]"
        index = spec.index
        if spec.t is not None:
            position = spec.t * sample_rate_hz
            if not -0.5 <= position < n_samples - 0.5 and t0:
                on_clock = (spec.t - t0) * sample_rate_hz
                position = on_clock if -0.5 <= on_clock < n_samples - 0.5 else position
            if index is not None and abs(position - index) > 0.5:
                raise RecordingError(
                    f"index {index} and t {spec.t!r} s disagree: at {sample_rate_hz:g} Hz "
                    f"t is sample {position:.6g}, more than half a sample from the index",
                    file=file, field=where)
            if index is None:
                if not -0.5 <= position < n_samples - 0.5:
                    raise RecordingError(
                        f"event t = {spec.t!r} s lies outside the recording "
                        f"(0 … {last / sample_rate_hz:g} s from the first sample"
                        + (f", {t0:g} … {t0 + last / sample_rate_hz:g} s on the file's "
                           "clock)" if t0 else ")"),
                        file=file, field=f"{where}.t")
                index = math.floor(position + 0.5)  # nearest sample, halves round up
        if not 0 <= index <= last:
            raise RecordingError(f"event index {index} out of range 0..{last}", file=file,
                                 field=f"{where}.index")
        key = (spec.label, index)
        if key in seen:
            raise RecordingError(
                f"duplicate event {spec.label!r} at sample {index} (same as "
                f"{prefix}[{seen[key]}])", file=file, field=where)
        seen[key] = k
        resolved.append(Event(spec.label, index, dict(spec.attributes)))
    return tuple(resolved)


def event_dicts(events: Sequence[Event]) -> list[dict]:
    """Events as JSON objects: ``{label, index}`` plus ``attributes`` when there are some."""
    out = []
    for e in events:
        item: dict = {"label": e.label, "index": e.index}
        if e.attributes:
            item["attributes"] = dict(e.attributes)
        out.append(item)
    return out


def kind(value: object) -> str:
    """A JSON value's kind in words, for error messages."""
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean",
            type(None): "null"}.get(type(value), type(value).__name__)


def short(value: object, n: int = 60) -> str:
    """``repr(value)`` cut to ``n`` characters."""
    text = repr(value)
    return text if len(text) <= n else text[: n - 1] + "…"
