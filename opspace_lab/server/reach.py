"""How a class reaches the lab: this machine's network addresses (read from its interfaces, never from its host
name, which often maps to 127.0.0.1), the names the door answers to (door.Door's hosts), the URLs, and the
watchers' URL as a QR code, for the terminal and for the instructor's page (segno)."""

from __future__ import annotations

import io
import ipaddress
import json
import socket
import subprocess

import numpy as np
import segno

LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")


def _usable(address: str) -> bool:
    ip = ipaddress.ip_address(address.split("%")[0])
    return not (ip.is_loopback or ip.is_link_local or ip.is_unspecified or ip.is_multicast)


def _from_psutil() -> list[tuple[int, str]]:
    import psutil

    up = {name for name, st in psutil.net_if_stats().items() if st.isup}
    return [(a.family, a.address) for name, addrs in psutil.net_if_addrs().items() if name in up for a in addrs
            if a.family in (socket.AF_INET, socket.AF_INET6)]


def _from_ip() -> list[tuple[int, str]]:
    out = subprocess.run(["ip", "-j", "addr"], capture_output=True, text=True, timeout=5, check=True).stdout
    family = {"inet": socket.AF_INET, "inet6": socket.AF_INET6}
    return [(family[a["family"]], a["local"]) for link in json.loads(out) if "UP" in link.get("flags", ())
            for a in link.get("addr_info", ()) if a.get("family") in family]


def interface_addresses(ipv6: bool = False) -> list[str]:
    """The non-loopback, non-link-local addresses of this machine's interfaces that are up (IPv4 first; IPv6
    too with ipv6), in the order the interfaces list them; [] where none can be read."""
    found: list[tuple[int, str]] = []
    for read in (_from_psutil, _from_ip):
        try:
            found = read()
            break
        except Exception:  # psutil missing, no `ip` command: try the next way, else none
            continue
    out = []
    for fam in (socket.AF_INET, socket.AF_INET6) if ipv6 else (socket.AF_INET,):
        out += [a for f, a in found if f == fam and _usable(a) and a not in out]
    return out


def served_hosts(host: str, addresses: list[str]) -> set[str]:
    """The host names and addresses a browser may name to reach a server bound to `host` with these interface
    addresses (the door refuses any other Host header: DNS rebinding)."""
    if host in ("0.0.0.0", "::", ""):
        name = socket.gethostname().lower()
        return {*LOOPBACK_NAMES, *addresses, name, f"{name}.local"}
    resolved = _resolved(host)
    try:
        loopback = ipaddress.ip_address(resolved).is_loopback
    except ValueError:
        loopback = False
    if host in LOOPBACK_NAMES or loopback:
        return {*LOOPBACK_NAMES, host.lower()}
    return {host.lower().strip("[]"), resolved}


def _resolved(host: str) -> str:
    try:
        return str(socket.getaddrinfo(host.strip("[]"), None)[0][4][0])
    except (OSError, IndexError):
        return host


def qr_text(url: str) -> str:
    """The QR code of `url` in block characters, two rows of modules per line (a terminal shows it as a square)."""
    buf = io.StringIO()
    segno.make(url, error="m").terminal(out=buf, compact=True, border=2)
    return buf.getvalue()


def qr_image(url: str, scale: int = 6, border: int = 4) -> np.ndarray:
    """The QR code of `url` as an RGB image (dark modules black on white), `scale` pixels a module."""
    matrix = np.array([list(row) for row in segno.make(url, error="m").matrix], dtype=bool)
    matrix = np.pad(matrix, border, constant_values=False)
    pixels = np.where(np.kron(matrix, np.ones((scale, scale), dtype=bool)), 0, 255).astype(np.uint8)
    return np.repeat(pixels[:, :, None], 3, axis=2)
