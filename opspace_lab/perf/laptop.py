"""One laptop on the lab's network, as a curious student could run it (issue 42), for `python -m opspace_lab.perf
flood`: `python laptop.py PORT ADDRESS SUBPROTOCOL FLOODERS SILENT` opens, from source address ADDRESS (a loopback
alias such as 127.0.0.2 stands for another machine), FLOODERS websockets that send camera messages as fast as the
lab takes them (reading what it sends), then SILENT websockets that finish their handshake and never read. It
prints one line `ready FLOODERS_TAKEN SILENT_TAKEN` (how many the lab took; the others were refused) and keeps them
open until killed. Run as a script, not imported: it loads nothing of the lab (its CPU is the laptop's, not the
lab's)."""

import asyncio
import base64
import os
import resource
import sys

import msgpack
from websockets.asyncio.client import connect
from websockets.typing import Subprotocol

CAMERA = msgpack.packb({"type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0], "position": [1.0, 1.9, 0.4],
                        "fov": 1.0, "near": 0.01, "far": 100.0, "image_height": 600, "image_width": 800,
                        "look_at": [0.3, 0.3, 0.0], "up_direction": [0.0, 0.0, 1.0]})


async def flooder(port: int, address: str, subprotocol: str) -> bool:
    """One websocket sending camera messages back to back; False where the lab refused it."""
    try:
        ws = await connect(f"ws://127.0.0.1:{port}", subprotocols=[Subprotocol(subprotocol)], max_size=None,
                           local_addr=(address, 0), open_timeout=60)
    except Exception:
        return False

    async def drain() -> None:
        async for _ in ws:
            pass

    async def flood() -> None:
        while True:
            await ws.send(CAMERA)

    asyncio.ensure_future(asyncio.gather(drain(), flood(), return_exceptions=True))
    return True


async def silent(port: int, address: str, subprotocol: str) -> bool:
    """One websocket handshake, never read after its status line; False where the lab refused it (403)."""
    try:
        reader, writer = await asyncio.open_connection("127.0.0.1", port, local_addr=(address, 0))
        key = base64.b64encode(os.urandom(16)).decode()
        writer.write((f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                      f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                      f"Sec-WebSocket-Protocol: {subprotocol}\r\n\r\n").encode())
        status = await asyncio.wait_for(reader.readline(), 60)
    except Exception:
        return False
    _kept.append(writer)  # never read again, never closed
    return b" 101 " in status


_kept: list = []


async def main(port: int, address: str, subprotocol: str, flooders: int, silents: int) -> None:
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    resource.setrlimit(resource.RLIMIT_NOFILE, (hard, hard))
    floods = [await flooder(port, address, subprotocol) for _ in range(flooders)]
    quiet = await asyncio.gather(*(silent(port, address, subprotocol) for _ in range(silents)))
    print("ready", sum(floods), sum(quiet), flush=True)
    await asyncio.sleep(3600)


def parse(argv: list[str]) -> tuple:
    try:
        port, address, subprotocol, flooders, silents = argv
        return int(port), address, subprotocol, int(flooders), int(silents)
    except ValueError:
        raise SystemExit(f"usage: laptop.py PORT ADDRESS SUBPROTOCOL FLOODERS SILENT, got {argv!r}") from None


if __name__ == "__main__":
    asyncio.run(main(*parse(sys.argv[1:])))
