"""A programmatic viser client for tests and benchmarks: speaks the real websocket protocol (viser 1.1.1), so
clicks sent through it run the explorer's real callbacks (message decoding, thread pool, per-client scenes).

It cannot render: use the browser test for what a user sees.
"""

from __future__ import annotations

import asyncio
import threading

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
    """Connects in a daemon thread; `send` queues a message; `received` collects decoded server messages.

    `origin`: the Origin header to send (None: none, as a non-browser client); `query`: appended to the URL
    (e.g. "token=..."). A refused handshake raises `websockets.exceptions.InvalidStatus` here."""

    def __init__(self, port: int, *, origin: str | None = None, query: str = "") -> None:
        self.port = port
        self.origin, self.query = origin, query
        self.error: BaseException | None = None
        self.received: list[dict] = []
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
                        self.received.extend(decode_frame(raw))
                except Exception:
                    pass

            task = asyncio.create_task(reader())
            while True:
                msg = await self._queue.get()
                if msg is None:
                    break
                await ws.send(msgspec.msgpack.encode(msg.as_serializable_dict()))
            task.cancel()

    def send(self, msg) -> None:
        self._loop.call_soon_threadsafe(self._queue.put_nowait, msg)

    def close(self) -> None:
        self._loop.call_soon_threadsafe(self._queue.put_nowait, None)
        self._thread.join(5)


def connect_tab(app, timeout: float = 30.0):
    """Connect a FakeClient to a running Explorer and wait until its tab has drawn both maps.

    Returns (client, view). Raises TimeoutError if the tab is not ready in time.
    """
    import time

    client = FakeClient(app.port)
    client.send(camera_message())
    deadline = time.time() + timeout
    while time.time() < deadline:
        views = list(app.tabs.values())
        if views and all(v is not None for v in views[0].views):
            return client, views[0]
        time.sleep(0.02)
    client.close()
    raise TimeoutError(f"no explorer tab was ready within {timeout:g} s")
