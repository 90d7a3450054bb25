"""Data as other tools write it, through every door: ``transient train DIR``'s reader
(``load_folder``), zip import and single upload, on SQLite and PostgreSQL. Accepted
cases give the same recordings everywhere; refused ones a problem naming the field and
nothing stored. Then labels that change only on purpose (200, 409 "use PATCH", PATCH
validated as upload) and export → import round trips."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from api.keys import create_workspace_with_key
from core.recordings import LABELS_FILE, RecordingError, load_folder
from tests.api.helpers import counts

RATE = 250.0
N = 40
REFERENCE = "ref.csv"


def table(n: int = N, rate: float = RATE, *, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(times in s, samples n×2): a smooth signal so that resampling is well behaved."""
    t = np.arange(n) / rate
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0, 1, 2)
    data = np.stack([np.sin(2 * np.pi * 5 * t + phase[0]), np.cos(2 * np.pi * 3 * t + phase[1])],
                    axis=1)
    return t, data


def csv_text(header: list[str], columns: list[np.ndarray], delimiter: str = ",") -> bytes:
    lines = [delimiter.join(header)]
    for row in zip(*columns, strict=True):
        lines.append(delimiter.join(repr(float(v)) for v in row))
    return ("\n".join(lines) + "\n").encode()


def plain_csv(delimiter: str = ",", *, n: int = N, rate: float = RATE) -> bytes:
    t, data = table(n, rate)
    return csv_text(["t", "Fx", "Fy"], [t, data[:, 0], data[:, 1]], delimiter)


def timed_csv(name: str, unit_scale: float) -> bytes:
    t, data = table()
    return csv_text([name, "Fx", "Fy"], [np.round(t / unit_scale, 6), data[:, 0], data[:, 1]])


def mapped_csv() -> bytes:
    t, data = table()
    return csv_text(["time", "force_y", "junk", "force_x"],
                    [t, data[:, 1], np.zeros(N), data[:, 0]])


def ev(label: str = "snap", **kw) -> dict:
    return {"label": label, **kw}


# (id, file bytes, labels entry without "file", expected) — expected is either
# {"events": [...], "attributes": {...}, "n": samples} or ("refused", field suffix, words)
CASES = [
    ("both-keys-consistent", plain_csv(), {"events": [ev(index=10, t=0.04)]},
     {"events": [{"label": "snap", "index": 10}], "attributes": {}, "n": N}),
    ("both-keys-inconsistent", plain_csv(), {"events": [ev(index=10, t=0.1)]},
     ("refused", "events[0]", ["10", "0.1"])),
    ("extra-keys-both-levels", plain_csv(),
     {"operator": "anna", "take": 3, "calibrated": True,
      "events": [ev(index=5, symbol="N", confidence=0.9, note=None)]},
     {"events": [{"label": "snap", "index": 5,
                  "attributes": {"symbol": "N", "confidence": 0.9, "note": None}}],
      "attributes": {"operator": "anna", "take": 3, "calibrated": True}, "n": N}),
    ("event-attribute-not-scalar", plain_csv(), {"events": [ev(index=5, tags=["a", "b"])]},
     ("refused", "events[0].tags", ["tags"])),
    ("recording-attribute-not-scalar", plain_csv(), {"notes": {"a": 1}, "events": []},
     ("refused", "notes", ["notes"])),
    ("no-events", plain_csv(), {"events": []}, {"events": [], "attributes": {}, "n": N}),
    ("events-left-out", plain_csv(), {}, {"events": [], "attributes": {}, "n": N}),
    ("semicolons", plain_csv(";"), {"events": [ev(index=3)]},
     {"events": [{"label": "snap", "index": 3}], "attributes": {}, "n": N}),
    ("tabs", plain_csv("\t"), {"events": [ev(t=0.012)]},
     {"events": [{"label": "snap", "index": 3}], "attributes": {}, "n": N}),
    *[(f"time-column-{unit}", timed_csv(f"time_{unit}", scale),
       {"time_column": f"time_{unit}", "time_unit": unit, "events": [ev(t=0.08)]},
       {"events": [{"label": "snap", "index": 20}], "attributes": {}, "n": N})
      for unit, scale in (("s", 1.0), ("ms", 1e-3), ("us", 1e-6), ("ns", 1e-9))],
    ("time-column-missing", timed_csv("time_ms", 1e-3),
     {"time_column": "time", "time_unit": "ms", "events": []},
     ("refused", "time_column", ["'time'", "'time_ms'"])),
    ("time-unit-unknown", timed_csv("time_ms", 1e-3),
     {"time_column": "time_ms", "time_unit": "minutes", "events": []},
     ("refused", "time_unit", ["minutes", "ms"])),
    ("channel-map", mapped_csv(),
     {"time_column": "time", "channel_map": {"force_x": "Fx", "force_y": "Fy"},
      "events": [ev(index=7)]},
     {"events": [{"label": "snap", "index": 7}], "attributes": {}, "n": N}),
    ("channel-map-wrong-column", mapped_csv(),
     {"time_column": "time", "channel_map": {"fx": "Fx", "force_y": "Fy"}, "events": []},
     ("refused", "channel_map", ["'fx'", "'force_x'"])),
    ("500-into-250-resampled", plain_csv(n=2 * N, rate=500.0),
     {"resample": True, "events": [ev(index=20), ev("slip", t=0.048)]},
     {"events": [{"label": "snap", "index": 10}, {"label": "slip", "index": 12}],
      "attributes": {}, "n": N}),
    ("500-into-250-refused", plain_csv(n=2 * N, rate=500.0), {"events": [ev(index=20)]},
     ("refused", "resample", ["500", "250", "resample"])),
]
IDS = [c[0] for c in CASES]
_NAMES = {"semicolons": "semi.csv", "tabs": "tabs.csv"}


