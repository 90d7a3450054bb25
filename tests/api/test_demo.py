"""`transient demo`, the README's main command: the whole flow through a real `transient
serve` process (every HTTP status is checked by the demo itself, which stops at the first
unexpected one), ending with the bundle alone detecting the held-out part's event."""

from __future__ import annotations

import re
import subprocess
import time

from core.bundle import read_bundle, read_test_vectors
from tests.api.helpers import TRANSIENT
from tests.workers.cluster import clean_environment


def test_the_demo_runs_the_whole_flow_and_detects_the_held_out_event(tmp_path):
    data = tmp_path / "demo"
    start = time.monotonic()
    done = subprocess.run([TRANSIENT, "demo", "--data-dir", str(data)], capture_output=True,
                          text=True, timeout=600, env=clean_environment() | {"COLUMNS": "200"})
    seconds = time.monotonic() - start
    assert done.returncode == 0, done.stdout + done.stderr
    out = done.stdout
    for step in ("1. started the service", "2. simulated the snap motion and imported 60",
                 "3. submitted a quick search", "4. registered snap-demo version 1",
                 "5. the bundle alone"):
        assert step in out, out
    fired = re.search(r"the detector fired at sample (\d+): (-?\d+) ms after the event", out)
    assert fired, out
    assert 0 <= int(fired.group(2)) <= 100  # within the hit interval, not a false alarm
    # the threshold baseline on the held-out part: a delay, or honestly a miss
    assert re.search(r"the threshold baseline \(\w+\) (fired -?\d+ ms|missed)", out), out
    flat = " ".join(out.split())  # rich wraps long lines
    # the learned detector beats the threshold baseline: it catches more events with fewer
    # false alarms, or as many and earlier (12 groups: 3 test, 4 validation, 5 training)
    six = re.search(r"6\. on the job's 20 validation recordings the detector caught (\d+) of "
                    r"(\d+) events with (\d+) false alarms, .* the threshold baseline caught "
                    r"(\d+) with (\d+) false alarms, .*: (-?\d+) ms earlier", flat)
    assert six, out
    hits, events, alarms, base_hits, base_alarms, saved = map(int, six.groups())
    assert hits == events and alarms == 0
    assert base_hits < hits or base_alarms > alarms or saved > 0, out
    assert re.search(r"on its 15 test recordings \(groups no choice of the search saw\): "
                     r"\d+ of 15 events", flat), out
    bundle = data / "out" / "snap-demo-v1.zip"
    _, manifest = read_bundle(bundle)
    assert manifest["model"] == {"name": "snap-demo", "version": 1}
    assert read_test_vectors(bundle)["scores"].size > 0
    assert next((data / "out").glob("report-*.html")).read_text().startswith("<!")
    print(f"demo: {seconds:.0f} s")
