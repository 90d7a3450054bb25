"""Static checks of the container files: docker-compose.yml, Dockerfile, .dockerignore.

Nothing is built or started (no Docker, no network): the files are parsed and checked
against what they name in this code base — every ``transient …`` command must parse with
the real CLI parser, every ``TRANSIENT_*`` variable must be a field of
:class:`api.settings.ServiceSettings` and validate, and the compose layout must keep the
properties the distributed mode relies on (a scalable worker, one shared artifact store,
the schema migrated before anything uses it).
"""

from __future__ import annotations

import argparse
import fnmatch
import functools
import json
import shlex
import tomllib
from pathlib import Path
from urllib.parse import urlsplit

import pytest
import yaml
from sqlalchemy.engine import make_url

from api.cli import build_parser
from api.cli import db as db_cli
from api.cli import serve as serve_cli
from api.cli import worker as worker_cli
from api.settings import ENV_PREFIX, ServiceSettings

ROOT = Path(__file__).resolve().parents[1]
COMPOSE = ROOT / "docker-compose.yml"
DOCKERFILE = ROOT / "Dockerfile"
DOCKERIGNORE = ROOT / ".dockerignore"
CPU_TORCH_INDEX = "https://download.pytorch.org/whl/cpu"

#: the services SPEC §1 asks of docker-compose.yml, and the Transient command each runs
TRANSIENT_SERVICES = {"migrate": ("db", "upgrade"), "api": ("serve",), "worker": ("worker",)}
ALL_SERVICES = {*TRANSIENT_SERVICES, "redis", "postgres"}


# -- reading the files -------------------------------------------------------------------

@functools.cache
def compose() -> dict:
    return yaml.safe_load(COMPOSE.read_text())


def service(name: str) -> dict:
    return compose()["services"][name]


def argv_of(command: str | list[str] | None) -> list[str]:
    """A compose ``command`` (a list, or a string split as a shell would) as an argv."""
    if command is None:
        return []
    return shlex.split(command) if isinstance(command, str) else [str(a) for a in command]


def env_of(name: str) -> dict[str, str]:
    """A service's ``environment`` (mapping or ``KEY=value`` list) as a dict of strings."""
    env = service(name).get("environment") or {}
    if isinstance(env, list):
        env = dict(item.split("=", 1) if "=" in item else (item, "") for item in env)
    return {str(k): "" if v is None else str(v) for k, v in env.items()}


def transient_env(name: str) -> dict[str, str]:
    return {k: v for k, v in env_of(name).items() if k.upper().startswith(ENV_PREFIX)}


def mounts(name: str) -> dict[str, str]:
    """A service's volume mounts as {target path: source}, short or long syntax."""
    out = {}
    for volume in service(name).get("volumes") or []:
        if isinstance(volume, str):
            source, target, *_ = volume.split(":")
        else:
            source, target = volume.get("source", ""), volume["target"]
        out[target.rstrip("/") or "/"] = source
    return out


def parse_cli(argv: list[str]) -> argparse.Namespace:
    """What ``transient`` makes of ``argv`` (which starts with the word ``transient``)."""
    assert argv[:1] == ["transient"], f"{argv} does not run the `transient` command"
    try:
        return build_parser().parse_args(argv[1:])
    except SystemExit as exc:  # argparse refused it (or printed help)
        pytest.fail(f"the CLI refuses `{shlex.join(argv)}` (exit {exc.code})")


def dockerfile_stages() -> list[list[tuple[str, str]]]:
    """The Dockerfile's instructions, (NAME, arguments) with continuations joined, per stage."""
    stages: list[list[tuple[str, str]]] = []
    logical = ""
    for line in DOCKERFILE.read_text().splitlines():
        stripped = line.strip()
        if not logical and (not stripped or stripped.startswith("#")):
            continue
        if logical and stripped.startswith("#"):  # a comment inside a continued instruction
            continue
        if stripped.endswith("\\"):
            logical += stripped[:-1] + " "
            continue
        logical += stripped
        keyword, _, rest = logical.partition(" ")
        logical = ""
        if keyword.upper() == "FROM":
            stages.append([])
        assert stages, "the Dockerfile must start with FROM"
        stages[-1].append((keyword.upper(), rest.strip()))
    return stages