def file_name(case_id: str) -> str:
    return _NAMES.get(case_id, f"{case_id}.csv")


# --------------------------------------------------------------------------- doors


def through_folder(tmp_path: Path, case_id: str, body: bytes, entry: dict):
    """``load_folder`` (what ``transient train DIR`` reads): a 250 Hz reference first."""
    folder = tmp_path / case_id
    folder.mkdir()
    (folder / REFERENCE).write_bytes(plain_csv())
    name = file_name(case_id)
    (folder / name).write_bytes(body)
    labels = [{"file": REFERENCE, "group": "ref", "events": []},
              {"file": name, "group": "part01", **entry}]
    (folder / LABELS_FILE).write_text(json.dumps(labels))
    return load_folder(folder).recordings[1]


def new_dataset(client, auth, name: str) -> str:
    made = client.post("/v1/datasets", headers=auth,
                       json={"name": name, "sample_rate_hz": RATE})
    assert made.status_code == 201, made.text
    return made.json()["id"]


def through_zip(client, auth, name: str, case_id: str, body: bytes, entry: dict):
    ds = new_dataset(client, auth, name)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as z:
        z.writestr(LABELS_FILE, json.dumps([{"file": file_name(case_id), "group": "part01",
                                             **entry}]))
        z.writestr(file_name(case_id), body)
    answer = client.post(f"/v1/datasets/{ds}/import", headers=auth,
                         files={"file": ("bulk.zip", buffer.getvalue(), "application/zip")})
    return answer, (answer.json()["recordings"][0] if answer.status_code == 201 else None)


def upload_fields(entry: dict) -> dict[str, str]:
    """An entry as the upload form's fields: JSON for events, attributes, channel_map."""
    fields = {"group": "part01"}
    attributes = {}
    for key, value in entry.items():
        if key in ("events", "channel_map"):
            fields[key] = json.dumps(value)
        elif key == "resample":
            fields[key] = "true" if value else "false"
        elif key in ("time_column", "time_unit"):
            fields[key] = value
        else:
            attributes[key] = value
    if attributes:
        fields["attributes"] = json.dumps(attributes)
    return fields


def through_upload(client, auth, name: str, case_id: str, body: bytes, entry: dict):
    ds = new_dataset(client, auth, name)
    answer = client.post(f"/v1/datasets/{ds}/recordings", headers=auth,
                         data=upload_fields(entry),
                         files={"file": (file_name(case_id), body, "text/csv")})
    return answer, (answer.json() if answer.status_code == 201 else None)


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def svc(migrated_url, tmp_path_factory):
    """One app on the module's database: (app, client, auth of workspace A)."""
    from fastapi.testclient import TestClient

    from api.app import create_app
    from api.db import make_sessionmaker, transaction
    from api.settings import ServiceSettings

    settings = ServiceSettings(data_dir=tmp_path_factory.mktemp("data"),
                               database_url=migrated_url, max_upload_bytes=2_000_000)
    app = create_app(settings)
    with transaction(make_sessionmaker(app.state.engine)) as s:
        _, key = create_workspace_with_key(s, "outside")
    client = TestClient(app)
    yield app, client, {"Authorization": f"Bearer {key}"}
    client.close()
    app.state.engine.dispose()


