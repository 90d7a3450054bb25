"""Training jobs: submission and views (service, router), the unit lifecycle shared by every
executor (lifecycle, reducer), and the prepared data stored by content hash (prepared)."""
