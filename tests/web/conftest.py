"""Browser tests: Playwright for Python driving Debian's Chromium (``/usr/bin/chromium``,
never a downloaded browser) against a real ``transient serve`` process on a free port.

``TRANSIENT_SCREENSHOTS=DIR`` also copies each page's screenshot to ``DIR`` (the README's
``docs/screenshots/`` are made so); they always go to the test's temporary directory.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest

from core.recordings import write_folder
from core.simulation import simulate
from tests.api.helpers import folder_zip, free_port, start, stop

CHROMIUM = "/usr/bin/chromium"

# every CSP violation a page reports, kept where the test can read it
WATCH_CSP = """
window.__csp = [];
document.addEventListener('securitypolicyviolation', (e) => {
  window.__csp.push({directive: e.violatedDirective, blocked: e.blockedURI, sample: e.sample});
});
"""


@dataclass
class Service:
    base: str
    key: str
    data_dir: Path

    def client(self) -> httpx.Client:
        return httpx.Client(base_url=self.base, timeout=120,
                            headers={"Authorization": f"Bearer {self.key}"})


def unlabelled_zip(directory: Path, file: str) -> bytes:
    """A zip of a folder-format directory with ``file``'s events removed (a recording left
    for the operator to label)."""
    def drop(labels: list) -> None:
        for entry in labels:
            if entry["file"] == file:
                entry["events"] = []

    return folder_zip(directory, drop)


@pytest.fixture(scope="session")
def snap_folder(tmp_path_factory) -> tuple[Path, dict[str, int]]:
    """4 parts × 3 recordings of the simulated snap (as ``transient simulate`` writes them)
    and each file's true event index."""
    directory = tmp_path_factory.mktemp("snap")
    dataset = simulate("snap", parts=4, per_part=3, seed=7)
    write_folder(dataset.recordings, directory)
    return directory, {f"{r.name}.csv": r.events[0].index for r in dataset}


@pytest.fixture(scope="session")
def service(tmp_path_factory) -> Iterator[Service]:
    """One service for every browser test (a cold start takes tens of seconds here)."""
    root, port = tmp_path_factory.mktemp("serve"), free_port()
    data_dir = root / "data"
    process = start(data_dir, port, log=root / "serve.log", timeout_s=300)
    try:
        yield Service(f"http://127.0.0.1:{port}", (data_dir / "api-key").read_text().strip(),
                      data_dir)
    finally:
        stop(process)


@pytest.fixture(scope="session")
def browser() -> Iterator:
    from playwright.sync_api import sync_playwright

    if not Path(CHROMIUM).exists():
        pytest.fail(f"{CHROMIUM} is missing: apt-get install chromium (.ci/run does)")
    with sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=CHROMIUM,
                                              args=["--no-sandbox"])
        yield chromium
        chromium.close()


@pytest.fixture
def page(browser, service, tmp_path) -> Iterator:
    context = browser.new_context(base_url=service.base, accept_downloads=True,
                                  viewport={"width": 1400, "height": 1000})
    context.add_init_script(WATCH_CSP)
    page = context.new_page()
    page.set_default_timeout(30_000)
    page.on("dialog", lambda dialog: dialog.accept())
    yield page
    context.close()


class Shots:
    """Screenshots of each page: the test's tmp dir, and ``$TRANSIENT_SCREENSHOTS``."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        self.published = os.environ.get("TRANSIENT_SCREENSHOTS")

    def take(self, page, name: str, full_page: bool = True) -> Path:
        path = self.directory / f"{name}.png"
        page.screenshot(path=str(path), full_page=full_page)
        if self.published:
            Path(self.published).mkdir(parents=True, exist_ok=True)
            shutil.copy(path, Path(self.published) / path.name)
        return path


@pytest.fixture
def shots(tmp_path) -> Shots:
    return Shots(tmp_path)


def sign_in(page, key: str) -> None:
    page.goto("/")
    page.get_by_label("API key").fill(key)
    page.get_by_role("button", name="Sign in").click()
    page.wait_for_url("**/datasets")


def csp_violations(page) -> list[dict]:
    return page.evaluate("window.__csp")


# what a control needs to have a name: text, a label, aria-label(ledby), title, alt, value
UNNAMED = """
() => {
  const name = (el) => {
    if (el.getAttribute('aria-label')) return el.getAttribute('aria-label');
    const by = el.getAttribute('aria-labelledby');
    if (by) return by.split(' ')
      .map((i) => document.getElementById(i)?.textContent || '').join(' ');
    if (el.labels && el.labels.length)
      return Array.from(el.labels).map((l) => l.textContent).join(' ');
    if (el.tagName === 'INPUT' && ['submit', 'button'].includes(el.type)) return el.value;
    return (el.textContent || el.title || el.alt || '').trim();
  };
  const controls = document.querySelectorAll(
    'a[href], button, input:not([type=hidden]), select, textarea, [tabindex], iframe');
  return Array.from(controls).filter((el) => el.tagName === 'IFRAME' ? !el.title : !name(el).trim())
    .map((el) => el.outerHTML.slice(0, 120));
}
"""


def unnamed_controls(page) -> list[str]:
    return page.evaluate(UNNAMED)
