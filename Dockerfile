# Transient: one image for `transient serve`, `transient worker` and `transient db upgrade`
# (docker-compose.yml runs all three; docs/deployment.md explains the distributed mode).
#
#   docker build -t transient .
#   docker run -p 8000:8000 -v transient-data:/data transient      # the embedded mode
#
# Two stages: the build stage installs everything into /opt/venv, the runtime stage copies
# only that virtual environment (no pip cache, no build tools, no sources).

FROM python:3.11-slim AS build

ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONDONTWRITEBYTECODE=1
RUN python -m venv /opt/venv
ENV PATH=/opt/venv/bin:$PATH
WORKDIR /src

# The dependencies first, from pyproject.toml alone: this (large) layer is rebuilt only
# when they change, not on every source edit. torch is pinned there (torch==X.Y.Z); the
# CPU wheel index offers X.Y.Z+cpu, which pip prefers to PyPI's CUDA build of the same
# version. The last command refuses an image that got a CUDA build anyway.
COPY pyproject.toml ./
RUN python -c "import tomllib; deps = tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies']; open('/tmp/requirements.txt', 'w').write('\n'.join(deps) + '\n')" \
 && pip install --extra-index-url https://download.pytorch.org/whl/cpu -r /tmp/requirements.txt \
 && python -c "import sys, torch; sys.exit(f'torch {torch.__version__} is a CUDA build' if torch.version.cuda else 0)"

# Then the package itself (README.md is its long description; migrations/ ships as a package).
COPY README.md ./
COPY core ./core
COPY api ./api
COPY workers ./workers
COPY migrations ./migrations
RUN pip install --no-deps . \
 && transient --help > /dev/null


FROM python:3.11-slim

ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    TRANSIENT_DATA_DIR=/data

# A non-root user. /data (the data directory: the API key file, the SQLite database of the
# embedded mode) and /artifacts (the shared store of the distributed mode) belong to it, so
# that a named volume mounted there starts out writable by it.
RUN useradd --system --user-group --uid 10001 --create-home --home-dir /home/transient \
        --shell /usr/sbin/nologin transient \
 && mkdir -p /data /artifacts \
 && chown transient:transient /data /artifacts

COPY --from=build /opt/venv /opt/venv

USER transient
WORKDIR /home/transient
EXPOSE 8000

# No curl in the slim image: python asks /healthz (the process is up). `transient worker`
# serves no HTTP: docker-compose.yml disables this check for the worker and migrate services.
HEALTHCHECK --interval=30s --timeout=5s --start-period=30s --retries=3 \
    CMD ["python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=4)"]

CMD ["transient", "serve", "--host", "0.0.0.0", "--port", "8000"]