def instructions(stage: list[tuple[str, str]], name: str) -> list[str]:
    return [rest for keyword, rest in stage if keyword == name]


def env_instructions(stage: list[tuple[str, str]]) -> dict[str, str]:
    env = {}
    for rest in instructions(stage, "ENV"):
        tokens = shlex.split(rest)
        if tokens and "=" not in tokens[0]:  # the legacy `ENV KEY value` form
            env[tokens[0]] = " ".join(tokens[1:])
        else:
            env.update(token.split("=", 1) for token in tokens)
    return env


def dockerfile_cmd() -> list[str]:
    (cmd,) = instructions(dockerfile_stages()[-1], "CMD")[-1:] or [None]
    assert cmd is not None, "the runtime stage has no CMD"
    assert cmd.startswith("["), "CMD must be in exec form (a JSON list) so signals reach it"
    return json.loads(cmd)


@pytest.fixture
def clean_env(monkeypatch: pytest.MonkeyPatch) -> None:
    """No TRANSIENT_* variable of the test process leaks into ServiceSettings."""
    import os

    for key in list(os.environ):
        if key.upper().startswith(ENV_PREFIX):
            monkeypatch.delenv(key)


# -- docker-compose.yml ------------------------------------------------------------------

def test_compose_has_the_services_of_the_spec() -> None:
    assert ALL_SERVICES <= set(compose()["services"]), sorted(compose()["services"])


@pytest.mark.parametrize("name", sorted(TRANSIENT_SERVICES))
def test_each_transient_service_runs_a_real_subcommand(name: str) -> None:
    argv = argv_of(service(name).get("command"))
    args = parse_cli(argv)
    expected = TRANSIENT_SERVICES[name]
    assert (args.command, *([args.db_command] if args.command == "db" else [])) == expected
    handler = {"migrate": db_cli.run_upgrade, "api": serve_cli.run,
               "worker": worker_cli.run}[name]
    assert args.handler is handler


def test_every_transient_command_in_compose_parses() -> None:
    """Also services added later: whatever runs `transient …` must be a command it knows;
    a service built from this repository without a command would run the image's CMD."""
    for name, spec in compose()["services"].items():
        argv = argv_of(spec.get("command"))
        if argv[:1] == ["transient"]:
            parse_cli(argv)
        elif "build" in spec:
            assert not argv, f"{name} is built from this repository but runs {argv}"


def test_the_api_serves_where_its_port_and_healthcheck_point() -> None:
    args = parse_cli(argv_of(service("api")["command"]))
    assert args.host == "0.0.0.0", "inside a container the API must listen on every interface"
    ports = [str(p) for p in service("api").get("ports", [])]
    assert any(p.split(":")[-1].split("/")[0] == str(args.port) for p in ports), ports
    test = " ".join(argv_of(service("api")["healthcheck"]["test"]))
    assert f":{args.port}/readyz" in test, test


@pytest.mark.parametrize("name", sorted(TRANSIENT_SERVICES))
def test_transient_variables_are_settings_that_validate(name: str, clean_env: None) -> None:
    env = transient_env(name)
    assert env, f"{name} passes no TRANSIENT_* settings"
    fields = {key[len(ENV_PREFIX):].lower(): value for key, value in env.items()}
    unknown = sorted(k for k in fields if k not in ServiceSettings.model_fields)
    assert not unknown, f"{name}: not settings of ServiceSettings: {unknown}"
    settings = ServiceSettings(**fields)  # raises ValidationError if a value is refused
    # the distributed mode (SPEC §6): PostgreSQL, a broker and a shared store
    assert not settings.is_embedded and not settings.is_sqlite
    assert settings.artifacts_dir is not None


