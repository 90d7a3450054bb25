"""Page timings in the browser (printed; never asserted): a dataset of 60 recordings and
a recording of 800,000 samples — first contentful paint, and the plot drawn."""

from __future__ import annotations

import io
import statistics

import numpy as np

from core.recordings import write_folder
from core.simulation import simulate
from tests.api.helpers import folder_zip
from tests.web.conftest import sign_in

RUNS = 3


def first_paint(page) -> float:
    return page.evaluate("""() => new Promise((done) => {
        const seen = performance.getEntriesByName('first-contentful-paint');
        if (seen.length) return done(seen[0].startTime);
        new PerformanceObserver((list) => done(list.getEntries()[0].startTime))
            .observe({type: 'paint', buffered: true});
    })""")


def timed(page, url: str, plot: bool) -> tuple[float, float | None]:
    page.goto(url)
    paint = first_paint(page)
    ready = None
    if plot:
        page.wait_for_selector("body[data-plot-ready]", timeout=120_000)
        ready = float(page.get_attribute("body", "data-plot-ready"))
    return paint, ready


def test_page_timings_60_recordings_and_800k_samples(page, service, tmp_path, shots):
    folder = tmp_path / "sixty"
    write_folder(simulate("snap", parts=12, per_part=5, seed=11).recordings, folder)
    rng = np.random.default_rng(0)
    long = np.cumsum(rng.normal(0, 0.01, (800_000, 6)), axis=0)
    for at in range(50_000, 800_000, 100_000):
        long[at:, 2] -= 3.0  # a snap now and then
    buffer = io.BytesIO()
    np.savez(buffer, data=long, channels=np.array(["Fx", "Fy", "Fz", "Tx", "Ty", "Tz"]))
    with service.client() as api:
        ds = api.post("/v1/datasets", json={"name": "sixty"}).json()["id"]
        sixty = api.post(f"/v1/datasets/{ds}/import", files={
            "file": ("sixty.zip", folder_zip(folder), "application/zip")})
        assert sixty.status_code == 201
        short = sixty.json()["recordings"][0]
        big_ds = api.post("/v1/datasets", json={"name": "long-log",
                                                "sample_rate_hz": 250}).json()["id"]
        big = api.post(f"/v1/datasets/{big_ds}/recordings", data={"group": "cell1"},
                       files={"file": ("long.npz", buffer.getvalue(), "application/zip")})
        assert big.status_code == 201, big.text
    sign_in(page, service.key)
    dataset_runs = [timed(page, f"/datasets/{ds}", plot=False) for _ in range(RUNS)]
    assert page.locator("table[aria-label=Recordings] tbody tr").count() == 60
    # the peer, in the same browser: a recording of a few hundred samples
    short_runs = [timed(page, f"/recordings/{short['id']}", plot=True) for _ in range(RUNS)]
    recording_runs = [timed(page, f"/recordings/{big.json()['id']}", plot=True)
                      for _ in range(RUNS)]
    shots.take(page, "recording-800k", full_page=False)
    paint_ds = statistics.median(p for p, _ in dataset_runs)
    paint_rec = statistics.median(p for p, _ in recording_runs)
    ready_rec = statistics.median(r for _, r in recording_runs)
    ready_short = statistics.median(r for _, r in short_runs)
    print(f"\nweb timings (median of {RUNS}, ms): dataset page of 60 recordings: first paint "
          f"{paint_ds:.0f}; recording of 800,000 samples × 6 channels: first paint "
          f"{paint_rec:.0f}, plot ready {ready_rec:.0f}; peer, recording of "
          f"{short['n_samples']} samples: plot ready {ready_short:.0f} "
          f"(ratio {ready_rec / ready_short:.2f})")
    print("runs:", dataset_runs, recording_runs, short_runs)
    assert all(r is not None and r > p for p, r in recording_runs)
    # zoom in to full resolution: a range of 1,000 samples comes whole
    page.locator(".plot").first.focus()
    assert page.get_attribute("#viewer", "data-loaded") == "minmax 0 800000"
    for _ in range(10):
        page.keyboard.press("+")
    page.wait_for_selector("#viewer[data-loaded^='full ']")
    _, start, stop = page.get_attribute("#viewer", "data-loaded").split()
    assert int(stop) - int(start) < 2_000  # every sample of the zoomed range
    shots.take(page, "recording-800k-zoomed", full_page=False)
