"""The web app with the keyboard alone, and its Content-Security-Policy in the browser."""

from __future__ import annotations

import re

import httpx

from tests.api.helpers import folder_zip
from tests.web.conftest import csp_violations, unnamed_controls


def dataset_via_api(service, folder, name: str) -> tuple[str, list[dict]]:
    with service.client() as api:
        ds = api.post("/v1/datasets", json={"name": name}).json()["id"]
        imported = api.post(f"/v1/datasets/{ds}/import",
                            files={"file": ("d.zip", folder_zip(folder), "application/zip")})
        assert imported.status_code == 201, imported.text
    return ds, imported.json()["recordings"]


def tab_to(page, matches, limit: int = 150, backwards: bool = False) -> str:
    """Press Tab (Shift+Tab) until the focused element's description matches."""
    for _ in range(limit):
        page.keyboard.press("Shift+Tab" if backwards else "Tab")
        focused = page.evaluate("""() => { const e = document.activeElement;
            const label = e.getAttribute('aria-label') || '';
            return `${e.tagName} ${label} ${e.textContent.trim().slice(0, 80)}`; }""")
        if matches(focused):
            return focused
    raise AssertionError("no focusable element matched")


def test_keyboard_only_sign_in_navigate_and_label(page, service, snap_folder, shots):
    folder, _ = snap_folder
    dataset_id, recordings = dataset_via_api(service, folder, "keyboard")
    target = recordings[0]
    page.goto("/signin")
    page.keyboard.type(service.key)  # the key field has the focus
    page.keyboard.press("Enter")
    page.wait_for_url("**/datasets")
    tab_to(page, lambda f: f.startswith("A ") and "keyboard" in f)
    page.keyboard.press("Enter")
    page.wait_for_url(f"**/datasets/{dataset_id}")
    tab_to(page, lambda f: f.startswith("A ") and target["original_name"] in f)
    page.keyboard.press("Enter")
    page.wait_for_selector("body[data-plot-ready]")
    focused = tab_to(page, lambda f: "Channel Fx" in f)
    assert "Enter adds an event" in focused
    cursor = int(page.get_attribute("#viewer", "data-samples")) // 2  # where it starts
    for _ in range(3):
        page.keyboard.press("ArrowRight")
    page.keyboard.press("Enter")  # an event at the cursor
    assert page.locator("[data-events-table] tr", has_text=str(cursor + 3)).count() == 1
    page.keyboard.press("n")  # select the next event (wraps to the first)
    page.keyboard.press("Alt+ArrowLeft")  # move it one sample
    page.keyboard.press("Control+z")  # and undo the move
    page.keyboard.press("p")
    selected = page.inner_text("[data-events-table] tr.selected")
    page.keyboard.press("Delete")
    page.keyboard.press("Control+z")  # undo the removal too
    assert page.locator("[data-events-table] tr").count() == len(target["events"]) + 1
    assert selected
    tab_to(page, lambda f: f.startswith("BUTTON") and "Save events" in f, backwards=True)
    page.keyboard.press("Enter")
    page.wait_for_selector("[data-status]:text-matches('Saved')")
    with service.client() as api:
        events = api.get(f"/v1/recordings/{target['id']}").json()["events"]
    assert {"label": target["events"][0]["label"], "index": cursor + 3} in events
    assert len(events) == len(target["events"]) + 1
    assert unnamed_controls(page) == [] and csp_violations(page) == []


def test_csp_blocks_inline_script_and_forms_need_the_csrf_token(page, service):
    page.goto("/signin")
    page.get_by_label("API key").fill(service.key)
    page.get_by_role("button", name="Sign in").click()
    page.wait_for_url("**/datasets")
    policy = page.evaluate("""async () => (await fetch('/datasets')).headers
                           .get('content-security-policy')""")
    assert "unsafe-inline" not in policy and "script-src 'self'" in policy
    # an injected inline script does not run, and the browser reports the violation
    page.evaluate("""() => { const s = document.createElement('script');
                     s.textContent = 'window.__inlineRan = true;';
                     document.body.appendChild(s); }""")
    page.evaluate("""() => { const d = document.createElement('div');
                     d.innerHTML = '<img src=x onerror="window.__handlerRan = true">';
                     document.body.appendChild(d); }""")
    page.wait_for_function("window.__csp.length >= 2")
    assert page.evaluate("window.__inlineRan") is None
    assert page.evaluate("window.__handlerRan") is None
    directives = {v["directive"] for v in csp_violations(page)}
    assert directives <= {"script-src-elem", "script-src-attr"}
    # a state-changing request riding on the session cookie needs the CSRF token
    status = page.evaluate("""async () => (await fetch('/v1/datasets', {method: 'POST',
        headers: {'Content-Type': 'application/json'}, body: '{"name": "no-token"}'})).status""")
    assert status == 403
    token = page.get_attribute('meta[name="csrf-token"]', "content")
    status = page.evaluate("""async (token) => (await fetch('/v1/datasets', {method: 'POST',
        headers: {'Content-Type': 'application/json', 'X-CSRF-Token': token},
        body: '{"name": "with-token"}'})).status""", token)
    assert status == 201
    # a form posted from another origin is refused, and so is a wrong token
    cookies = {c["name"]: c["value"] for c in page.context.cookies()}
    forged = httpx.post(f"{service.base}/datasets", cookies=cookies,
                        data={"name": "forged", "csrf_token": "0" * 64})
    assert forged.status_code == 403
    other_site = httpx.post(f"{service.base}/signin", data={"key": service.key},
                            headers={"Origin": "http://evil.example"})
    assert other_site.status_code == 403
    with service.client() as api:
        names = {d["name"] for d in api.get("/v1/datasets").json()}
    assert "with-token" in names and "no-token" not in names and "forged" not in names
    assert re.fullmatch(r"[0-9a-f]{64}", token)


def test_a_marker_dragged_moves_its_event_and_undo_puts_it_back(page, service, snap_folder):
    folder, _ = snap_folder
    _, recordings = dataset_via_api(service, folder, "drag")
    target = recordings[1]
    event = target["events"][0]["index"]
    page.goto("/signin")
    page.get_by_label("API key").fill(service.key)
    page.get_by_role("button", name="Sign in").click()
    page.goto(f"/recordings/{target['id']}")
    page.wait_for_selector("body[data-plot-ready]")
    over = page.locator(".plot .u-over").first
    box = over.bounding_box()
    # where uPlot draws the event's marker, in page pixels
    x = box["x"] + box["width"] * event / (target["n_samples"] - 1)
    y = box["y"] + box["height"] / 2
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x + 40, y, steps=5)
    page.mouse.up()
    moved = int(page.locator("[data-events-table] tr").first.locator("td").nth(1).inner_text())
    assert moved > event + 5
    assert page.locator("[data-events-table] tr").count() == 1  # moved, not added
    page.get_by_role("button", name="Undo").click()
    back = int(page.locator("[data-events-table] tr").first.locator("td").nth(1).inner_text())
    assert back == event
    assert csp_violations(page) == []
