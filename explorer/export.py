"""Export of the current plan: a JSON document a script can read back, and a rendered view as a PNG download."""

from __future__ import annotations

import json

import numpy as np

from explorer.session import TabState


def _num(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def plan_document(state: TabState) -> dict:
    """The selected start and goal and every method's plan and verdict (JSON-ready; inf/nan become null)."""
    return {
        "domain": state.domain_name,
        "start": None if state.start is None else state.start.tolist(),
        "goal": None if state.goal is None else state.goal.tolist(),
        "epsilon": state.epsilon,
        "protocol": state.protocol,
        "methods": [{
            "method": p.method,
            "label": p.label,
            "verdict": p.headline,
            "feasible": bool(p.verdict.feasible) if p.verdict.measured else None,
            "reason": p.verdict.reason,
            "text": p.text(),
            "waypoints_from": p.source,
            "length": _num(p.verdict.length),
            "shortest": _num(p.shortest),
            "abstract_path": None if p.states is None else [s if np.ndim(s) == 0 else list(s) for s in p.states],
            "waypoints": None if p.waypoints is None else p.waypoints.tolist(),
        } for p in state.plans],
    }


def plan_json(state: TabState) -> bytes:
    return (json.dumps(plan_document(state), indent=1, allow_nan=False) + "\n").encode()


def send_png(client, observer) -> None:
    """Render a tab's view in its browser (`client`, a viser ClientHandle) and download it as a PNG; `observer` (an
    `explorer.observer.TabObserver`) is told. From a sync callback: get_render must not run async."""
    cam = client.camera
    try:
        h, w = (int(v) for v in (cam.image_height, cam.image_width))  # the client's numbers: check them
        if not (1 <= h <= 8192 and 1 <= w <= 8192):
            raise RuntimeError(f"the tab's canvas size {w}×{h} is not one that can be rendered")
        img = client.get_render(height=h, width=w, transport_format="png", timeout=10.0)
    except (TimeoutError, RuntimeError, TypeError, ValueError, OverflowError) as e:
        client.add_notification("PNG export failed", str(e), color="red", auto_close_seconds=5.0)
        return
    observer.png_exported(img)
    client.send_file_download("cigan-view.png", png_bytes(img), save_immediately=True)


def png_bytes(image: np.ndarray) -> bytes:
    """PNG of an (H, W, 3|4) uint8 image."""
    import cv2

    img = np.asarray(image, dtype=np.uint8)
    bgr = cv2.cvtColor(img, cv2.COLOR_RGBA2BGRA if img.shape[2] == 4 else cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".png", bgr)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()
