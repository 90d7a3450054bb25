"""Webhooks (SPEC §5): a job's ``notify_url`` hears of its end, signed with the
workspace's secret, from an outbox that ``transient serve`` delivers (workers/webhooks.py)."""
