"""Run the Alembic migrations programmatically, independent of the working directory.

Where ``migrations/`` is found (:func:`script_location`): it is a top-level folder of
the repository, beside ``api/``. In a source checkout and in an editable install
(``pip install -e .``, which maps ``api`` to the checkout) it is
``<parent of the api package>/migrations``. For a regular (wheel) install it must be
shipped as the ``migrations`` package (it has ``__init__.py`` files for that; add
``"migrations*"`` to ``[tool.setuptools.packages.find] include``), and it is then found
through the import system. The first candidate with an ``env.py`` wins.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

from alembic import command
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import Engine
from sqlalchemy.engine import URL

from .session import make_engine


def script_location() -> Path:
    """The absolute path of the Alembic ``migrations/`` folder."""
    candidates = [Path(__file__).resolve().parents[2] / "migrations"]
    spec = importlib.util.find_spec("migrations")
    if spec is not None and spec.submodule_search_locations:
        candidates += [Path(p) for p in spec.submodule_search_locations]
    for candidate in candidates:
        if (candidate / "env.py").is_file() and (candidate / "versions").is_dir():
            return candidate
    raise RuntimeError(
        "cannot find the Alembic migrations folder (looked in "
        + ", ".join(str(c) for c in candidates) + "); install Transient with its migrations"
    )


def alembic_config(url: str | URL | None = None) -> Config:
    """An Alembic :class:`Config` without an ini file; ``url`` goes to ``env.py``."""
    config = Config()
    # ConfigParser interpolation: a literal % must be doubled
    config.set_main_option("script_location", str(script_location()).replace("%", "%%"))
    if url is not None:
        config.attributes["url"] = url if isinstance(url, str) else url.render_as_string(
            hide_password=False)
    return config


def _run(url: str | URL | Engine, action, *args) -> None:
    engine = url if isinstance(url, Engine) else make_engine(url)
    try:
        with engine.connect() as connection:
            config = alembic_config()
            config.attributes["connection"] = connection
            action(config, *args)
    finally:
        if engine is not url:
            engine.dispose()


def upgrade(url: str | URL | Engine, revision: str = "head") -> None:
    """``alembic upgrade <revision>`` on ``url`` (idempotent; serialised across processes)."""
    _run(url, command.upgrade, revision)


def downgrade(url: str | URL | Engine, revision: str) -> None:
    """``alembic downgrade <revision>`` on ``url`` (``"base"`` drops every table)."""
    _run(url, command.downgrade, revision)


def current(url: str | URL | Engine) -> str | None:
    """The database's revision, or ``None`` for a database that was never migrated."""
    engine = url if isinstance(url, Engine) else make_engine(url)
    try:
        with engine.connect() as connection:
            return MigrationContext.configure(connection).get_current_revision()
    finally:
        if engine is not url:
            engine.dispose()


def head() -> str:
    """The newest revision in ``migrations/versions``."""
    result = ScriptDirectory.from_config(alembic_config()).get_current_head()
    assert result is not None
    return result