def test_api_worker_and_migrate_share_one_configuration() -> None:
    envs = {name: transient_env(name) for name in TRANSIENT_SERVICES}
    assert envs["api"] == envs["worker"] == envs["migrate"], envs


def test_urls_name_the_compose_services(clean_env: None) -> None:
    env = transient_env("api")
    db = make_url(ServiceSettings(database_url=env["TRANSIENT_DATABASE_URL"]).database_url)
    assert db.host in compose()["services"], db.host
    pg = {k: str(v) for k, v in service(db.host)["environment"].items()}
    assert (db.username, db.password, db.database) == (
        pg["POSTGRES_USER"], pg["POSTGRES_PASSWORD"], pg.get("POSTGRES_DB", pg["POSTGRES_USER"]))
    assert db.port in (None, 5432)
    broker = urlsplit(env["TRANSIENT_BROKER_URL"])
    assert broker.scheme == "redis" and broker.hostname in compose()["services"]
    assert broker.port in (None, 6379)


def test_redis_keeps_nothing_on_disk_as_the_outbox_assumes() -> None:
    argv = argv_of(service("redis").get("command"))
    assert argv[:1] == ["redis-server"]
    assert argv[argv.index("--save") + 1] == "" and argv[argv.index("--appendonly") + 1] == "no"


def test_the_worker_scales() -> None:
    """`docker compose up --scale worker=N` needs replicas that do not collide."""
    worker = service("worker")
    assert "container_name" not in worker
    assert "hostname" not in worker, "Celery node names are made from the hostname"
    assert not worker.get("ports"), "a host port can be bound by one replica only"
    for port in worker.get("expose", []):
        assert ":" not in str(port)


def test_api_and_worker_share_the_artifact_store() -> None:
    target = transient_env("api")["TRANSIENT_ARTIFACTS_DIR"].rstrip("/")
    sources = {name: mounts(name).get(target) for name in ("api", "worker")}
    assert sources["api"] and sources["api"] == sources["worker"], sources
    assert sources["api"] in (compose().get("volumes") or {}), "a named, declared volume"


def test_the_api_keeps_its_data_dir_on_a_volume() -> None:
    """The API key file is written to the data directory on the first start only."""
    target = transient_env("api")["TRANSIENT_DATA_DIR"].rstrip("/")
    assert mounts("api").get(target) in (compose().get("volumes") or {})


def test_migrate_upgrades_once_before_the_rest() -> None:
    migrate = service("migrate")
    assert argv_of(migrate["command"])[1:3] == ["db", "upgrade"]
    assert str(migrate.get("restart", "no")) == "no"
    assert migrate["depends_on"]["postgres"]["condition"] == "service_healthy"
    assert service("postgres")["healthcheck"]["test"]
    assert "pg_isready" in " ".join(argv_of(service("postgres")["healthcheck"]["test"]))


@pytest.mark.parametrize("name", ["api", "worker"])
def test_api_and_worker_wait_for_the_migration_and_redis(name: str) -> None:
    depends = service(name)["depends_on"]
    assert depends["migrate"]["condition"] == "service_completed_successfully"
    assert depends["redis"]["condition"] == "service_healthy"
    assert "redis-cli" in " ".join(argv_of(service("redis")["healthcheck"]["test"]))


def test_services_without_http_do_not_inherit_the_image_healthcheck() -> None:
    """The image's HEALTHCHECK asks :8000/healthz, which only `transient serve` answers."""
    for name in ("worker", "migrate"):
        check = service(name).get("healthcheck") or {}
        assert check.get("disable") is True or check.get("test") in (["NONE"], "NONE"), name


# -- Dockerfile and .dockerignore --------------------------------------------------------

def test_dockerfile_cmd_is_the_service() -> None:
    argv = dockerfile_cmd()
    args = parse_cli(argv)
    assert args.command == "serve" and args.handler is serve_cli.run
    assert (args.host, args.port) == ("0.0.0.0", 8000)
    stages = dockerfile_stages()
    assert not any(instructions(s, "ENTRYPOINT") for s in stages), (
        "no ENTRYPOINT: compose's `command` lists are whole argvs")


