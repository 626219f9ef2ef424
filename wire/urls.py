"""Link URLs and drone ranges, parsed whole before anything starts.

A link is ``SCHEME:ADDRESS[?option=value&...]``:

- ``udpin:HOST:PORT`` listen for datagrams (``udp:`` is the same, as in MAVProxy);
- ``udpout:HOST:PORT`` send to a listener (e.g. a drone's or QGroundControl's port);
- ``tcp:HOST:PORT`` connect to a TCP server (SITL: 5760 + 10 i), reconnecting when it drops;
- ``serial:DEVICE:BAUD`` a radio or an autopilot's USB port.

Options (none of them secret: a signing key is named by the file that holds it):

- ``signing=PATH`` MAVLink 2 signing with the passphrase or 64-hex key in that file;
- ``allow_unsigned=109,166`` message ids accepted unsigned on a signed link (e.g. RADIO_STATUS);
- ``budget_Bps=N`` bytes per second the relay may send on this link (serial: half of baud / 10
  by default, so a 57 600-baud radio keeps room for telemetry and commands);
- ``loss=P``, ``delay_ms=N``, ``jitter_ms=N``, ``duplicate=P``, ``fault_seed=N``: fault injection
  on what the station sends on this link (``wire.faults``);
- ``control=1`` on a ``--forward`` output: a ground station there may command the vehicles
  (commands, parameter sets, mode changes pass on; 0, the default: watch-only).

Every problem is a ``ValueError`` naming the part at fault.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import parse_qsl

from wire.faults import Faults

SCHEMES = ("udpin", "udpout", "udp", "tcp", "serial")
BAUDS = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 921600, 1500000)
OPTIONS = {"signing", "allow_unsigned", "budget_Bps", "loss", "delay_ms", "jitter_ms",
           "duplicate", "fault_seed", "control"}


@dataclass(frozen=True)
class LinkUrl:
    scheme: str  # udpin | udpout | tcp | serial ("udp" is stored as udpin)
    host: str  # or the serial device
    port: int  # or the baud rate
    options: dict[str, str] = field(default_factory=dict, compare=False, hash=False)

    def __str__(self) -> str:
        return f"{self.scheme}:{self.host}:{self.port}"

    @property
    def is_stream(self) -> bool:
        return self.scheme in ("tcp", "serial")

    @property
    def signing_file(self) -> Path | None:
        p = self.options.get("signing")
        return Path(p) if p else None

    @property
    def allow_unsigned(self) -> frozenset[int]:
        return _ids(self, self.options.get("allow_unsigned", ""))

    @property
    def budget_Bps(self) -> float | None:
        if "budget_Bps" in self.options:
            return _number(self, "budget_Bps", float, lo=1.0)
        return self.port / 10 / 2 if self.scheme == "serial" else None

    @property
    def control(self) -> bool:
        raw = self.options.get("control", "0")
        if raw not in ("0", "1"):
            raise ValueError(f"link {self}: option control={raw!r} must be 0 or 1")
        return raw == "1"

    def fault_settings(self) -> dict[str, float | int]:
        """Keyword arguments for ``wire.faults.Faults``."""
        out: dict[str, float | int] = {}
        for key, name, scale in (("loss", "loss", 1.0), ("duplicate", "duplicate", 1.0),
                                 ("delay_ms", "delay_s", 1e-3), ("jitter_ms", "jitter_s", 1e-3)):
            if key in self.options:
                out[name] = _number(self, key, float, lo=0.0) * scale
        if "fault_seed" in self.options:
            out["seed"] = _number(self, "fault_seed", int)
        return out


def _number(url: LinkUrl, key: str, kind, lo: float | None = None):
    raw = url.options[key]
    try:
        value = kind(raw)
    except ValueError:
        raise ValueError(f"link {url}: option {key}={raw!r} is not a number") from None
    if lo is not None and not value >= lo:
        raise ValueError(f"link {url}: option {key}={raw!r} must be >= {lo:g}")
    return value


def _ids(url: LinkUrl, raw: str) -> frozenset[int]:
    out = set()
    for part in filter(None, (p.strip() for p in raw.split(","))):
        if not part.isdigit() or int(part) > 0xFFFFFF:
            raise ValueError(f"link {url}: allow_unsigned entry {part!r} is not a message id")
        out.add(int(part))
    return frozenset(out)


def parse_link(url: str) -> LinkUrl:
    """Parse and check a link URL, options included."""
    text, _, query = url.partition("?")
    scheme, sep, rest = text.partition(":")
    if not sep or scheme not in SCHEMES:
        raise ValueError(f"link {url!r}: expected one of {', '.join(SCHEMES)} as SCHEME:HOST:PORT"
                         " (serial:DEVICE:BAUD)")
    host, sep, port = rest.rpartition(":")
    what = "DEVICE:BAUD" if scheme == "serial" else "HOST:PORT"
    if not sep or not host:
        raise ValueError(f"link {url!r}: expected {scheme}:{what}")
    if scheme == "serial":
        if not port.isdigit() or int(port) not in BAUDS:
            raise ValueError(f"link {url!r}: baud {port!r} is not one of "
                             f"{', '.join(map(str, BAUDS))}")
    elif not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"link {url!r}: port {port!r} is not a number in 0..65535")
    options = dict(parse_qsl(query, keep_blank_values=True, strict_parsing=False)) if query else {}
    unknown = sorted(set(options) - OPTIONS)
    if unknown:
        raise ValueError(f"link {url!r}: unknown option {unknown[0]!r} "
                         f"(known: {', '.join(sorted(OPTIONS))})")
    parsed = LinkUrl("udpin" if scheme == "udp" else scheme, host, int(port), options)
    # evaluate every option now, so a bad one fails before anything starts
    _ = parsed.allow_unsigned, parsed.budget_Bps, parsed.control
    Faults(**parsed.fault_settings())  # probabilities in [0, 1], delays >= 0
    if parsed.signing_file is not None and not parsed.signing_file.is_file():
        raise ValueError(f"link {url!r}: signing key file {parsed.signing_file} does not exist")
    return parsed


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
