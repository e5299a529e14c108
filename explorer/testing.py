"""A programmatic viser client for tests and benchmarks: speaks the real websocket protocol (viser 1.1.1), so
clicks sent through it run the explorer's real callbacks (message decoding, thread pool, per-client scenes).

It cannot render: use the browser test for what a user sees.
"""

from __future__ import annotations

import asyncio
import threading
import time

import msgspec
import numpy as np
import viser
import zstandard
from viser import _messages


def decode_frame(raw: bytes) -> list[dict]:
    n_inner, n_comp = int.from_bytes(raw[0:8], "little"), int.from_bytes(raw[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(raw[16:16 + n_comp], max_output_size=n_inner)
    return msgspec.msgpack.decode(inner)["messages"]


def camera_message(position=(0.0, 0.0, 3.0), look_at=(0.0, 0.0, 0.0), width: int = 1280, height: int = 720):
    return _messages.ViewerCameraMessage(wxyz=(1.0, 0.0, 0.0, 0.0), position=tuple(position), fov=1.309,
                                         near=0.01, far=1000.0, image_height=height, image_width=width,
                                         look_at=tuple(look_at), up_direction=(0.0, 1.0, 0.0))


def click_message(origin, target):
    """A scene click whose ray goes from `origin` through world point `target`."""
    o, t = np.asarray(origin, dtype=np.float64), np.asarray(target, dtype=np.float64)
    d = (t - o) / np.linalg.norm(t - o)
    return _messages.ScenePointerMessage("click", tuple(map(float, o)), tuple(map(float, d)), ((0.5, 0.5),), None)


class FakeClient:
    """Connects in a daemon thread; `send` queues a message; `received` collects decoded server messages
    (`arrived[i]`: the `time.perf_counter()` at which `received[i]` came); `wait_for` blocks until they satisfy a
    predicate; `close` ends the connection with a closing handshake, `abort` drops it as a killed tab does.

    `origin`: the Origin header to send (None: none, as a non-browser client); `query`: appended to the URL
    (e.g. "token=..."). A refused handshake raises `websockets.exceptions.InvalidStatus` here."""

    def __init__(self, port: int, *, origin: str | None = None, query: str = "") -> None:
        self.port = port
        self.origin, self.query = origin, query
        self.error: BaseException | None = None
        self.closed = False
        """Set when the connection has ended (either side)."""
        self.received: list[dict] = []
        self.arrived: list[float] = []
        self._changed = threading.Condition()
        self._loop = asyncio.new_event_loop()
        self._queue: asyncio.Queue | None = None
        self._open = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        if not self._open.wait(10):
            raise RuntimeError(f"could not connect to ws://127.0.0.1:{port}")
        if self.error is not None:
            raise self.error

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        try:
            self._loop.run_until_complete(self._main())
        except BaseException as e:  # noqa: BLE001 -- handed to the constructor (a refused handshake)
            self.error = e
            self._open.set()

    async def _main(self) -> None:
        from websockets.asyncio.client import connect

        self._queue = asyncio.Queue()
        url = f"ws://127.0.0.1:{self.port}/" + (f"?{self.query}" if self.query else "")
        async with connect(url, subprotocols=[f"viser-v{viser.__version__}"], max_size=None,
                           origin=self.origin) as ws:
            self._open.set()

            async def reader() -> None:
                try:
                    async for raw in ws:
                        messages, now = decode_frame(raw), time.perf_counter()
                        with self._changed:
                            self.received.extend(messages)
                            self.arrived.extend([now] * len(messages))
                            self._changed.notify_all()
                except Exception:
                    pass
                finally:
                    with self._changed:
                        self.closed = True
                        self._changed.notify_all()

            task = asyncio.create_task(reader())
            while True:
                msg = await self._queue.get()
                if msg is None:
                    break
                if msg == "abort":  # no closing handshake: the TCP connection just goes (a killed tab)
                    ws.transport.abort()
                    break
                await ws.send(msgspec.msgpack.encode(msg.as_serializable_dict()))
            task.cancel()

    def send(self, msg) -> None:
        self._loop.call_soon_threadsafe(self._queue.put_nowait, msg)

    def wait_for(self, predicate, timeout: float) -> bool:
        """Block until `predicate()` is true (checked whenever messages arrive) or `timeout` seconds pass."""
        with self._changed:
            return self._changed.wait_for(predicate, timeout)

    def close(self) -> None:
        self._loop.call_soon_threadsafe(self._queue.put_nowait, None)
        self._thread.join(5)

    def abort(self) -> None:
        """Drop the connection without a closing handshake, as a tab killed mid-plan does."""
        self._loop.call_soon_threadsafe(self._queue.put_nowait, "abort")
        self._thread.join(5)


def record(view):
    """The `explorer.observer.TabRecorder` of a tab (installed at the first call): what tests and benchmarks
    wait on (`plans_drawn`, `last_goal_ms`, `last_png`, `live_draws`). Events before the first call are not kept."""
    from explorer.observer import TabRecorder

    if not isinstance(view.observer, TabRecorder):
        view.observer = TabRecorder()
    return view.observer


def open_tab(app, origin: str | None = None, timeout: float = 30.0):
    """Connect a FakeClient to a running explorer and wait until the tab it opened exists (panel and all).

    Returns (client, view), the view's events recorded (`record`). The tab is found by the client id that viser puts on the client's own scene messages
    (`owner`), so several threads may open tabs at once."""
    client = FakeClient(app.port, origin=origin)
    client.send(camera_message())

    def cid() -> int | None:
        owner = next((m["owner"] for m in client.received if m.get("owner")), None)
        return None if owner is None else int(owner)
    deadline = time.time() + timeout
    while cid() is None or cid() not in app.tabs:
        if time.time() > deadline:
            client.close()
            raise TimeoutError(f"no explorer tab opened within {timeout:g} s")
        time.sleep(0.02)
    view = app.tabs[cid()]
    record(view)
    return client, view


def connect_tab(app, timeout: float = 30.0):
    """Connect a FakeClient to a running Explorer and wait until its tab has drawn both maps.

    Returns (client, view), the view's events recorded (`record`). Raises TimeoutError if the tab is not ready
    in time.
    """
    client = FakeClient(app.port)
    client.send(camera_message())
    deadline = time.time() + timeout
    while time.time() < deadline:
        views = list(app.tabs.values())
        if views and views[0].loaded:
            record(views[0])
            return client, views[0]
        time.sleep(0.02)
    client.close()
    raise TimeoutError(f"no explorer tab was ready within {timeout:g} s")
