"""API keys: random, hashed, verified in constant time; `transient keys create`."""

from __future__ import annotations

import base64
import hashlib
import subprocess
import sys
import uuid
from pathlib import Path

import pytest
from sqlalchemy import select, text

from api.db import ApiKey, Base, Workspace, make_engine, make_sessionmaker, read_only, transaction
from api.keys import (
    create_key,
    create_workspace_with_key,
    ensure_default_workspace,
    generate_key,
    hash_key,
    revoke_key,
    validate_workspace_name,
    verify,
)

TRANSIENT = str(Path(sys.executable).with_name("transient"))


def secret_of(key: str) -> str:
    return key.split("_", 2)[2]


def test_generated_keys_have_at_least_128_random_bits():
    keys = [generate_key() for _ in range(200)]
    for plaintext, prefix, secret_hash in keys:
        tag, key_prefix, secret = plaintext.split("_", 2)
        assert tag == "tr" and key_prefix == prefix and len(prefix) == 12
        raw = base64.urlsafe_b64decode(secret + "=" * (-len(secret) % 4))
        assert len(raw) * 8 >= 128  # the secret alone; the prefix adds 48 more bits
        assert secret_hash == hashlib.sha256(plaintext.encode()).hexdigest() == hash_key(plaintext)
        assert len(secret_hash) == 64
    assert len({k[0] for k in keys}) == len({k[1] for k in keys}) == len(keys)


def test_a_created_key_verifies_and_is_stored_only_as_a_hash(sessions, migrated_url):
    name = f"w-{uuid.uuid4().hex[:8]}"
    with transaction(sessions) as s:
        workspace, plaintext = create_workspace_with_key(s, name)
    with read_only(sessions) as s:
        found = verify(s, plaintext)
        assert found is not None and found.id == workspace.id and found.name == name
        row = s.scalars(select(ApiKey).where(ApiKey.workspace_id == workspace.id)).one()
        assert row.secret_hash == hash_key(plaintext) and plaintext.startswith(f"tr_{row.prefix}_")
        # neither the key nor its secret part is anywhere in the database
        for table in Base.metadata.sorted_tables:
            for values in s.execute(table.select()).all():
                dumped = repr(tuple(values))
                assert plaintext not in dumped and secret_of(plaintext) not in dumped, table
        assert repr(row).count(row.secret_hash) == 0
    if migrated_url.startswith("sqlite"):  # nor in the bytes of the file and its WAL
        path = Path(migrated_url.removeprefix("sqlite:///"))
        for f in (path, path.with_name(path.name + "-wal")):
            if f.exists():
                data = f.read_bytes()
                assert secret_of(plaintext).encode() not in data, f


def test_revoked_unknown_and_malformed_keys_are_all_rejected(sessions):
    with transaction(sessions) as s:
        workspace, revoked = create_workspace_with_key(s, f"r-{uuid.uuid4().hex[:8]}")
        kept = create_key(s, workspace)
    with transaction(sessions) as s:
        assert revoke_key(s, revoked) is True
        assert revoke_key(s, "tr_000000000000_nothing") is False
    unknown = generate_key()[0]  # well formed, never stored
    tampered = kept[:-1] + ("A" if kept[-1] != "A" else "B")  # right prefix, wrong secret
    malformed = [None, "", "tr_", "Bearer " + kept, kept + " ", kept + "\n", kept.upper(),
                 "x" * 10_000, kept.replace("tr_", "xx_", 1), f"tr_{kept.split('_')[1]}_short"]
    with read_only(sessions) as s:
        assert verify(s, kept).id == workspace.id  # the other key of the workspace still works
        for presented in [revoked, unknown, tampered, *malformed]:
            assert verify(s, presented) is None, presented


