"""pymavlink as a codec: one ``Codec`` (one generated ``MAVLink`` object) per peer, no sockets.

Sockets belong to asyncio elsewhere; a codec only turns messages into MAVLink 2 frames and
datagrams back into messages, keeping that peer's sequence numbers, signing state and counters.
Nothing here reads a clock: signing timestamps come from the caller (``unix_s``).

Signing (MAVLink 2): the 32-byte secret is sha256 of a passphrase, or 64 hex digits given as
such. With a key set, frames without a valid signature are refused, except message ids listed
in ``allow_unsigned`` (e.g. RADIO_STATUS from a modem that cannot sign); replayed or older
timestamps are refused per (link id, system, component) stream by ``wire.signing`` (one table
per link and key, the signature checked before anything is recorded), not pymavlink's own.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Iterable
from dataclasses import dataclass, field

from wire import formation_dialect as mavlink
from wire.signing import SigningState, signing_timestamp

_HEX_KEY = re.compile(r"[0-9a-fA-F]{64}")


def signing_key(secret: str) -> bytes:
    """32-byte signing key: 64 hex digits taken as the key, anything else sha256-hashed."""
    if _HEX_KEY.fullmatch(secret):
        return bytes.fromhex(secret)
    if not secret:
        raise ValueError("signing passphrase is empty")
    return hashlib.sha256(secret.encode()).digest()


class _NoFile:
    """The generated MAVLink class wants a file; a codec never writes through it."""

    def write(self, _buf: bytes) -> None:  # pragma: no cover - never called
        raise RuntimeError("a Codec does not own a transport: use encode()")


@dataclass
class CodecStats:
    """What one codec saw; a link's ``LinkStats`` extends these counters with its own."""

    frames_in: int = 0
    bytes_in: int = 0
    frames_out: int = 0
    bytes_out: int = 0
    bad_frames: int = 0  # CRC errors, garbage, truncated frames
    unknown_ids: int = 0  # frames with an id outside the dialect: unverifiable, never passed on
    refused_signature: int = 0
    errors: list[str] = field(default_factory=list)  # the last few reasons, newest last


class Codec:
    """Encoder/decoder for one peer, as system ``src_system`` component ``src_component``."""

    def __init__(self, src_system: int, src_component: int) -> None:
        self.mav = mavlink.MAVLink(_NoFile(), srcSystem=src_system, srcComponent=src_component)
        self.mav.robust_parsing = True
        self.stats = CodecStats()
        self.signing: SigningState | None = None
        self._allow_unsigned: frozenset[int] = frozenset()

    # -- signing -----------------------------------------------------------------------------
    def enable_signing(self, key: bytes | SigningState, unix_s: float, link_id: int = 0,
                       sign_outgoing: bool = True, allow_unsigned: Iterable[int] = ()) -> None:
        """Sign outgoing frames and refuse incoming ones without a valid signature.

        ``key`` is a 32-byte key (this codec alone, its clock fixed at ``unix_s``) or the
        link's ``SigningState``, shared by its codecs: one replay table whatever address a
        frame comes from, outgoing stamps from its clock (``wire.signing``)."""
        state = key if isinstance(key, SigningState) else SigningState(key, lambda: unix_s)
        s = self.mav.signing
        s.secret_key = state.key
        s.link_id = link_id
        s.sign_outgoing = sign_outgoing
        s.timestamp = max(s.timestamp, signing_timestamp(unix_s))
        self.signing = state
        self.mav.check_signature = state.verify  # signature first, then the shared table
        self._allow_unsigned = frozenset(allow_unsigned)
        s.allow_unsigned_callback = lambda _mav, msg_id: msg_id in self._allow_unsigned

    @property
    def signing_timestamp(self) -> int:
        """Current signing timestamp (persist it to keep timestamps monotonic across runs)."""
        return self.mav.signing.timestamp

    # -- encode / decode --------------------------------------------------------------------
    def encode(self, msg: mavlink.MAVLink_message) -> bytes:
        """One MAVLink 2 frame, with this peer's next sequence number (and signature)."""
        if self.signing is not None:  # max(last + 1, now): stamps never fall behind
            self.mav.signing.timestamp = self.signing.stamp_from(self.mav.signing.timestamp)
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.stats.frames_out += 1
        self.stats.bytes_out += len(buf)
        return bytes(buf)

    def decode(self, data: bytes, datagram: bool = False) -> list[mavlink.MAVLink_message]:
        """Every valid message of the dialect in ``data``; damage and unknown ids are
        counted, never raised or returned. With ``datagram`` (UDP: a frame never spans two
        datagrams) a partial frame left at the end is counted as truncated and dropped, so
        it cannot swallow the start of the next datagram."""
        self.stats.bytes_in += len(data)
        try:
            msgs = self._parse(data)
        except (mavlink.MAVError, ValueError, TypeError, IndexError, OverflowError) as exc:
            self._bad(f"{type(exc).__name__}: {exc}")
            self.mav.buf, self.mav.buf_index = bytearray(), 0  # drop the damaged remainder
            msgs = []
        if datagram and len(self.mav.buf) > self.mav.buf_index:
            self._bad(f"truncated frame: {len(self.mav.buf) - self.mav.buf_index} bytes left")
            self.mav.buf, self.mav.buf_index = bytearray(), 0
        good = []
        for m in msgs:
            if isinstance(m, mavlink.MAVLink_unknown):
                # no CRC_EXTRA for the id, so the checksum proves nothing: garbage with a
                # plausible header lands here, and must not reach a handler (phantom sysids)
                self.stats.unknown_ids += 1
            elif m.get_type() != "BAD_DATA":
                good.append(m)
            elif getattr(m, "reason", "") == "Invalid signature":
                self.stats.refused_signature += 1  # unsigned, wrong key or replayed
            else:
                self._bad(str(getattr(m, "reason", "bad data")))
        self.stats.frames_in += len(good)
        return good

    def _parse(self, data: bytes) -> list[mavlink.MAVLink_message]:
        """pymavlink's ``parse_buffer``, without its extra parser pass on an empty buffer
        (one datagram usually holds one frame: that pass was a sixth of the station's time)."""
        mav = self.mav
        out = []
        m = mav.parse_char(data)
        while m is not None:
            out.append(m)
            if mav.buf_len() == 0:
                break
            m = mav.parse_char(b"")
        return out

    def _bad(self, reason: str) -> None:
        self.stats.bad_frames += 1
        self.stats.errors = [*self.stats.errors[-9:], reason]
