"""The operators' web app in a real browser (Chromium via Playwright) against a real
``transient serve``: the whole flow a new user takes, keyboard only, and the CSP."""

from __future__ import annotations

import base64
import io
import re
import zipfile

from tests.web.conftest import csp_violations, sign_in, unlabelled_zip, unnamed_controls

JOB_TIMEOUT_MS = 900_000  # a quick search on a shared 2-core machine


def drop_file(page, selector: str, name: str, data: bytes, mime: str) -> None:
    """Drag and drop a file onto ``selector`` as a browser does (DataTransfer + drop)."""
    page.evaluate("""([selector, name, b64, mime]) => {
        const bytes = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
        const transfer = new DataTransfer();
        transfer.items.add(new File([bytes], name, {type: mime}));
        const zone = document.querySelector(selector);
        for (const type of ['dragenter', 'dragover', 'drop']) {
          zone.dispatchEvent(new DragEvent(type, {dataTransfer: transfer, bubbles: true,
                                                  cancelable: true}));
        }
    }""", [selector, name, base64.b64encode(data).decode(), mime])


def checked_page(page, shots, name: str) -> None:
    """Every control of the page has an accessible name, no CSP violation; screenshot."""
    assert unnamed_controls(page) == [], name
    assert csp_violations(page) == [], name
    shots.take(page, name)


def wait_for_job(page) -> None:
    page.wait_for_selector("[data-job-status]:text-matches('succeeded|failed|cancelled')",
                           timeout=JOB_TIMEOUT_MS)
    assert page.inner_text("[data-job-status]") == "succeeded", page.inner_text("#progress")


def submit_job(page, dataset_id: str, seed: int) -> None:
    page.goto(f"/jobs?dataset_id={dataset_id}")
    page.get_by_label("Event label").fill("snap")
    page.get_by_label("Profile").select_option("quick")
    page.get_by_label("Seed").fill(str(seed))
    page.get_by_role("button", name="Submit").click()
    page.wait_for_url(re.compile(r".*/jobs/[0-9a-f-]{36}$"))


def test_sign_in_upload_label_train_compare_download(page, service, snap_folder, shots):
    folder, truth = snap_folder
    unlabelled = "part01_rec1.csv"
    page.goto("/datasets")
    assert "/signin" in page.url  # no session yet
    checked_page(page, shots, "signin")
    sign_in(page, service.key)
    cookie = next(c for c in page.context.cookies() if c["name"] == "transient_session")
    assert cookie["httpOnly"] and cookie["sameSite"] == "Strict"
    assert service.key not in cookie["value"] and page.evaluate("document.cookie") == ""

    # upload: a zip dropped on the datasets page becomes a dataset
    page.get_by_label("Name", exact=True).fill("snap-web")
    drop_file(page, "[data-create-from-zip]", "snap-web.zip",
              unlabelled_zip(folder, unlabelled), "application/zip")
    page.wait_for_url(re.compile(r".*/datasets/[0-9a-f-]{36}$"))
    dataset_id = page.url.rsplit("/", 1)[1]
    assert page.locator("table[aria-label=Recordings] tbody tr").count() == len(truth)
    checked_page(page, shots, "dataset")
    page.goto("/datasets")
    assert "snap-web" in page.inner_text("table[aria-label=Datasets]")
    checked_page(page, shots, "datasets")

    # label: accept the strongest suggestion, add one event by clicking the plot, save
    page.goto(f"/datasets/{dataset_id}")
    page.get_by_role("link", name=unlabelled).click()
    page.wait_for_selector("body[data-plot-ready]")
    assert page.locator(".plot").count() == 6  # every channel
    page.get_by_role("button", name="Suggest events").click()
    first = page.locator("[data-suggestions-table] tr").first
    first.wait_for()
    suggested = int(first.locator("td").nth(1).inner_text())
    assert abs(suggested - truth[unlabelled]) <= 2
    first.get_by_role("button", name=re.compile("^Accept suggestion 1")).click()
    page.get_by_label("Label", exact=True).fill("touch")
    over = page.locator(".plot .u-over").first
    box = over.bounding_box()
    over.click(position={"x": box["width"] * 0.25, "y": box["height"] / 2})
    assert page.locator("[data-events-table] tr").count() == 2
    page.get_by_role("button", name="Save events").click()
    page.wait_for_selector("[data-status]:text('Saved 2 event(s).')")
    checked_page(page, shots, "recording")
    recording_id = page.url.rsplit("/", 1)[1]
    with service.client() as api:
        events = api.get(f"/v1/recordings/{recording_id}").json()["events"]
    assert [e["label"] for e in events] == ["touch", "snap"]
    assert events[1]["index"] == suggested and 0 < events[0]["index"] < suggested

    # train twice (two versions), watching the progress until each succeeds
    submit_job(page, dataset_id, seed=0)
    page.wait_for_selector("#progress")
    shots.take(page, "job-running")
    wait_for_job(page)
    page.wait_for_selector("iframe.report")
    # the first request renders the report (seconds of plotting); it shows inside the frame
    report = page.frame_locator("iframe.report")
    assert "Transient" in report.locator("h1").first.inner_text(timeout=300_000), \
        page.frames[-1].content()[:2000]
    checked_page(page, shots, "job")
    submit_job(page, dataset_id, seed=1)
    wait_for_job(page)
    page.goto("/jobs")
    assert page.locator("table[aria-label=Jobs] tbody tr").count() == 2
    checked_page(page, shots, "jobs")

    # the firing of a version overlaid on the recording
    page.goto(f"/recordings/{recording_id}")
    page.wait_for_selector("body[data-plot-ready]")
    page.get_by_label("Model version").select_option("snap@2")
    page.get_by_role("button", name="Show firing").click()
    page.wait_for_selector("[data-status]:text-matches('snap v2: .* hit')")
    shots.take(page, "recording-firing")

    # models: versions, an alias, compare two versions, download the bundle
    page.goto("/models")
    checked_page(page, shots, "models")
    page.get_by_role("link", name="snap", exact=True).click()
    page.get_by_label("Alias").fill("production")
    page.get_by_label("points at").select_option("2")
    page.get_by_role("button", name="Set alias").click()
    assert "production → v2" in page.inner_text("main")
    checked_page(page, shots, "model")
    page.get_by_label("Version", exact=True).select_option("2")
    page.get_by_label("against").select_option("1")
    page.get_by_role("button", name="Compare").click()
    rows = page.locator("table[aria-label='Comparison per recording'] tbody tr")
    assert rows.count() == len(truth)
    totals = page.locator("table[aria-label='Comparison per recording'] tfoot td")
    assert totals.count() == 6
    checked_page(page, shots, "compare")
    page.go_back()
    with page.expect_download() as download:
        page.get_by_role("link", name="Download v2 bundle").click()
    path = download.value.path()
    assert download.value.suggested_filename == "snap-v2.zip"
    with zipfile.ZipFile(io.BytesIO(open(path, "rb").read())) as bundle:
        assert "manifest.json" in bundle.namelist()

    # keys: create one (shown once), revoke it
    page.goto("/keys")
    page.get_by_role("button", name="Create a key").click()
    created = page.get_by_label("The new key").input_value()
    assert created.startswith("tr_")
    prefix = created.split("_")[1]
    checked_page(page, shots, "keys")
    page.get_by_role("button", name=f"Revoke key {prefix}").click()
    assert "revoked" in page.locator("tr", has_text=prefix).inner_text()
    with service.client() as api:
        revoked = api.get("/v1/datasets", headers={"Authorization": f"Bearer {created}"})
    assert revoked.status_code == 401