def test_more_keys_for_one_workspace(sessions):
    name = f"m-{uuid.uuid4().hex[:8]}"
    with transaction(sessions) as s:
        first, key1 = create_workspace_with_key(s, name)
        second, key2 = create_workspace_with_key(s, name)
    assert first.id == second.id and key1 != key2
    with read_only(sessions) as s:
        assert verify(s, key1).id == verify(s, key2).id == first.id
        assert len(s.scalars(select(Workspace).where(Workspace.name == name)).all()) == 1


@pytest.mark.parametrize("name", ["", "a b", "-x", "x" * 101, "ü", "a/b", "../w", "w\n"])
def test_invalid_workspace_names(name):
    with pytest.raises(ValueError, match="invalid workspace name"):
        validate_workspace_name(name)


def test_default_workspace_on_first_start_only(database_url):
    from api.db import migrate

    migrate.upgrade(database_url)
    engine = make_engine(database_url)
    sessions = make_sessionmaker(engine)
    try:
        with transaction(sessions) as s:
            workspace, plaintext = ensure_default_workspace(s)
        assert workspace.name == "default" and plaintext
        with transaction(sessions) as s:
            again, none = ensure_default_workspace(s)
            assert again.id == workspace.id and none is None
            assert verify(s, plaintext).id == workspace.id
            assert s.execute(text("SELECT count(*) FROM api_keys")).scalar() == 1
    finally:
        engine.dispose()


# -- the command line, as a user runs it ---------------------------------------------------


