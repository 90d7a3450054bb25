"""The viewer's routes: downsampled samples and suggested events, on SQLite and PostgreSQL."""

from __future__ import annotations

import numpy as np

from core.recordings import write_folder
from core.simulation import simulate
from tests.api.helpers import upload


def simulated_csv(tmp_path) -> tuple[bytes, int, np.ndarray]:
    dataset = simulate("snap", parts=1, per_part=1, seed=5)
    write_folder(dataset.recordings, tmp_path / "sim")
    rec = dataset.recordings[0]
    return (tmp_path / "sim" / f"{rec.name}.csv").read_bytes(), rec.events[0].index, rec.data


def test_data_downsamples_and_zooms_at_full_resolution(service, tmp_path):
    _, client, auth, other = service
    body, _, data = simulated_csv(tmp_path)
    ds = client.post("/v1/datasets", headers=auth, json={"name": "viewer"}).json()["id"]
    rec = upload(client, auth, ds, body, events="[]").json()
    n = rec["n_samples"]
    whole = client.get(f"/v1/recordings/{rec['id']}/data", headers=auth,
                       params={"max_points": 40})
    assert whole.status_code == 200, whole.text
    got = whole.json()
    assert got["mode"] == "minmax" and len(got["x"]) == 40 and got["n_samples"] == n
    assert got["channels"] == rec["channels"] and len(got["values"]) == len(rec["channels"])
    assert max(got["values"][2]) == np.float64(data[:, 2].max())
    zoom = client.get(f"/v1/recordings/{rec['id']}/data", headers=auth,
                      params={"start": 10, "stop": 30, "channels": "Fz,Tx"}).json()
    assert zoom["mode"] == "full" and zoom["x"] == list(range(10, 30))
    np.testing.assert_allclose(zoom["values"][0], data[10:30, 2], rtol=1e-9)
    for params, field in (({"start": 5, "stop": n + 1}, "start"), ({"channels": "Fq"},
                          "channels"), ({"max_points": 10**6}, "max_points")):
        bad = client.get(f"/v1/recordings/{rec['id']}/data", headers=auth, params=params)
        assert bad.status_code == 422 and field in bad.json()["field"], bad.text
    assert client.get(f"/v1/recordings/{rec['id']}/data", headers=other).status_code == 404


def test_suggestions_find_the_event_and_leave_out_labelled_ones(service, tmp_path):
    _, client, auth, other = service
    body, event, _ = simulated_csv(tmp_path)
    ds = client.post("/v1/datasets", headers=auth, json={"name": "suggest"}).json()["id"]
    rec = upload(client, auth, ds, body, events="[]").json()
    url = f"/v1/recordings/{rec['id']}/suggestions"
    got = client.get(url, headers=auth, params={"label": "snap", "limit": 3})
    assert got.status_code == 200, got.text
    best = got.json()["suggestions"][0]
    assert abs(best["index"] - event) <= 2 and best["rank"] == 1
    assert best["t"] == best["index"] / rec["sample_rate_hz"]
    client.patch(f"/v1/recordings/{rec['id']}", headers=auth,
                 json={"events": [{"label": "snap", "index": best["index"]}]})
    after = client.get(url, headers=auth, params={"label": "snap"}).json()["suggestions"]
    assert all(abs(s["index"] - best["index"]) > 2 for s in after)
    other_label = client.get(url, headers=auth, params={"label": "slide"}).json()
    assert other_label["suggestions"][0]["index"] == best["index"]
    assert client.get(url, headers=auth, params={"label": "snap", "limit": 0}).status_code == 422
    assert client.get(url, headers=auth).status_code == 422  # label is required
    assert client.get(url, headers=other, params={"label": "snap"}).status_code == 404
