"""The station's MAVLink links: UDP in/out, TCP client, serial, each on the asyncio loop.

A link owns its transport and, per peer, one receive and one send ``Codec`` (pymavlink as a
codec only: each peer its own parser, sequence numbers and signing streams). What it decodes
goes to the station's ``sink(msg, link, peer, now_s)`` (``now_s``: a datagram's arrival, from
the kernel's stamp, ``wire.clock.arrival_s``); what the station sends goes out through
the link's fault injection (``wire.faults``) and, when recording, into the link's tlog.

Peers: a ``udpin`` link has one per source address that sent a valid frame (signed, where
signing is on; a restarted drone on a new socket is a new peer); ``udpout``, ``tcp`` and
``serial`` have one, ``REMOTE``. A source that sent only garbage is not kept, so nothing is
ever sent back to it (3 000 spoofed sources each sending one garbage datagram used to get 7 000
HEARTBEATs back in 3 s: a reflector). A listener keeps at most ``MAX_PEERS``; a new source past
that is refused (counted), and peers silent for ``PEER_IDLE_S`` are let go. Stream links (tcp,
serial) reopen on their own after a drop, once a second, and say why they are down. Statistics
and the relay's byte budget are in ``wire.linkstats``.
"""

from __future__ import annotations

import asyncio
import logging
import os
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from wire.clock import arrival_s, stamp_arrivals, unread
from wire.codec import Codec, signing_key
from wire.faults import Faults
from wire.linkstats import Budget, LinkStats
from wire.signing import SigningState
from wire.tlog import TlogWriter, tlog_name
from wire.urls import LinkUrl

log = logging.getLogger(__name__)

REMOTE = "remote"
REOPEN_S = 1.0
RCVBUF_BYTES = 4 << 20
MAX_PEERS = 1024  # sources one udpin link keeps (a fleet of 250 drones, each with a companion)
PEER_IDLE_S = 120.0  # a udpin peer silent this long (station monotonic) is let go
MAX_PENDING_BYTES = 65536  # serial output queued beyond this is dropped, never blocks the loop


@dataclass
class Peer:
    rx: Codec
    tx: Codec
    addr: object
    last_heard_s: float = 0.0
    valid: bool = False  # it sent at least one frame that decoded (and verified)


Sink = Callable[[object, "Link", object, float], None]


