"""Link URLs (``udpin:HOST:PORT``, ``udp:HOST:PORT``, ...) and drone ranges (``1-4,7``).

Every problem is a ``ValueError`` naming the part at fault, raised before anything starts.
"""

from __future__ import annotations

from dataclasses import dataclass

SCHEMES = {"udpin", "udpout", "udp", "tcp", "serial"}
SUPPORTED = {"udpin", "udpout", "udp"}  # tcp and serial arrive with the full link layer


@dataclass(frozen=True)
class LinkUrl:
    scheme: str
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.scheme}:{self.host}:{self.port}"


def parse_link(url: str) -> LinkUrl:
    scheme, sep, rest = url.partition(":")
    if not sep or scheme not in SCHEMES:
        raise ValueError(f"link {url!r}: expected one of "
                         f"{', '.join(sorted(SCHEMES))} as SCHEME:HOST:PORT")
    if scheme not in SUPPORTED:
        raise ValueError(f"link {url!r}: {scheme} links are not supported yet "
                         f"(use {', '.join(sorted(SUPPORTED))})")
    host, sep, port = rest.rpartition(":")
    if not sep or not host:
        raise ValueError(f"link {url!r}: expected {scheme}:HOST:PORT")
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"link {url!r}: port {port!r} is not a number in 0..65535")
    return LinkUrl(scheme, host, int(port))


def parse_drones(spec: str) -> set[int]:
    """``1-4,7`` -> {1, 2, 3, 4, 7}; sysids 1..250."""
    out: set[int] = set()
    for part in spec.split(","):
        lo, sep, hi = part.strip().partition("-")
        try:
            a, b = int(lo), int(hi) if sep else int(lo)
        except ValueError:
            raise ValueError(f"drones {spec!r}: {part!r} is not N or N-M") from None
        if not 1 <= a <= b <= 250:
            raise ValueError(f"drones {spec!r}: {part!r} is not within 1..250, low to high")
        out.update(range(a, b + 1))
    return out
