"""What operators see of a running service: Prometheus metrics (``metrics``), structured
JSON logs carrying the request, job and unit ids (``logs``), and the ASGI middleware that
ties a request to both (``middleware``)."""
