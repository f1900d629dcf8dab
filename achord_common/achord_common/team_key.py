"""
The team's pre-shared key: reading it, making a new one, and the rule that a node needs one.

One key file serves a whole team (every robot and the base). The MM bridge authenticates
(or encrypts) datagrams with it, the Data Reporter authenticates Envelopes and Acks end to
end; each use derives its own subkey (`derive`), so no two purposes ever share a key.

A node without a key refuses to start unless its deployment says `allow_unauthenticated:
true` (`require_key`): running open is a decision somebody writes down, never a default.
"""

from __future__ import annotations

from dataclasses import dataclass
import hashlib
import hmac
import os
from pathlib import Path
import secrets

from achord_common.param_spec import ParameterError, ParamSpec

MIN_KEY_BYTES = 16
NEW_KEY_BYTES = 32

KEY_SPECS = (
    ParamSpec('key_file', '',
              'Team key file (64 hex digits; make one with `ros2 run achord_mm_bridge keygen '
              "FILE`). Required unless allow_unauthenticated is true ('~' is expanded)"),
    ParamSpec('previous_key_file', '',
              'A second team key accepted when verifying, never used to send: the key being '
              "retired during a key rotation ('' = none)"),
    ParamSpec('allow_unauthenticated', False,
              'Run without key_file (anyone on the network or the local DDS domain can inject '
              'or alter data); warns at start-up and in /diagnostics'),
)


class KeyFileError(ValueError):
    """The key file is missing, unreadable, too short, or (for keygen) already exists."""


def load_key(path: str | Path) -> bytes:
    """Read a pre-shared key: hex text (32+ hex digits) or raw bytes, at least 16 bytes."""
    path = Path(os.path.expanduser(str(path)))
    try:
        raw = path.read_bytes()
    except OSError as error:
        raise KeyFileError(f"key file '{path}' cannot be read: {error.strerror} (make one "
                           'with `ros2 run achord_mm_bridge keygen FILE`)') from None
    text = raw.strip()
    key = text
    try:
        if len(text) >= 2 * MIN_KEY_BYTES and len(text) % 2 == 0:
            key = bytes.fromhex(text.decode('ascii'))
    except (UnicodeDecodeError, ValueError):
        key = text
    if len(key) < MIN_KEY_BYTES:
        raise KeyFileError(
            f"key file '{path}' holds {len(key)} bytes, expected at least {MIN_KEY_BYTES} "
            '(make one with `ros2 run achord_mm_bridge keygen FILE`)')
    return key


def write_new_key(path: str | Path) -> Path:
    """
    Write a fresh random key (64 hex digits) to a new file readable by its owner only.

    Refuses to overwrite: a key file is replaced on purpose (rotation), never by accident.
    """
    path = Path(os.path.expanduser(str(path)))
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise KeyFileError(f"key file '{path}' exists; refusing to overwrite it (remove it "
                           'first, or write the new key elsewhere to rotate)') from None
    except OSError as error:
        raise KeyFileError(f"key file '{path}' cannot be created: {error.strerror}") from None
    with os.fdopen(fd, 'w') as out:
        out.write(secrets.token_hex(NEW_KEY_BYTES) + '\n')
    os.chmod(path, 0o600)  # in case the umask took bits away from 0600 (it never adds)
    return path


def derive(key: bytes, purpose: str) -> bytes:
    """Return the 32-byte subkey of `key` for one purpose (HMAC-SHA256 as a KDF)."""
    return hmac.new(key, b'achord subkey v1\x00' + purpose.encode(), hashlib.sha256).digest()


@dataclass(frozen=True)
class TeamKeys:
    """The key a node signs with and every key it accepts; both None when running open."""

    current: bytes | None
    previous: bytes | None = None

    @property
    def enabled(self) -> bool:
        """Return whether this node authenticates."""
        return self.current is not None

    def accepted(self) -> tuple[bytes, ...]:
        """Return the keys verification tries, the current one first."""
        return tuple(k for k in (self.current, self.previous) if k is not None)


def require_key(values: dict, *, what: str) -> TeamKeys:
    """
    Load the keys a node's `KEY_SPECS` values name; raise ParameterError if it may not run.

    `what` says what goes unprotected without a key, for the error message.
    """
    key_file = values.get('key_file', '')
    previous_file = values.get('previous_key_file', '')
    allow = values.get('allow_unauthenticated', False)
    if not key_file:
        if previous_file:
            raise ParameterError(f"parameter 'previous_key_file' = {previous_file!r} needs "
                                 "'key_file' too (the key this node sends with)")
        if not allow:
            raise ParameterError(
                f"parameter 'key_file' is not set: {what} would be unauthenticated. Make a "
                'team key with `ros2 run achord_mm_bridge keygen FILE` and set key_file, or '
                "set allow_unauthenticated: true to run open on purpose")
        return TeamKeys(None)
    try:
        current = load_key(key_file)
    except KeyFileError as error:
        raise ParameterError(f"parameter 'key_file': {error}") from None
    previous = None
    if previous_file:
        try:
            previous = load_key(previous_file)
        except KeyFileError as error:
            raise ParameterError(f"parameter 'previous_key_file': {error}") from None
    return TeamKeys(current, previous if previous != current else None)
