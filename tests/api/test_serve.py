"""End to end: a real ``transient serve`` process on a free port, driven over HTTP."""

from __future__ import annotations

import io
import stat

import httpx
import pytest

from core.recordings import write_folder
from core.simulation import simulate
from tests.api.helpers import free_port, start, stop


@pytest.fixture
def recording_csv(tmp_path) -> tuple[bytes, int]:
    dataset = simulate("snap", parts=2, per_part=1, seed=3)
    write_folder(dataset.recordings[:1], tmp_path / "sim")
    rec = dataset.recordings[0]
    return (tmp_path / "sim" / f"{rec.name}.csv").read_bytes(), rec.events[0].index


def test_first_start_creates_a_key_and_an_upload_round_trips(tmp_path, recording_csv):
    body, event = recording_csv
    data_dir, port = tmp_path / "data", free_port()
    process = start(data_dir, port)
    try:
        key_file = data_dir / "api-key"
        assert stat.S_IMODE(key_file.stat().st_mode) == 0o600
        key = key_file.read_text().strip()
        base, auth = f"http://127.0.0.1:{port}", {"Authorization": f"Bearer {key}"}
        assert httpx.get(f"{base}/readyz").json() == {"status": "ready"}
        assert httpx.get(f"{base}/v1/datasets").status_code == 401
        ds = httpx.post(f"{base}/v1/datasets", headers=auth, json={"name": "snap"})
        assert ds.status_code == 201
        uploaded = httpx.post(
            f"{base}/v1/datasets/{ds.json()['id']}/recordings", headers=auth,
            data={"group": "part01", "events": f'[{{"label": "snap", "index": {event}}}]'},
            files={"file": ("part01_rec1.csv", io.BytesIO(body), "text/csv")})
        assert uploaded.status_code == 201, uploaded.text
        assert uploaded.json()["channels"] == ["Fx", "Fy", "Fz", "Tx", "Ty", "Tz"]
        listed = httpx.get(f"{base}/v1/datasets/{ds.json()['id']}/recordings", headers=auth)
        assert [r["id"] for r in listed.json()] == [uploaded.json()["id"]]
        # no client file name on disk: only content addresses under artifacts/
        names = {p.name for p in (data_dir / "artifacts").rglob("*") if p.is_file()}
        assert "part01_rec1.csv" not in names
    finally:
        err = stop(process)
    assert "api-key" in err
    # a restart keeps the database and the key, and says nothing about a new key
    again = start(data_dir, port)
    try:
        key = (data_dir / "api-key").read_text().strip()
        listed = httpx.get(f"http://127.0.0.1:{port}/v1/datasets",
                           headers={"Authorization": f"Bearer {key}"})
        assert [d["name"] for d in listed.json()] == ["snap"]
    finally:
        assert "created workspace" not in stop(again)