def test_dockerfile_installs_the_cpu_build_of_torch() -> None:
    runs = [r for stage in dockerfile_stages() for r in instructions(stage, "RUN")]
    pip = [r for r in runs if "pip install" in r]
    assert any(f"--extra-index-url {CPU_TORCH_INDEX}" in r or f"--index-url {CPU_TORCH_INDEX}" in r
               for r in pip), pip
    # the CPU index wins only for an exact pin (X.Y.Z+cpu sorts above PyPI's X.Y.Z)
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    torch = [d for d in deps if d.replace(" ", "").startswith("torch==")]
    assert torch, f"torch is not pinned with == in pyproject.toml: {deps}"
    for r in pip:  # a torch pin repeated in the Dockerfile must be pyproject's
        for token in shlex.split(r):
            if token.startswith("torch=="):
                assert token.removesuffix("+cpu") == torch[0].replace(" ", ""), token


def test_dockerfile_runtime_stage() -> None:
    stages = dockerfile_stages()
    final = stages[-1]
    base = instructions(final, "FROM")[0].split()[0]
    assert base.startswith("python:3.11-slim"), base
    assert all(instructions(s, "FROM")[0].split()[0].startswith("python:3.11") for s in stages)
    users = instructions(final, "USER")
    assert users and users[-1].split(":")[0] not in ("root", "0"), users
    env = env_instructions(final)
    assert env.get("TRANSIENT_DATA_DIR") == "/data", env
    assert "8000" in " ".join(instructions(final, "EXPOSE")).split()
    (check,) = instructions(final, "HEALTHCHECK")
    assert "python" in check and "/healthz" in check and "curl" not in check
    # named volumes start out owned like the image's folder they are mounted on
    compose_env = transient_env("api")
    chowned = " ".join(r for r in instructions(final, "RUN") if "chown" in r)
    for var in ("TRANSIENT_DATA_DIR", "TRANSIENT_ARTIFACTS_DIR"):
        assert compose_env[var] in chowned.split(), f"{compose_env[var]} is not chowned"


def test_dockerfile_copies_the_whole_package_and_dependencies_first() -> None:
    build = next(s for s in dockerfile_stages() if any("pip install" in r
                                                       for r in instructions(s, "RUN")))
    copies = [shlex.split(c) for c in instructions(build, "COPY")]
    sources = [Path(src).as_posix().rstrip("/") for c in copies for src in c[:-1]
               if not src.startswith("--")]
    assert sources[0] == "pyproject.toml", "copy pyproject.toml alone first (layer cache)"
    installs = [shlex.split(r) for r in instructions(build, "RUN") if "pip install" in r]
    assert any("." in argv for argv in installs), "the package itself: `pip install .`"
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    packages = {p.rstrip("*").rstrip(".") for p in
                project["tool"]["setuptools"]["packages"]["find"]["include"]}
    assert packages <= set(sources), f"not copied: {sorted(packages - set(sources))}"
    readme = project["project"].get("readme")
    if readme:
        assert readme in sources, "pyproject.toml's readme is needed to build the package"
    ignored = [p.strip() for p in DOCKERIGNORE.read_text().splitlines()
               if p.strip() and not p.startswith("#")]
    for src in sources:
        assert (ROOT / src).exists(), src
        hit = [p for p in ignored if fnmatch.fnmatch(src, p.removeprefix("**/"))]
        assert not hit, f"{src} is copied but .dockerignore excludes it ({hit})"


def test_dockerignore_keeps_the_context_small() -> None:
    ignored = {p.strip().rstrip("/") for p in DOCKERIGNORE.read_text().splitlines()}
    for needed in (".git", ".venv", "transient-data", "transient-demo", "*.zip",
                   ".pytest_cache"):
        assert needed in ignored, needed
