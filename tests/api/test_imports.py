"""Bulk import of the folder format as a zip, and a ROS 2 bag upload, over HTTP."""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from core.recordings import write_folder
from core.simulation import simulate
from tests.api.helpers import counts

WRENCH = "geometry_msgs/msg/WrenchStamped"


def folder_zip(tmp_path, *, mutate=None, extra=()) -> bytes:
    dataset = simulate("snap", parts=2, per_part=2, seed=6)
    folder = write_folder(dataset.recordings, tmp_path / "folder")
    labels = json.loads((folder / "labels.json").read_text())
    if mutate:
        mutate(labels)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("labels.json", json.dumps(labels))
        for entry in labels:
            if (folder / entry["file"]).exists():
                z.write(folder / entry["file"], entry["file"])
        for name, content in extra:
            z.writestr(name, content)
    return buffer.getvalue()


def post_zip(client, auth, ds, body):
    return client.post(f"/v1/datasets/{ds}/import", headers=auth,
                       files={"file": ("bulk.zip", io.BytesIO(body), "application/zip")})


def test_a_folder_zip_imports_all_recordings_once(service, tmp_path):
    app, client, auth, _ = service
    ds = client.post("/v1/datasets", headers=auth, json={"name": "bulk"}).json()["id"]
    body = folder_zip(tmp_path)
    first = post_zip(client, auth, ds, body)
    assert first.status_code == 201, first.text
    assert (first.json()["created"], first.json()["existing"]) == (4, 0)
    assert {r["group"] for r in first.json()["recordings"]} == {"part01", "part02"}
    again = post_zip(client, auth, ds, body)
    assert (again.json()["created"], again.json()["existing"]) == (0, 4)
    assert counts(app) == (4, 8)


def _bad_index(labels):
    labels[1]["events"][0]["index"] = 10**7


def _missing_file(labels):
    labels.append({"file": "ghost.csv", "group": "g", "events": []})


@pytest.mark.parametrize(("case", "mutate", "extra", "status", "where"), [
    ("event index out of range", _bad_index, (), 422, {"field": "[1].events[0].index"}),
    ("listed file missing", _missing_file, (), 422, {"field": "[4].file"}),
    ("traversal name", None, (("../evil.csv", "x"),), 422, {}),
], ids=["index", "missing", "traversal"])
def test_bad_archives_are_refused_whole(service, tmp_path, case, mutate, extra, status,
                                        where):
    app, client, auth, _ = service
    ds = client.post("/v1/datasets", headers=auth, json={"name": "bulk"}).json()["id"]
    before = counts(app)
    response = post_zip(client, auth, ds, folder_zip(tmp_path, mutate=mutate, extra=extra))
    assert response.status_code == status, response.text
    for key, value in where.items():
        assert response.json().get(key) == value
    assert counts(app) == before


def bag_mcap(tmp_path, values: np.ndarray) -> bytes:
    ts = get_typestore(Stores.ROS2_HUMBLE)
    path = tmp_path / "bag"
    vec = ts.types["geometry_msgs/msg/Vector3"]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/ft", WRENCH, typestore=ts)
        for k, v in enumerate(values):
            ns = 1_700_000_000 * 10**9 + k * 4_000_000
            stamp = ts.types["builtin_interfaces/msg/Time"](sec=ns // 10**9,
                                                            nanosec=ns % 10**9)
            header = ts.types["std_msgs/msg/Header"](stamp=stamp, frame_id="ft")
            wrench = ts.types["geometry_msgs/msg/Wrench"](
                force=vec(x=v[0], y=v[1], z=v[2]), torque=vec(x=v[3], y=v[4], z=v[5]))
            msg = ts.types[WRENCH](header=header, wrench=wrench)
            writer.write(conn, ns, ts.serialize_cdr(msg, WRENCH))
    (storage,) = path.glob("*.mcap")
    return storage.read_bytes()


def test_a_ros2_bag_uploads_with_its_wrench_channels_and_values(service, tmp_path):
    app, client, auth, _ = service
    values = np.random.default_rng(8).normal(size=(120, 6))
    ds = client.post("/v1/datasets", headers=auth, json={"name": "bag"}).json()["id"]
    response = client.post(f"/v1/datasets/{ds}/recordings", headers=auth,
                           data={"group": "p1", "topic": "/ft", "events": "[]"},
                           files={"file": ("run.mcap", io.BytesIO(bag_mcap(tmp_path, values)),
                                           "application/octet-stream")})
    assert response.status_code == 201, response.text
    rec = response.json()
    assert rec["channels"] == ["Fx", "Fy", "Fz", "Tx", "Ty", "Tz"]
    assert rec["sample_rate_hz"] == pytest.approx(250.0) and rec["n_samples"] == 120
    with app.state.store.open(_array_sha(app, rec["id"])) as handle:
        stored = np.load(handle, allow_pickle=False)
    np.testing.assert_allclose(stored, values, rtol=0, atol=1e-12)
    wrong = client.post(f"/v1/datasets/{ds}/recordings", headers=auth,
                        data={"group": "p1", "topic": "/nope", "events": "[]"},
                        files={"file": ("run2.mcap", io.BytesIO(bag_mcap(tmp_path / "b",
                                                                          values * 2)),
                                        "application/octet-stream")})
    assert wrong.status_code == 422 and wrong.json()["field"] == "topic"


def _array_sha(app, recording_id: str) -> str:
    from api.db import Recording, make_sessionmaker

    with make_sessionmaker(app.state.engine)() as s:
        return s.get(Recording, recording_id).array_sha256


def symlink_zip() -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as z:
        info = zipfile.ZipInfo("labels.json")
        info.external_attr = (0o120777 << 16)  # a symlink member
        z.writestr(info, "/etc/passwd")
    return buffer.getvalue()


def bomb_zip() -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("labels.json", "[]")
        z.writestr("a.csv", b"0" * 50_000_000)  # ratio ≈ 1000 : 1
    return buffer.getvalue()


def many_members_zip(n: int) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as z:
        for k in range(n):
            z.writestr(f"m{k}.csv", "")
    return buffer.getvalue()


@pytest.mark.parametrize(("body", "status"), [
    (symlink_zip(), 422), (bomb_zip(), 413), (many_members_zip(10_001), 413),
    (b"not a zip at all", 422)], ids=["symlink", "bomb", "members", "garbage"])
def test_hostile_archives_get_a_problem_and_change_nothing(service, body, status):
    app, client, auth, _ = service
    ds = client.post("/v1/datasets", headers=auth, json={"name": "z"}).json()["id"]
    before = counts(app)
    response = post_zip(client, auth, ds, body)
    assert response.status_code == status, response.text
    assert response.headers["content-type"].startswith("application/problem+json")
    assert counts(app) == before and not any(app.state.store.tmp_dir.iterdir())
