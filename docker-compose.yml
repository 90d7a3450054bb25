# Transient in the distributed mode (SPEC §6) on one Docker host; docs/deployment.md has the
# multi-machine version of the same layout.
#
#   docker compose up -d --build --scale worker=4
#   docker compose exec api cat /data/api-key        # the key of the workspace `default`
#   curl -H "Authorization: Bearer $KEY" localhost:8000/v1/jobs
#
# tests/test_deployment.py checks this file against the CLI and api/settings.py.

# What the three Transient services share: one image and one set of TRANSIENT_* settings.
x-transient-env: &transient-env
  TRANSIENT_DATABASE_URL: postgresql://transient:transient@postgres:5432/transient
  TRANSIENT_BROKER_URL: redis://redis:6379/0
  # the shared artifact store: the named volume `artifacts`, mounted by api and worker
  TRANSIENT_ARTIFACTS_DIR: /artifacts
  TRANSIENT_DATA_DIR: /data

x-transient: &transient
  image: transient:latest
  build: .
  init: true
  environment: *transient-env

services:
  postgres:
    image: postgres:16
    environment:
      POSTGRES_USER: transient
      POSTGRES_PASSWORD: transient
      POSTGRES_DB: transient
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U transient -d transient"]
      interval: 5s
      timeout: 5s
      retries: 12
    restart: unless-stopped

  redis:
    image: redis:7
    # Nothing on disk: the database is the truth, and the outbox relay of `transient serve`
    # publishes again whatever a restarted Redis lost.
    command: ["redis-server", "--save", "", "--appendonly", "no"]
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 5s
      retries: 12
    restart: unless-stopped

  # One-shot: the schema at head before anything else starts (`transient worker` refuses a
  # database that is not at head; `transient serve` would upgrade it too, under a lock).
  migrate:
    <<: *transient
    command: ["transient", "db", "upgrade"]
    depends_on:
      postgres:
        condition: service_healthy
    healthcheck:
      disable: true
    restart: "no"

  api:
    <<: *transient
    command: ["transient", "serve", "--host", "0.0.0.0", "--port", "8000"]
    ports:
      - "8000:8000"
    volumes:
      - api-data:/data  # the API key file written on the first start
      - artifacts:/artifacts
    depends_on:
      migrate:
        condition: service_completed_successfully
      redis:
        condition: service_healthy
    healthcheck:
      # ready = the database answers and the artifact store is writable
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=4)"]
      interval: 10s
      timeout: 5s
      start_period: 30s
      retries: 3
    restart: unless-stopped

  # Scalable: `docker compose up -d --scale worker=N`. No container_name and no host ports,
  # so any number of replicas can run; each runs 2 unit processes (one core each).
  worker:
    <<: *transient
    command: ["transient", "worker", "--concurrency", "2"]
    volumes:
      - artifacts:/artifacts
    depends_on:
      migrate:
        condition: service_completed_successfully
      redis:
        condition: service_healthy
    healthcheck:
      disable: true  # no HTTP here; a dead worker's units run again once their lease expires
    # Celery's warm shutdown lets running units finish; a unit killed after this is
    # claimed again by another worker when its lease (TRANSIENT_LEASE_S) expires.
    stop_grace_period: 1m
    restart: unless-stopped

volumes:
  pgdata:
  api-data:
  artifacts:
