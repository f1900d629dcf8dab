"""
Authenticated encryption of whole datagrams (`datagram_security: aead`).

With HMAC (auth.py) anyone on the radio reads every header and payload; with this, a
datagram on the wire is a 3-byte prefix, a nonce and ciphertext: nobody without the team
key reads payloads, topics, epochs or sequence numbers, or learns which robot sent it.

Wire layout: magic 0xAC 'E' (the plain protocol's is 0xAC 'H'), version, a 12-byte nonce,
then the plain datagram (framing.py header with FLAG_AUTH set, and payload, no HMAC tag)
encrypted, followed by its 16-byte AEAD tag. The prefix is the associated data. The cipher is
ChaCha20-Poly1305 or AES-256-GCM from `cryptography`, keyed with the team key's
'datagram aead' subkey.

Nonces: 8 random bytes drawn when the sealer is made (each process start) and whenever
the 32-bit counter after them wraps, then the counter. The team shares one key, so
uniqueness must hold across every bridge and every restart: with 64 random bits the chance
that any two of a million starts draw the same prefix is below 3e-8, and within one start
the counter never repeats. A retransmission resends the same bytes (same nonce, same
plaintext), which reveals nothing new.
"""

from __future__ import annotations

import os
import struct
from typing import Callable

from achord_common.team_key import derive
from cryptography.exceptions import InvalidTag
from cryptography.hazmat.primitives.ciphers.aead import AESGCM, ChaCha20Poly1305

AEAD_MAGIC = b'\xacE'
AEAD_VERSION = 1
PREFIX = AEAD_MAGIC + bytes([AEAD_VERSION])
NONCE_BYTES = 12
AEAD_TAG_BYTES = 16
OVERHEAD_BYTES = len(PREFIX) + NONCE_BYTES + AEAD_TAG_BYTES
CIPHERS = {'chacha20-poly1305': ChaCha20Poly1305, 'aes-256-gcm': AESGCM}
_COUNTER = struct.Struct('!I')


class AeadSealer:
    """Encrypt and authenticate datagrams with a team key; the engine's `auth` in aead mode."""

    encrypts = True
    enabled = True
    tag_bytes = 0  # in the decrypted datagram: the AEAD tag is outside it
    overhead_bytes = OVERHEAD_BYTES

    def __init__(self, key: bytes, *, previous: bytes | None = None,
                 cipher: str = 'chacha20-poly1305',
                 random_bytes: Callable[[int], bytes] = os.urandom) -> None:
        try:
            make = CIPHERS[cipher]
        except KeyError:
            raise ValueError(f"cipher '{cipher}' is not one of {', '.join(CIPHERS)}") from None
        self.cipher = cipher
        self._aead = make(derive(key, 'datagram aead'))
        self._previous = make(derive(previous, 'datagram aead')) if previous else None
        self._random = random_bytes
        self._salt = random_bytes(8)
        self._counter = 0
        self.salts_drawn = 1
        #: Datagrams that opened only with the previous key (a peer not yet rotated).
        self.verified_with_previous = 0

    def _nonce(self) -> bytes:
        if self._counter > 0xFFFFFFFF:
            self._salt = self._random(8)
            self._counter = 0
            self.salts_drawn += 1
        nonce = self._salt + _COUNTER.pack(self._counter)
        self._counter += 1
        return nonce

    def seal(self, plain: bytes, implicit: bytes = b'') -> bytes:
        """
        Return the wire form of a plain datagram (header and payload).

        `implicit` (what an HMAC tag covers besides the datagram) is not used: the receiver
        opens a datagram before it knows its sender, so the associated data is the prefix.
        """
        nonce = self._nonce()
        return PREFIX + nonce + self._aead.encrypt(nonce, plain, PREFIX)

    def open(self, datagram: bytes | memoryview) -> tuple[bytes | None, str]:
        """Return (plain datagram, '') or (None, the drop counter's name)."""
        view = memoryview(datagram)
        if len(view) < OVERHEAD_BYTES:
            return None, 'truncated'
        if view[:len(PREFIX)] != PREFIX:
            return None, 'not_encrypted' if view[:2] == b'\xacH' else 'bad_magic'
        nonce = bytes(view[len(PREFIX):len(PREFIX) + NONCE_BYTES])
        body = bytes(view[len(PREFIX) + NONCE_BYTES:])
        try:
            return self._aead.decrypt(nonce, body, PREFIX), ''
        except InvalidTag:
            pass
        if self._previous is not None:
            try:
                plain = self._previous.decrypt(nonce, body, PREFIX)
            except InvalidTag:
                return None, 'bad_tag'
            self.verified_with_previous += 1
            return plain, ''
        return None, 'bad_tag'

    @staticmethod
    def verify(datagram: bytes | memoryview, implicit: bytes = b'') -> bool:
        """Return True: an opened datagram was authenticated by `open`."""
        return True
