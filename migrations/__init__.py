"""Alembic environment and versions (a package only so that it can be installed)."""