class Link:
    """Base: codecs per peer, stats, faults, tlog, signing. Subclasses move the bytes."""

    def __init__(self, url: LinkUrl, sink: Sink, sysid: int, compid: int,
                 record_dir: Path | None = None, time_scale: Callable[[], float] = lambda: 1.0,
                 signing_timestamps: dict[str, dict | int] | None = None) -> None:
        self.url, self.name, self.sink = url, str(url), sink
        self.sysid, self.compid = sysid, compid
        self.faults = Faults(**url.fault_settings())
        self.budget = Budget(url.budget_Bps)
        self.time_scale = time_scale  # drone s per wall s, for fault delays
        self.key = (signing_key(url.signing_file.read_text().strip())
                    if url.signing_file is not None else None)
        self.signing: SigningState | None = None  # one replay table for every peer
        if self.key is not None:
            newest, streams = SigningState.from_json((signing_timestamps or {}).get(self.name, 0))
            self.signing = SigningState(self.key, time.time, streams)
            self.signing.newest = newest
        self.stats = LinkStats()
        self.peers: dict[object, Peer] = {}
        self.record_dir = record_dir
        self.tlog: TlogWriter | None = None  # opened with the link, named by what it bound
        self.up = False
        self.error: str | None = None  # why the link is down, if it is
        self._logged_error: str | None = None  # the last reason logged (once per reason)
        self.last_refused: tuple[object, float] | None = None  # (source, monotonic s)
        self.read_through_s = float("-inf")  # arrival [local s] of the newest frame read

    @property
    def signed(self) -> bool:
        return self.key is not None

    def signing_state(self) -> dict | None:
        """What to persist: the newest timestamp used or verified, and the replay table."""
        if self.signing is None:
            return None
        s = self.signing
        s.newest = max([s.newest] + [p.tx.signing_timestamp for p in self.peers.values()])
        return s.as_json()

    def peer(self, key, addr=None) -> Peer:
        p = self.peers.get(key)
        if p is None:
            p = self.peers[key] = Peer(Codec(self.sysid, self.compid),
                                       Codec(self.sysid, self.compid), addr if addr else key)
            if self.signing is not None:
                for c in (p.rx, p.tx):
                    c.enable_signing(self.signing, time.time(),
                                     allow_unsigned=self.url.allow_unsigned)
                    c.mav.signing.timestamp = max(c.mav.signing.timestamp,
                                                  self.signing.newest + 1)
        return p

    # -- in ----------------------------------------------------------------------------------
    def received(self, data: bytes, key, now_s: float, addr=None) -> None:
        listener = self.url.scheme == "udpin"
        if listener and key not in self.peers and len(self.peers) >= MAX_PEERS:
            self.stats.refused_peers += 1
            return
        p = self.peer(key, addr)
        p.last_heard_s = now_s
        self.read_through_s = max(self.read_through_s, now_s)
        before = p.rx.stats
        b_bad, b_unk, b_ref = before.bad_frames, before.unknown_ids, before.refused_signature
        msgs = p.rx.decode(data, datagram=not self.url.is_stream)
        st = self.stats
        st.bytes_in += len(data)
        if (new_bad := p.rx.stats.bad_frames - b_bad) > 0:
            st.bad_frames += new_bad
            st.errors = [*st.errors, *p.rx.stats.errors[-new_bad:]][-10:]  # newest last
        st.unknown_ids += p.rx.stats.unknown_ids - b_unk
        if (refused := p.rx.stats.refused_signature - b_ref) > 0:
            st.refused_signature += refused
            self.last_refused = (p.addr, now_s)  # for the alert: who, and when (monotonic s)
        if msgs:
            p.valid = True
        elif listener and not p.valid:
            del self.peers[key]  # garbage from a source never heard right: not a peer
        for msg in msgs:
            st.frames_in += 1
            src = (msg.get_srcSystem(), msg.get_srcComponent())
            if src != (self.sysid, self.compid):  # our own (a replayed tlog, an echo) we sent,
                # one sequence per peer's encoder: not a stream we receive (an agent's own
                # autopilot, same sysid and another compid, is one)
                st.tracker(*src).add(msg.get_seq())
            if self.tlog is not None:
                self.tlog.write(bytes(msg.get_msgbuf()), time.time())
            self.sink(msg, self, key, now_s)

    # -- out ---------------------------------------------------------------------------------
    def send(self, msg, key=REMOTE, budgeted: bool = False, now_s: float | None = None) -> bool:
        """Encode for ``key`` and send through the faults. With ``budgeted`` (the relay), a
        message that would exceed the link's byte budget is skipped: returns False."""
        if key not in self.peers and key != REMOTE:
            return False
        p = self.peer(key)
        if budgeted and self.budget.rate is not None:
            size = 12 + type(msg).unpacker.size + (13 if self.signed else 0)  # upper bound
            if not self.budget.take(size,
                                    time.monotonic() if now_s is None else now_s):
                self.stats.over_budget += 1
                return False
        data = p.tx.encode(msg)
        self.send_raw(data, key)
        return True

    def send_raw(self, data: bytes, key=REMOTE) -> None:
        """Send an already-encoded frame (forwarding keeps the original bytes and signature)."""
        if self.faults.active:
            self.faults.send(lambda d: self._out(d, key), data, self.time_scale())
        else:
            self._out(data, key)

    def _out(self, data: bytes, key) -> None:
        p = self.peers.get(key)
        try:
            ok = self._transmit(data, p.addr if p is not None else key)
        except OSError as exc:
            ok, self.error = False, f"{type(exc).__name__}: {exc}"
        if not ok:
            self.stats.send_errors += 1
            return
        self.stats.frames_out += 1
        self.stats.bytes_out += len(data)
        if self.tlog is not None:
            self.tlog.write(data, time.time())

    def _transmit(self, data: bytes, addr) -> bool:  # pragma: no cover - abstract
        raise NotImplementedError

    # -- life --------------------------------------------------------------------------------
    async def open(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def close(self) -> None:
        self.up = False
        if self.tlog is not None:
            self.tlog.close()

    def describe(self) -> str:
        return self.name

    def read_through(self, now_s: float) -> float:
        """Local s up to which all that reached this link was read: ``now_s`` if nothing
        waits (all a stream link can say), else the newest read frame's arrival (UdpLink)."""
        return now_s

    def _start_tlog(self) -> None:
        if self.record_dir is not None and self.tlog is None:
            self.tlog = TlogWriter(Path(self.record_dir) / tlog_name(time.time(),
                                                                     self.describe()))


class _Datagrams(asyncio.DatagramProtocol):
    def __init__(self, link: UdpLink) -> None:
        self.link = link

    def datagram_received(self, data: bytes, addr) -> None:
        key = addr if self.link.url.scheme == "udpin" else REMOTE
        self.link.received(data, key, arrival_s(self.link.sock, time.monotonic()), addr)

    def error_received(self, exc) -> None:  # ICMP unreachable: the far end is not up (yet)
        self.link.error = f"{type(exc).__name__}: {exc}"
        self.link.stats.send_errors += 1


class UdpLink(Link):
    """``udpin`` (listen, one peer per source address) or ``udpout`` (send to one listener)."""

    transport: asyncio.DatagramTransport | None = None
    sock: socket.socket | None = None  # the transport's, for its kernel arrival stamps

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        where = (self.url.host, self.url.port)
        if self.url.scheme == "udpin":
            self.transport, _ = await loop.create_datagram_endpoint(
                lambda: _Datagrams(self), local_addr=where)
            self.sock = self.transport.get_extra_info("socket")
            try:  # a burst of small datagrams from hundreds of drones must not overflow it
                self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
            except OSError:
                pass  # the system's cap (net.core.rmem_max) applies
        else:
            self.transport, _ = await loop.create_datagram_endpoint(
                lambda: _Datagrams(self), remote_addr=where)
            self.sock = self.transport.get_extra_info("socket")
            self.peer(REMOTE, where)
        stamp_arrivals(self.sock)  # now_s is when a datagram arrived, not when it was read
        self.up = True
        self._start_tlog()

    @property
    def bound(self) -> tuple[str, int]:
        assert self.transport is not None
        return self.transport.get_extra_info("sockname")[:2]

    def describe(self) -> str:
        if self.url.scheme == "udpin" and self.transport is not None:
            return f"udpin:{self.bound[0]}:{self.bound[1]}"
        return self.name

    def _transmit(self, data: bytes, addr) -> bool:
        t = self.transport
        if t is None or t.is_closing():
            return False
        if self.url.scheme == "udpin":
            if not isinstance(addr, tuple):  # REMOTE on a listener: no peer heard yet
                return False
            t.sendto(data, addr)
        else:
            t.sendto(data)
        return True

    def read_through(self, now_s: float) -> float:
        # datagrams are FIFO: while some wait (a station's one udpin, its other peers' frames
        # on a loaded machine), all before the newest read frame's arrival have been read
        return self.read_through_s if unread(self.sock) else now_s

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()
        super().close()

    def expire_peers(self, now_s: float) -> list[object]:
        """Let go of listener peers silent for ``PEER_IDLE_S``; returns their keys."""
        if self.url.scheme != "udpin":
            return []
        gone = [k for k, p in self.peers.items() if now_s - p.last_heard_s > PEER_IDLE_S]
        for k in gone:
            del self.peers[k]
        return gone


class StreamLink(Link):
    """``tcp`` (client) or ``serial``: one byte stream, reopened after a drop."""

    _task: asyncio.Task | None = None
    _writer: Callable[[bytes], bool] | None = None

    async def open(self) -> None:
        self.peer(REMOTE, str(self.url))
        self._start_tlog()
        self._task = asyncio.create_task(self._keep_open())
        await asyncio.sleep(0)

    async def _keep_open(self) -> None:
        while True:
            try:
                await self._session()
                self.error = "closed by the far end"
            except (OSError, ValueError) as exc:  # refused, unplugged, no such device
                self.error = f"{type(exc).__name__}: {exc}"
            if self.up or self.error != self._logged_error:
                log.warning("link %s down: %s", self.describe(), self.error)
                self._logged_error = self.error
            self.up, self._writer = False, None
            # a new connection restarts the far end's parser: so must ours
            self.peers.pop(REMOTE, None)
            self.peer(REMOTE, str(self.url))
            await asyncio.sleep(REOPEN_S)

    async def _session(self) -> None:
        if self.url.scheme == "tcp":
            reader, writer = await asyncio.open_connection(self.url.host, self.url.port)
            self._writer = lambda d: (writer.write(d), True)[1]
            self.up, self.error = True, None
            try:
                while data := await reader.read(4096):
                    self.received(data, REMOTE, time.monotonic())
            finally:
                writer.close()
        else:
            await self._serial_session()

    async def _serial_session(self) -> None:
        import serial  # pyserial

        port = serial.Serial(self.url.host, self.url.port, timeout=0, write_timeout=0,
                             exclusive=True)
        fd = port.fileno()
        loop = asyncio.get_running_loop()
        done: asyncio.Future = loop.create_future()
        pending = bytearray()

        def readable() -> None:
            try:
                data = os.read(fd, 4096)
            except OSError as exc:
                data = b""
                if not done.done():
                    done.set_exception(exc)
            if data:
                self.received(data, REMOTE, time.monotonic())
            elif not done.done():
                done.set_result(None)

        def flush() -> None:
            try:
                n = os.write(fd, pending)
            except BlockingIOError:
                return
            del pending[:n]
            if not pending:
                loop.remove_writer(fd)

        def write(data: bytes) -> bool:
            if len(pending) + len(data) > MAX_PENDING_BYTES:
                return False
            idle = not pending
            pending.extend(data)
            if idle:
                flush()
                if pending:
                    loop.add_writer(fd, flush)
            return True

        loop.add_reader(fd, readable)
        self._writer, self.up, self.error = write, True, None
        try:
            await done
        finally:
            loop.remove_reader(fd)
            loop.remove_writer(fd)
            port.close()

    def _transmit(self, data: bytes, addr) -> bool:
        return self._writer(data) if self._writer is not None else False

    def close(self) -> None:
        if self._task is not None:
            self._task.cancel()
        super().close()


def make_link(url: LinkUrl, sink: Sink, sysid: int, compid: int, **kw) -> Link:
    """The link class for a URL's scheme."""
    cls = UdpLink if url.scheme in ("udpin", "udpout") else StreamLink
    return cls(url, sink, sysid, compid, **kw)
