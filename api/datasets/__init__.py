"""Datasets and recordings: routes, schemas, service and repository (SPEC §2, §5)."""