def samples(client, auth, recording_id: str) -> np.ndarray:
    got = client.get(f"/v1/recordings/{recording_id}/data", headers=auth,
                     params={"max_points": 1000})
    assert got.status_code == 200 and got.json()["mode"] == "full", got.text
    return np.array(got.json()["values"]).T


# --------------------------------------------------------------------------- the table


@pytest.mark.parametrize(("case_id", "body", "entry", "expected"), CASES, ids=IDS)
def test_every_door_reads_outside_data_alike(svc, tmp_path, case_id, body, entry, expected):
    app, client, auth = svc
    if isinstance(expected, tuple):
        _, suffix, words = expected
        with pytest.raises(RecordingError) as refused:
            through_folder(tmp_path, case_id, body, entry)
        assert refused.value.field.endswith(suffix), refused.value
        assert all(w in str(refused.value) for w in words), refused.value
        for door in (through_zip, through_upload):
            before = counts(app)
            answer, _ = door(client, auth, f"{case_id}-{door.__name__}", case_id, body, entry)
            problem = answer.json()
            assert answer.status_code == 422, answer.text
            assert answer.headers["content-type"].startswith("application/problem+json")
            assert problem["field"].endswith(suffix), problem
            assert all(w in problem["detail"] for w in words), problem
            assert counts(app) == before  # nothing stored
        return
    rec = through_folder(tmp_path, case_id, body, entry)
    events = [{"label": e.label, "index": e.index,
               **({"attributes": dict(e.attributes)} if e.attributes else {})}
              for e in rec.events]
    assert events == expected["events"]
    assert dict(rec.attributes) == expected["attributes"]
    assert rec.channels == ("Fx", "Fy") and rec.sample_rate_hz == RATE
    assert rec.n_samples == expected["n"]
    if not entry.get("resample"):
        assert np.array_equal(rec.data, table()[1])
    for door in (through_zip, through_upload):
        answer, got = door(client, auth, f"{case_id}-{door.__name__}", case_id, body, entry)
        assert answer.status_code == 201, answer.text
        assert got["events"] == expected["events"]
        assert got["attributes"] == expected["attributes"]
        assert (got["channels"], got["sample_rate_hz"], got["n_samples"]) == (
            ["Fx", "Fy"], RATE, expected["n"])
        assert got["group"] == "part01"
        assert np.array_equal(samples(client, auth, got["id"]), rec.data)
        again = client.get(f"/v1/recordings/{got['id']}", headers=auth).json()
        assert again["events"] == expected["events"]
        assert again["attributes"] == expected["attributes"]


def test_a_resampled_recording_keeps_its_signal(tmp_path):
    rec = through_folder(tmp_path, "resampled", plain_csv(n=2 * N, rate=500.0),
                         {"resample": True})
    t = np.arange(N) / RATE
    inner = slice(4, N - 4)  # away from the edges of the polyphase filter
    expected = np.sin(2 * np.pi * 5 * t + np.random.default_rng(0).uniform(0, 1, 2)[0])
    assert np.max(np.abs(rec.data[inner, 0] - expected[inner])) < 0.02


# ------------------------------------------------ labels change on purpose


