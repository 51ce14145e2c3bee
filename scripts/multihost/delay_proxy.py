#!/usr/bin/env python3
"""A userspace TCP proxy that delays every byte by a fixed time in each direction (the kernel's
``netem`` is not available here): ``delay_proxy.py LISTEN_HOST:PORT TARGET_HOST:PORT DELAY_MS``.

Each chunk read is written to the other side ``DELAY_MS`` after it was read, in order, so a link
through the proxy has that much one-way latency on top of its own.  TLS passes through untouched.
Prints ``listening`` once it accepts connections; exits on SIGTERM/SIGINT.
"""

from __future__ import annotations

import asyncio
import signal
import sys
import time


async def _pump(reader, writer, delay_s: float) -> None:
    queue: asyncio.Queue = asyncio.Queue()

    async def send() -> None:
        while True:
            due, data = await queue.get()
            if data is None:
                break
            wait = due - time.monotonic()
            if wait > 0:
                await asyncio.sleep(wait)
            writer.write(data)
            await writer.drain()

    sender = asyncio.create_task(send())
    try:
        while data := await reader.read(65536):
            queue.put_nowait((time.monotonic() + delay_s, data))
    except ConnectionError:
        pass
    finally:
        queue.put_nowait((0.0, None))
        await sender
        writer.close()


async def _serve(listen: tuple[str, int], target: tuple[str, int], delay_s: float) -> None:
    async def handle(cr, cw) -> None:
        try:
            tr, tw = await asyncio.open_connection(*target)
        except OSError:
            cw.close()
            return
        await asyncio.gather(_pump(cr, tw, delay_s), _pump(tr, cw, delay_s))

    server = await asyncio.start_server(handle, *listen)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    print("listening", flush=True)
    async with server:
        await stop.wait()


def _addr(s: str) -> tuple[str, int]:
    host, _, port = s.rpartition(":")
    return host, int(port)


def main(argv: list[str]) -> int:
    if len(argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    asyncio.run(_serve(_addr(argv[0]), _addr(argv[1]), float(argv[2]) / 1000.0))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
