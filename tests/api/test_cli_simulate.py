"""``transient simulate --difficulty hard``, ``--long-log`` and ``--sensor ft+joints``, run
as a user runs them (real subprocesses), read back with the folder loader."""

import subprocess
import sys
from pathlib import Path

import numpy as np

from core.recordings import load_folder
from core.simulation import simulate

TRANSIENT = [str(Path(sys.executable).with_name("transient"))]


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*TRANSIENT, *args], capture_output=True, text=True, timeout=300)


def test_hard_ft_plus_joints_writes_what_simulate_returns(tmp_path):
    done = run("simulate", "--motion", "slide", "--parts", "2", "--per-part", "2",
               "--sensor", "ft+joints", "--difficulty", "hard", "--seed", "3",
               "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    assert "wrote 4 recordings of 2 parts, 4 events" in done.stderr
    back = load_folder(tmp_path)
    expected = simulate("slide", parts=2, per_part=2, seed=3, sensor="ft+joints",
                        difficulty="hard")
    assert back.channels == expected.channels and len(back.channels) == 13
    for a, b in zip(expected, back, strict=True):
        assert a.events == b.events
        np.testing.assert_allclose(b.data, a.data, rtol=1e-12, atol=1e-12)


def test_long_log_writes_several_events_per_recording(tmp_path):
    done = run("simulate", "--parts", "2", "--per-part", "1", "--long-log",
               "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    back = load_folder(tmp_path)
    assert all(len(r.event_indices("snap")) >= 10 for r in back)


def test_an_unknown_difficulty_is_refused_naming_the_option(tmp_path):
    done = run("simulate", "--difficulty", "extreme", "--out", str(tmp_path))
    assert done.returncode != 0 and "--difficulty" in done.stderr
    assert not any(tmp_path.iterdir())
