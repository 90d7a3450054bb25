"""Upload building blocks: a bounded streaming multipart parser and a safe zip reader."""
