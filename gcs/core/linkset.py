"""The station's links and forward outputs, as a mixin of ``gcs.core.station.Station``.

Making them (every link alike: the station's sysid, tlogs in ``record_dir``, the fleet's clock
rate for time-scaled faults, the signing stamps), adding and removing them while running, what
a ground station on a forward output sends (dropped and counted unless the URL says
``control=1``: then ``FORWARDED`` messages addressed to a vehicle go on), and each signed
link's timestamps and replay table kept across restarts in ``state_dir/SIGNING_STATE``, so a
restarted station neither reuses a stamp nor accepts a replayed frame.
"""

from __future__ import annotations

import json

from wire.links import Link, make_link
from wire.messages import STATION_COMPID
from wire.signing import SigningState
from wire.urls import LinkUrl, parse_link

SIGNING_STATE = "signing_timestamps.json"

# what a ground station on a forward output with control=1 may send on to a vehicle
FORWARDED = {"COMMAND_LONG", "COMMAND_INT", "PARAM_SET", "PARAM_REQUEST_READ",
             "PARAM_REQUEST_LIST", "SET_MODE"}


class LinkSet:
    """Uses the station's ``links``, ``forwards``, ``fleet``, ``recorder``, ``sysid``,
    ``record_dir`` and ``state_dir``."""

    def _new_link(self, url: LinkUrl, forward: bool = False) -> Link:
        """A link (or a watch-only forward output) as this station makes them all."""
        return make_link(url, self._on_forward_frame if forward else self._on_frame, self.sysid,
                         STATION_COMPID, record_dir=self.record_dir,
                         time_scale=self.fleet.clock_rate,
                         signing_timestamps=self._signing_stamps)

    def _on_forward_frame(self, msg, link: Link, key, now_s: float) -> None:
        """What a ground station on a forward output sends: dropped and counted (watch-only),
        or with ``control=1`` passed on to the vehicle it addresses (``FORWARDED``)."""
        target = getattr(msg, "target_system", None)
        v = self.vehicles.get(target) if target else None
        if not link.url.control or msg.get_type() not in FORWARDED or v is None or v.lost:
            self.forward_ignored += 1
            return
        route = v.primary(now_s)
        if route is None:
            self.forward_ignored += 1
            return
        route.link.send(msg, route.key)  # re-encoded (and signed) for the vehicle's link
        self.forward_passed += 1
        what = msg.get_type() + (f" {msg.param_id}={msg.param_value:g}"
                                 if msg.get_type() == "PARAM_SET" else
                                 f" {msg.command}" if hasattr(msg, "command") else "")
        self.fleet.event("forward_command", v.sysid, f"{link.name} -> drone {v.sysid}: {what}")

    async def add_link(self, url: str | LinkUrl, forward: bool = False) -> Link:
        """Open one more link (or forward output) while running; ``ValueError``/``OSError``
        say why it cannot, and nothing is added then."""
        u = parse_link(url) if isinstance(url, str) else url
        if str(u) in {link.name for link in self.links + self.forwards} and u.port != 0:
            raise ValueError(f"link {u} is already open")
        link = self._new_link(u, forward)
        await link.open()
        (self.forwards if forward else self.links).append(link)
        if self.recorder is not None:
            self.recorder.record_link(link.describe(), str(link.tlog.path) if link.tlog else None)
        return link

    def remove_link(self, name: str) -> Link:
        """Close a link by name; its vehicles' routes on it go with it."""
        for group in (self.links, self.forwards):
            for link in group:
                if name in (link.name, link.describe()):
                    group.remove(link)
                    link.close()
                    for v in self.vehicles.values():
                        v.routes = {k: r for k, r in v.routes.items() if r.link is not link}
                    return link
        raise KeyError(f"no link {name!r}: open are "
                       f"{[link.describe() for link in self.links + self.forwards]}")

    def _load_signing(self) -> dict[str, dict | int]:
        if self.state_dir is None or not (self.state_dir / SIGNING_STATE).is_file():
            return {}
        try:
            data = json.loads((self.state_dir / SIGNING_STATE).read_text())
            for v in data.values():
                SigningState.from_json(v)  # each entry must read back
            return {str(k): v for k, v in data.items()}
        except (ValueError, TypeError, AttributeError, KeyError) as exc:
            raise ValueError(f"{self.state_dir / SIGNING_STATE}: not a signing-timestamp file"
                             f" ({exc})") from None

    def _save_signing(self) -> None:
        """Each signed link's newest stamp and replay table, into ``state_dir`` (merged with
        what is there: a link not open this time keeps its entry)."""
        signed = {link.name: link.signing_state() for link in self.links + self.forwards
                  if link.signed}  # the newest stamp and the replay table, per link
        if signed and self.state_dir is not None:
            self.state_dir.mkdir(parents=True, exist_ok=True)
            old = self._load_signing()
            old.update(signed)
            tmp = self.state_dir / (SIGNING_STATE + ".tmp")
            tmp.write_text(json.dumps(old, indent=1))
            tmp.replace(self.state_dir / SIGNING_STATE)
