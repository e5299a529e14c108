"""The panel's button icons, read from viser's icon archive in one pass.

viser 1.1.1 (pinned) reads an icon by opening its archive of ~5,000 icons anew for each name (`viser._icons.
svg_from_icon`, cached per name only after that): 66 ms an icon here, 0.5 s of the first tab's panel for the
explorer's eight buttons — a fifth of the launch (`python benchmarks/explorer_launch.py`). `preload` opens the
archive once for all the icons it is given and puts a lookup in front of viser's, which it imported by name into
the two modules that call it; a name not preloaded, or a viser without these modules, goes to viser's own.
"""

from __future__ import annotations

import threading
import zipfile

_svgs: dict[str, str] = {}
_lock = threading.Lock()


def preload(icons) -> None:
    """Read `icons` (viser.Icon names) from viser's archive in one pass and serve viser's icon lookups from them."""
    try:
        from viser import _gui_api, _gui_handles, _icons
    except ImportError:
        return
    wanted = [str(i) for i in icons if str(i) not in _svgs]
    if not wanted:
        return
    with _lock:
        try:
            with zipfile.ZipFile(_icons.ICONS_DIR / "tabler-icons.zip") as z:
                for name in wanted:
                    _svgs[name] = z.read(f"{name}.svg").decode("utf-8")
        except (OSError, KeyError, zipfile.BadZipFile, AttributeError):
            return  # viser's own lookup stays in place
        original = _icons.svg_from_icon

        def svg_from_icon(icon_name) -> str:
            hit = _svgs.get(str(icon_name))
            return hit if hit is not None else original(icon_name)

        for module in (_gui_api, _gui_handles):
            if getattr(module, "svg_from_icon", None) is original:
                module.svg_from_icon = svg_from_icon
