"""The README's screenshots of the explorer, made in headless Chromium (the browser test makes the tunnels ones).

    .venv/bin/python -m explorer.screenshots            # → assets/screenshots/door-key.png, maze.png

Also the browser helpers the browser test shares: the Chromium flags for software WebGL, closing toasts, and a
check that a scene node has reached the page.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from explorer.pointer import Ray
from explorer.testing import record

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]
SHOTS = Path(__file__).resolve().parents[1] / "assets" / "screenshots"
W, H = 1280, 720


def dismiss_notifications(page) -> None:
    """Hide the client's toasts ("Software WebGL rendering detected", downloads) so screenshots show the scene;
    a style rule, so a toast that arrives later stays hidden too."""
    page.add_style_tag(content='[class*="mantine-Notification"] { display: none !important; }')


def scene_has(name: str) -> str:
    """A JS predicate: some node of the page's scene tree is named `name` (client-scoped names end with it)."""
    return f"() => Object.keys(window.__viserSceneTree.getState()).some(k => k.endsWith('{name}'))"


def open_tab(browser, app, timeout: float = 30.0):
    """A page connected to the explorer, and the server's view of that tab once both models are drawn (its events
    recorded: `explorer.testing.record`)."""
    page = browser.new_page(viewport={"width": W, "height": H}, accept_downloads=True)
    page.goto(app.url())
    page.wait_for_function("() => !document.body.innerText.includes('Connecting')", timeout=timeout * 1000)
    deadline = time.time() + timeout
    while not app.tabs or not next(iter(app.tabs.values())).loaded:
        if time.time() > deadline:
            raise TimeoutError("the tab did not connect and draw both models (is WebGL working?)")
        time.sleep(0.05)
    view = next(iter(app.tabs.values()))
    record(view)
    return page, view


def click_obs(view, obs: np.ndarray, map_index: int = 0) -> None:
    """Select `obs` as if clicked on map copy `map_index`: a ray from above onto the top layer, else from below."""
    layout = view.layout
    world = layout.to_world(map_index, obs)[0]
    top = layout.layer_of(obs)[0] == len(layout.layers) - 1
    origin = world + np.array([0.0, 0.0, 3.0 if top else -3.0])
    view.on_ray(Ray(view.client.client_id, origin, (world - origin) / np.linalg.norm(world - origin)))


def far_pair(domain, n: int = 60, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Two free points far apart along the ground-truth shortest path (a long walk through a maze)."""
    p = domain.sample_starts(n, np.random.default_rng(seed))
    d = domain.shortest_length(np.repeat(p, n, 0), np.tile(p, (n, 1))).reshape(n, n)
    d[~np.isfinite(d)] = -1
    i, j = np.unravel_index(np.argmax(d), d.shape)
    return p[i], p[j]


def shoot(browser, domain: str, start, goal, out: Path, camera: str = "default",
          n_clusters: int | None = None) -> None:
    from explorer.app import Explorer

    app = Explorer(domain, port=0, n_clusters=n_clusters)
    try:
        app.wait_ready(600)
        page, view = open_tab(browser, app)
        if camera == "top":
            view.set_camera(view.layout.top_camera())
        click_obs(view, np.asarray(start, dtype=np.float64))
        click_obs(view, np.asarray(goal, dtype=np.float64))
        page.wait_for_function(scene_has("/map1/plan/goal"), timeout=20000)
        dismiss_notifications(page)
        time.sleep(4.0)  # software WebGL: let new nodes fade in (a big graph takes longer; hence k = 32)
        page.screenshot(path=str(out))
        print(f"wrote {out}: {view.state.message} " + "; ".join(f"{p.label}: {p.text()}" for p in view.state.plans))
        page.close()
    finally:
        app.stop()


def main(n_clusters: int | None = 32) -> None:
    """Door-key (no key in the upper room → the lower room with the key) and the serpentine maze (a long walk).

    k = 32 by default: software WebGL renders a 256-state graph too slowly for a clean screenshot (None: the
    explorer's own default, the k chosen on dev)."""
    from playwright.sync_api import sync_playwright

    from explorer.registry import ModelRegistry

    SHOTS.mkdir(parents=True, exist_ok=True)
    maze = ModelRegistry(cache_dir=None).domain("maze:serpentine")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=ARGS)
        try:
            shoot(browser, "door-key", [-0.6, 0.6, 0.0], [0.4, -0.6, 1.0], SHOTS / "door-key.png",
                  n_clusters=n_clusters)
            shoot(browser, "maze:serpentine", *far_pair(maze), SHOTS / "maze.png", camera="top",
                  n_clusters=n_clusters)
        finally:
            browser.close()


if __name__ == "__main__":
    import tyro

    tyro.cli(main)
