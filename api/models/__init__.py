"""The model registry: versions registered by succeeded jobs, aliases, bundles, detection."""