def keys_create(*args: str, env: dict, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([TRANSIENT, "keys", "create", *args], env=env, cwd=cwd,
                          capture_output=True, text=True, timeout=120)


def workspace_of(url: str, key: str) -> str | None:
    engine = make_engine(url)
    try:
        with read_only(make_sessionmaker(engine)) as s:
            found = verify(s, key)
            return found.name if found else None
    finally:
        engine.dispose()


def test_cli_keys_create_with_data_dir(tmp_path, clean_env):
    data = tmp_path / "data"
    cwd = tmp_path / "elsewhere"
    cwd.mkdir()
    done = keys_create("--workspace", "w", "--data-dir", str(data), env=clean_env, cwd=cwd)
    assert done.returncode == 0, done.stderr
    key = done.stdout.strip()
    assert done.stdout.count("\n") == 1 and key.startswith("tr_")  # the key, alone, once
    assert key not in done.stderr and "only time" in done.stderr
    url = f"sqlite:///{data}/transient.db"
    assert workspace_of(url, key) == "w"
    assert not (cwd / "transient-data").exists()
    again = keys_create("--workspace", "w", "--data-dir", str(data), env=clean_env, cwd=cwd)
    assert again.returncode == 0, again.stderr
    assert workspace_of(url, again.stdout.strip()) == "w" and workspace_of(url, key) == "w"


def test_cli_keys_create_honours_transient_data_dir(tmp_path, clean_env):
    env = {**clean_env, "TRANSIENT_DATA_DIR": str(tmp_path / "from-env")}
    done = keys_create("--workspace", "team-a", env=env, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert workspace_of(f"sqlite:///{tmp_path}/from-env/transient.db", done.stdout.strip()) \
        == "team-a"
    # --data-dir wins over the variable
    done = keys_create("--workspace", "team-b", "--data-dir", str(tmp_path / "opt"), env=env,
                       cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "opt" / "transient.db").exists()
    assert workspace_of(f"sqlite:///{tmp_path}/opt/transient.db", done.stdout.strip()) == "team-b"


def test_cli_keys_create_with_a_database_url(database_url, tmp_path, clean_env):
    env = {**clean_env, "TRANSIENT_DATABASE_URL": database_url}
    done = keys_create("--workspace", "ops", env=env, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert workspace_of(database_url, done.stdout.strip()) == "ops"


def test_cli_keys_create_refuses_a_bad_name(tmp_path, clean_env):
    done = keys_create("--workspace", "no spaces", "--data-dir", str(tmp_path), env=clean_env,
                       cwd=tmp_path)
    assert done.returncode == 2 and done.stdout == ""
    assert "invalid workspace name" in done.stderr and "Traceback" not in done.stderr


# -- the key routes and commands -----------------------------------------------------------
def test_key_routes_list_create_and_revoke_the_callers_keys_only(service):
    _, client, a, b = service
    listed = client.get("/v1/keys", headers=a)
    assert listed.status_code == 200
    assert [set(k) for k in listed.json()] == [{"prefix", "created_at", "revoked_at", "key"}]
    assert listed.json()[0]["key"] is None and listed.json()[0]["revoked_at"] is None
    created = client.post("/v1/keys", headers=a)
    assert created.status_code == 201
    new = created.json()
    assert new["key"].startswith(f"tr_{new['prefix']}_")  # the whole key, this once
    fresh = {"Authorization": f"Bearer {new['key']}"}
    assert client.get("/v1/datasets", headers=fresh).status_code == 200
    assert [k["prefix"] for k in client.get("/v1/keys", headers=fresh).json()][-1] \
        == new["prefix"]
    assert all(k["key"] is None for k in client.get("/v1/keys", headers=a).json())
    # another workspace's key is not there for the caller
    b_prefix = client.get("/v1/keys", headers=b).json()[0]["prefix"]
    assert client.delete(f"/v1/keys/{b_prefix}", headers=a).status_code == 404
    assert client.get("/v1/datasets", headers=b).status_code == 200
    assert client.delete(f"/v1/keys/tr_{new['prefix']}", headers=a).status_code == 204
    assert client.get("/v1/datasets", headers=fresh).status_code == 401
    assert client.delete(f"/v1/keys/{new['prefix']}", headers=a).status_code == 204  # again
    revoked = {k["prefix"]: k for k in client.get("/v1/keys", headers=a).json()}
    assert revoked[new["prefix"]]["revoked_at"] is not None
    assert client.get("/v1/keys").status_code == 401


def keys_command(*args: str, env: dict, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([TRANSIENT, "keys", *args], env=env, cwd=cwd, capture_output=True,
                          text=True, timeout=120)


def test_cli_keys_list_and_revoke(tmp_path, clean_env):
    data = ["--data-dir", str(tmp_path / "data")]
    url = f"sqlite:///{tmp_path}/data/transient.db"
    first = keys_create("--workspace", "w", *data, env=clean_env, cwd=tmp_path).stdout.strip()
    second = keys_create("--workspace", "w", *data, env=clean_env, cwd=tmp_path).stdout.strip()
    keys_create("--workspace", "other", *data, env=clean_env, cwd=tmp_path)
    listed = keys_command("list", "--workspace", "w", *data, env=clean_env, cwd=tmp_path)
    assert listed.returncode == 0, listed.stderr
    lines = listed.stdout.strip().splitlines()
    assert [line.split("\t")[0] for line in lines] == [
        "tr_" + first.split("_")[1], "tr_" + second.split("_")[1]]
    assert all(line.endswith("\tactive") for line in lines)
    assert first not in listed.stdout and second.split("_")[2] not in listed.stdout
    revoked = keys_command("revoke", "tr_" + first.split("_")[1], "--workspace", "w", *data,
                           env=clean_env, cwd=tmp_path)
    assert revoked.returncode == 0, revoked.stderr
    assert workspace_of(url, first) is None and workspace_of(url, second) == "w"
    relisted = keys_command("list", "--workspace", "w", *data, env=clean_env, cwd=tmp_path)
    assert not relisted.stdout.splitlines()[0].endswith("\tactive")
    foreign = keys_command("revoke", second.split("_")[1], "--workspace", "other", *data,
                           env=clean_env, cwd=tmp_path)
    assert foreign.returncode != 0 and "has no key" in foreign.stderr
    assert workspace_of(url, second) == "w"
    missing = keys_command("list", "--workspace", "nobody", *data, env=clean_env, cwd=tmp_path)
    assert missing.returncode != 0 and "no workspace" in missing.stderr
