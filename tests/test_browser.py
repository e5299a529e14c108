"""The explorer in a real browser: headless Chromium (Debian's package) driven by Playwright, WebGL through
SwiftShader (see shared/notes/browser-testing.md). It launches the explorer, clicks a start and a goal on the
map, checks that both plans were drawn and that the verdicts appeared in the page, uses the panel's camera and
export buttons, and saves the screenshots used in the README (assets/screenshots/).

Skipped with a reason when Chromium or Playwright is missing, except in CI (CI=true), where that fails.
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np
import pytest

from explorer.layout import project_to_pixel, world_to_pixel
from explorer.screenshots import ARGS, CHROMIUM, SHOTS, dismiss_notifications, scene_has

W, H = 1280, 720


def _require_browser() -> None:
    missing = []
    if not CHROMIUM.exists():
        missing.append(f"{CHROMIUM} is absent (install it: apt-get install -y chromium)")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        missing.append("the playwright package is not installed (pip install playwright)")
    if missing:
        reason = "; ".join(missing)
        if os.environ.get("CI") == "true":
            pytest.fail(f"the browser test must run in CI: {reason}")
        pytest.skip(reason)


def _wait(predicate, timeout: float, what: str) -> None:
    deadline = time.time() + timeout
    while not predicate():
        if time.time() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.05)


def _click_until_picked(page, recorder, pixel, what: str, tries: int = 5, timeout: float = 30.0) -> str:
    """Click where `pixel()` says (worked out afresh each try from the server's copy of the camera) until the
    server picks something; returns what it picked.

    Just after a tab opens, the server has set its camera but a loaded browser may not have drawn with it yet, so
    the first click can land off the map or in a wall: the server reports that click as "ignored" or "refused"
    (nothing changed), and only then is it clicked again, so a click is never counted twice."""
    seen = []
    for _ in range(tries):
        n = len(recorder.clicks)
        page.mouse.click(*pixel())
        _wait(lambda: len(recorder.clicks) > n, timeout, f"the {what} click to reach the server "
              f"(clicks so far: {seen or 'none'})")
        seen.append(recorder.clicks[n])
        if seen[-1] not in ("ignored", "refused"):
            return seen[-1]
        time.sleep(1.0)  # let the browser draw with the camera the server set
    raise AssertionError(f"the {what} click missed the map {tries} times (the server picked: {seen})")


def test_click_start_and_goal_in_a_real_browser(tmp_path):
    _require_browser()
    from playwright.sync_api import sync_playwright

    from explorer.app import Explorer
    from explorer.testing import record

    # k = 16 keeps the first fit on a fresh machine to ~2 s; the fit cache goes to a temporary folder.
    app = Explorer("tunnels", port=0, n_clusters=16, cache_dir=tmp_path)
    try:
        app.wait_ready(60)
        SHOTS.mkdir(parents=True, exist_ok=True)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=ARGS)
            try:
                page = browser.new_page(viewport={"width": W, "height": H}, accept_downloads=True)
                page.goto(app.url())
                page.wait_for_function("() => !document.body.innerText.includes('Connecting')", timeout=20000)
                _wait(lambda: len(app.tabs) == 1, 20, "the tab to connect (needs WebGL)")
                view = next(iter(app.tabs.values()))
                record(view)
                _wait(lambda: view.loaded, 20, "both models to be drawn")
                page.wait_for_function(scene_has("/map1/layer0/clusters"), timeout=20000)
                dismiss_notifications(page)  # no toast over the map to swallow a click
                cam = view.client.camera
                cx = view.layout.centres_x[0]

                def click(x: float, y: float, what: str) -> str:
                    return _click_until_picked(page, view.observer, lambda: world_to_pixel(
                        cx + x, y, 0.0, cam.position, cam.fov, cam.aspect, W, H), what)

                assert click(-0.6, 0.4, "start") == "start"  # upper-left room
                np.testing.assert_allclose(view.state.start, [-0.6, 0.4], atol=0.02)
                assert click(-0.3, 0.8, "goal") == "goal"  # same room
                assert view.observer.plans_drawn.wait(10), "the goal click did not plan"

                # server side: both walkthroughs exist in this tab's scene
                for i in range(2):
                    assert view.client.scene.get_handle_by_name(f"/map{i}/plan/path") is not None
                    assert view.client.scene.get_handle_by_name(f"/map{i}/plan/goal") is not None
                # browser side: the scene nodes arrived and the verdicts are on the page
                page.wait_for_function(scene_has("/map0/plan/path"), timeout=20000)
                page.wait_for_function(scene_has("/map1/plan/path"), timeout=20000)
                for i in range(2):
                    plan = view.panes[i].plan
                    assert plan is not None and plan.headline in ("feasible", "infeasible", "no plan")
                    page.get_by_text(f"{plan.headline} — {plan.text()[:25]}", exact=False).first.wait_for(
                        timeout=10000)
                dismiss_notifications(page)
                time.sleep(2.5)  # let software WebGL finish fading the new nodes in
                page.screenshot(path=str(SHOTS / "explorer.png"))

                # the panel's buttons: export the plan as JSON, then the latent view, then a PNG of it
                with page.expect_download(timeout=10000) as dl:
                    page.get_by_role("button", name="Export plan (JSON)").click()
                assert dl.value.suggested_filename == "cigan-plan.json"
                page.get_by_role("button", name="Latent orbit").click()
                _wait(lambda: view.client.camera.look_at[1] > 1, 10, "the camera to move to the latent views")
                dismiss_notifications(page)
                time.sleep(2.5)
                page.screenshot(path=str(SHOTS / "latent.png"))
                with page.expect_download(timeout=20000) as dl:
                    page.get_by_role("button", name="Export view (PNG)").click()
                assert dl.value.suggested_filename == "cigan-view.png"
                assert view.observer.last_png is not None and view.observer.last_png.shape[:2] == (cam.image_height, cam.image_width)
            finally:
                browser.close()
    finally:
        app.stop()


def test_live_training_in_a_real_browser(tmp_path):
    """Start a short training from the panel: the progress bar and the loss plot render, the left map shows the
    in-progress model, Stop ends it and the saved model takes the map; screenshot assets/screenshots/training.png."""
    _require_browser()
    from playwright.sync_api import Error as PlaywrightError
    from playwright.sync_api import sync_playwright

    from explorer.app import Explorer
    from explorer.screenshots import open_tab

    app = Explorer("tunnels", port=0, n_clusters=16, cache_dir=tmp_path, runs=tmp_path)
    view = None
    try:
        app.wait_ready(60)
        SHOTS.mkdir(parents=True, exist_ok=True)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=ARGS)
            try:
                page, view = open_tab(browser, app)
                view.training.options = {"log_every": 25, "snapshot_every": 100}
                view.panel.train_iterations.value = 100_000
                page.get_by_text("Train Causal InfoGAN").first.click()
                page.get_by_role("button", name="Start training").click()
                _wait(lambda: view.training.job is not None, 20, "the Start click to reach the server")
                job = view.training.job
                _wait(lambda: view.observer.live_draws >= 2, 120, "two snapshots of the in-progress model")
                page.wait_for_function("() => document.querySelectorAll('.uplot').length > 0", timeout=20000)
                page.get_by_text("Training (binary latent on tunnels): iteration", exact=False).first.wait_for(
                    timeout=10000)
                dismiss_notifications(page)
                for attempt in range(10):  # the panel shows the loss plot; it is redrawn as losses arrive
                    try:
                        page.locator(".uplot").first.scroll_into_view_if_needed(timeout=5000)
                        break
                    except PlaywrightError:  # replaced between finding and scrolling: find it again
                        time.sleep(0.3)
                page.get_by_role("button", name="Stop").click()
                assert job.done.wait(60), job.describe()
                time.sleep(2.0)  # the loss plot is redrawn on every update: shoot it once updates have stopped
                page.screenshot(path=str(SHOTS / "training.png"))
                assert job.status == "stopped" and job.method in app.registry.methods("tunnels")
                _wait(lambda: view.state.methods[0] == job.method and view.panes[0].views is not None, 60,
                      "the saved model to take the left map")
                page.get_by_text("Stopped at iteration", exact=False).first.wait_for(timeout=10000)
            finally:
                browser.close()
    finally:
        if view is not None and view.training.job is not None:  # a failed assertion must not leave the training thread running
            view.training.job.stop()
            view.training.job.done.wait(60)
        app.stop()


def test_rope_explorer_in_a_real_browser():
    """The shipped rope model (assets/models/rope-cigan): the PCA view of encoded frames with thumbnails draws in
    the browser, a click on two data frames plans between them, the generated strip and the billboards along the
    latent path appear; screenshot assets/screenshots/rope.png."""
    _require_browser()
    from playwright.sync_api import sync_playwright

    from explorer.registry import ASSETS
    from explorer.rope_view import RopeExplorer
    from explorer.testing import record

    app = RopeExplorer(ASSETS / "models" / "rope-cigan" / "checkpoint", port=0)
    try:
        app.wait_ready(180)
        world = app.world
        SHOTS.mkdir(parents=True, exist_ok=True)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=ARGS)
            try:
                page = browser.new_page(viewport={"width": W, "height": H})
                page.goto(app.url())
                page.wait_for_function("() => !document.body.innerText.includes('Connecting')", timeout=20000)
                _wait(lambda: len(app.tabs) == 1, 20, "the tab to connect (needs WebGL)")
                view = next(iter(app.tabs.values()))
                recorder = record(view)
                page.wait_for_function(scene_has("/rope/cloud"), timeout=30000)
                dismiss_notifications(page)  # no toast over the cloud to swallow a click
                cam = view.client.camera
                # two far-apart frames of the cloud, clicked where the browser draws them
                d = np.linalg.norm(world.points[:, None] - world.points[None], axis=-1)
                a, b = np.unravel_index(np.argmax(d), d.shape)
                for i, attr in ((a, "start"), (b, "goal")):
                    _click_until_picked(page, recorder, lambda i=i: project_to_pixel(
                        world.points[i], cam.position, cam.look_at, cam.up_direction, cam.fov, cam.aspect, W, H),
                        attr, timeout=120)
                    assert getattr(view.state, attr) is not None, f"the {attr} click picked no {attr}"
                assert view.plan_drawn.wait(120), view.message.content
                page.wait_for_function(scene_has("/rope/plan/path"), timeout=20000)
                page.wait_for_function(scene_has("/rope/plan/frame00"), timeout=20000)
                page.get_by_text("Generated walkthrough", exact=False).first.wait_for(timeout=10000)
                assert view.strip.visible and view.strip.image.shape[2] == 3
                dismiss_notifications(page)
                time.sleep(2.5)  # let software WebGL finish fading the new nodes in
                page.screenshot(path=str(SHOTS / "rope.png"))
            finally:
                browser.close()
    finally:
        app.stop()


def test_a_missing_browser_skips_locally_but_fails_in_ci(monkeypatch, tmp_path):
    me = sys.modules[__name__]
    monkeypatch.setattr(me, "CHROMIUM", tmp_path / "no-chromium")
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match="no-chromium is absent"):
        me._require_browser()
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="must run in CI"):
        me._require_browser()