def test_same_bytes_same_labels_200_other_labels_409_then_patch(svc):
    app, client, auth = svc
    ds = new_dataset(client, auth, "on-purpose")
    body = plain_csv()
    entry = {"operator": "anna", "events": [ev(index=10, symbol="N")]}

    def send(**change):
        return client.post(f"/v1/datasets/{ds}/recordings", headers=auth,
                           data=upload_fields({**entry, **change}),
                           files={"file": ("r.csv", body, "text/csv")})

    first = send()
    assert first.status_code == 201, first.text
    rid = first.json()["id"]
    same = send()
    assert same.status_code == 200 and same.json()["id"] == rid
    before = counts(app)
    for change in ({"events": [ev(index=11, symbol="N")]}, {"operator": "bob"},
                   {"events": [ev(index=10)]}):
        other = send(**change)
        assert other.status_code == 409, other.text
        assert other.json()["existing_id"] == rid and "use PATCH" in other.json()["detail"]
    regrouped = client.post(f"/v1/datasets/{ds}/recordings", headers=auth,
                            data={**upload_fields(entry), "group": "part02"},
                            files={"file": ("r.csv", body, "text/csv")})
    assert regrouped.status_code == 409 and regrouped.json()["existing_id"] == rid
    assert counts(app) == before
    # PATCH validates exactly as upload: the same refusals with the same fields
    for events, field in (([ev(index=10, t=0.1)], "events[0]"),
                          ([ev(index=5, tags=[1])], "events[0].tags"),
                          ([ev(t=1.0)], "events[0].t")):
        patched = client.patch(f"/v1/recordings/{rid}", headers=auth, json={"events": events})
        uploaded = send(events=events)
        assert patched.status_code == uploaded.status_code == 422, patched.text
        assert patched.json()["field"] == uploaded.json()["field"] == field
    bad_attr = client.patch(f"/v1/recordings/{rid}", headers=auth,
                            json={"attributes": {"x": [1]}})
    assert bad_attr.status_code == 422 and bad_attr.json()["field"] == "attributes.x"
    assert client.get(f"/v1/recordings/{rid}", headers=auth).json() == first.json()
    patched = client.patch(f"/v1/recordings/{rid}", headers=auth, json={
        "events": [ev(index=11, t=0.044, symbol="V")], "attributes": {"operator": "bob"}})
    assert patched.status_code == 200, patched.text
    assert patched.json()["events"] == [{"label": "snap", "index": 11,
                                         "attributes": {"symbol": "V"}}]
    assert patched.json()["attributes"] == {"operator": "bob"}
    now_same = send(events=[ev(index=11, symbol="V")], operator="bob")
    assert now_same.status_code == 200 and now_same.json()["id"] == rid


# --------------------------------------------------------------------------- export


def test_export_imports_back_to_identical_recordings(svc, tmp_path):
    _, client, auth = svc
    ds = new_dataset(client, auth, "to-export")
    uploads = [
        ("a.csv", plain_csv(), {"operator": "anna", "events": [ev(index=5, symbol="N")]}),
        ("b.csv", plain_csv(";"), {"events": []}),
        ("c.csv", mapped_csv(), {"time_column": "time", "channel_map":
                                 {"force_x": "Fx", "force_y": "Fy"}, "events": [ev(t=0.02)]}),
        ("d.csv", plain_csv(n=2 * N, rate=500.0), {"resample": True, "take": 2,
                                                    "events": [ev("slip", index=30)]}),
    ]
    for name, body, entry in uploads:
        answer = client.post(f"/v1/datasets/{ds}/recordings", headers=auth,
                             data=upload_fields(entry), files={"file": (name, body, "text/csv")})
        assert answer.status_code == 201, answer.text
    exported = client.get(f"/v1/datasets/{ds}/export", headers=auth)
    assert exported.status_code == 200 and exported.headers["content-type"] == "application/zip"
    with zipfile.ZipFile(io.BytesIO(exported.content)) as z:
        labels = json.loads(z.read(LABELS_FILE))
    assert [e["file"] for e in labels] == ["a.csv", "b.csv", "c.csv", "d.csv"]
    assert labels[0]["operator"] == "anna" and labels[0]["events"][0]["symbol"] == "N"
    copy = new_dataset(client, auth, "imported-back")
    imported = client.post(f"/v1/datasets/{copy}/import", headers=auth,
                           files={"file": ("export.zip", exported.content, "application/zip")})
    assert imported.status_code == 201, imported.text
    assert imported.json()["created"] == 4

    def listed(dataset_id):
        rows = client.get(f"/v1/datasets/{dataset_id}/recordings", headers=auth).json()
        return [{k: r[k] for k in ("sha256", "group", "events", "attributes", "channels",
                                   "n_samples", "sample_rate_hz")} for r in rows]

    assert listed(copy) == listed(ds)
    originals = client.get(f"/v1/datasets/{ds}/recordings", headers=auth).json()
    copies = client.get(f"/v1/datasets/{copy}/recordings", headers=auth).json()
    for a, b in zip(originals, copies, strict=True):
        assert np.array_equal(samples(client, auth, a["id"]), samples(client, auth, b["id"]))
    summary = client.get(f"/v1/datasets/{copy}", headers=auth).json()["counts"]
    assert summary == {"recordings": 4, "groups": 1, "events": {"slip": 1, "snap": 2}}
    # transient train DIR reads the export the same way
    with zipfile.ZipFile(io.BytesIO(exported.content)) as z:
        z.extractall(tmp_path / "exported")
    folder = load_folder(tmp_path / "exported")
    assert [(r.group, [(e.label, e.index, dict(e.attributes)) for e in r.events],
             dict(r.attributes)) for r in folder] == [
        (r["group"], [(e["label"], e["index"], e.get("attributes", {})) for e in r["events"]],
         r["attributes"]) for r in originals]
    for rec, row in zip(folder, originals, strict=True):
        assert np.array_equal(rec.data, samples(client, auth, row["id"]))


