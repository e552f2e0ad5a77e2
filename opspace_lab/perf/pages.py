"""The headless browsers of `python -m opspace_lab.perf live`, run as a process of their own (as a class's browsers
would be): `python pages.py PORT N` opens N Chromium pages (Debian's /usr/bin/chromium through playwright) on the
lab at 127.0.0.1:PORT, prints "ready" once all have loaded, and keeps them open for an hour or until killed.
Run as a script, not imported: it loads nothing of the lab."""

import asyncio
import sys

from playwright.async_api import async_playwright

CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
         "--disable-sync", "--no-first-run", "--enable-unsafe-swiftshader"]


async def main(port: int, n: int) -> None:
    async with async_playwright() as p:
        b = await p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        pages = [await b.new_page(viewport={"width": 1200, "height": 800}) for _ in range(n)]
        for pg in pages:
            await pg.goto(f"http://127.0.0.1:{port}")
        print("ready", flush=True)
        await asyncio.sleep(3600)


def parse(argv: list[str]) -> tuple[int, int]:
    """(port, pages) from the command line; a clear error on anything else."""
    try:
        port, n = (int(a) for a in argv)
    except ValueError:
        raise SystemExit(f"usage: pages.py PORT N (two integers), got {argv!r}") from None
    if not (0 < port < 65536 and n >= 1):
        raise SystemExit(f"pages.py: PORT takes 1..65535 and N an integer >= 1, got {port} and {n}")
    return port, n


if __name__ == "__main__":
    asyncio.run(main(*parse(sys.argv[1:])))