def test_recordings_are_listed_page_by_page(svc):
    _, client, auth = svc
    ds = new_dataset(client, auth, "pages")
    ids = []
    for k in range(5):
        t, data = table(seed=k)
        body = csv_text(["t", "Fx", "Fy"], [t, data[:, 0], data[:, 1]])
        answer = client.post(f"/v1/datasets/{ds}/recordings", headers=auth,
                             data={"group": f"p{k % 2}"},
                             files={"file": (f"r{k}.csv", body, "text/csv")})
        ids.append(answer.json()["id"])
    seen, params = [], {"limit": 2}
    while True:
        page = client.get(f"/v1/datasets/{ds}/recordings", headers=auth, params=params)
        assert page.status_code == 200 and len(page.json()) <= 2
        seen.extend(r["id"] for r in page.json())
        if "x-next-cursor" not in page.headers:
            break
        params = {"limit": 2, "cursor": page.headers["x-next-cursor"]}
    everything = client.get(f"/v1/datasets/{ds}/recordings", headers=auth).json()
    assert seen == [r["id"] for r in everything] and sorted(seen) == sorted(ids)
    bad = client.get(f"/v1/datasets/{ds}/recordings", headers=auth, params={"cursor": "nope"})
    assert bad.status_code == 422 and bad.json()["field"] == "cursor"
    counted = next(d for d in client.get("/v1/datasets", headers=auth).json() if d["id"] == ds)
    assert counted["counts"] == {"recordings": 5, "groups": 2, "events": {}}


def test_the_client_relabels_exports_and_pages(svc, tmp_path):
    from api.client import ApiError, Client

    _, client, auth = svc
    ds = new_dataset(client, auth, "through-the-client")
    with Client("http://testserver", auth["Authorization"].split()[1],
                transport=client._transport, retries=0) as c:
        path = tmp_path / "r.csv"
        path.write_bytes(plain_csv(";"))
        rec, created = c.upload_recording(ds, path, group="part01",
                                          events=[ev(index=3, t=0.012, symbol="N")],
                                          fields={"attributes": '{"operator": "anna"}'})
        assert created and rec.attributes == {"operator": "anna"}
        assert rec.events[0].attributes == {"symbol": "N"}
        with pytest.raises(ApiError) as conflict:
            c.upload_recording(ds, path, group="part02")
        assert conflict.value.status == 409 and conflict.value.problem["existing_id"] == rec.id
        with pytest.raises(ApiError) as bad:
            c.relabel(rec.id, events=[ev(index=3, t=0.5)])
        assert (bad.value.status, bad.value.field) == (422, "events[0]")
        relabelled = c.relabel(rec.id, group="part02", attributes={"operator": "bob"})
        assert relabelled.group == "part02" and relabelled.attributes == {"operator": "bob"}
        again, created = c.upload_recording(ds, path, group="part02",
                                            events=[ev(index=3, symbol="N")],
                                            fields={"attributes": '{"operator": "bob"}'})
        assert not created and again.id == rec.id
        out = c.export_dataset(ds, tmp_path / "out.zip")
        with zipfile.ZipFile(out) as z:
            (entry,) = json.loads(z.read(LABELS_FILE))
        assert entry["operator"] == "bob" and entry["events"] == [
            {"symbol": "N", "label": "snap", "index": 3}]
        assert [r.id for r in c.recordings(ds)] == [rec.id]
        assert c.dataset(ds).counts.model_dump() == {
            "recordings": 1, "groups": 1, "events": {"snap": 1}}
