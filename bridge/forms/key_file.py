"""The MAVLink 2 signing key file (``survnet keys new``, ``sitl.signing.key_file``): no pymavlink here,
so the config can check a key file with the pure models only.

Format: one line, a passphrase of 16-200 printable ASCII characters without spaces; the 32-byte
secret key is its SHA-256, as MAVProxy's ``signing setup PASSPHRASE`` / ``signing key PASSPHRASE``
compute it (``SigningModule.passphrase_to_key``). ``new_key_file`` writes 64 random hex digits
(256 bits) with mode 0600 and never overwrites.
"""

from __future__ import annotations

import hashlib
import os
import secrets

_MIN_PASS, _MAX_PASS = 16, 200


class KeyFileError(ValueError):
    """A signing key file that is missing, unreadable or not a key."""


def passphrase_to_key(passphrase: str) -> bytes:
    """The 32-byte secret key of a passphrase: SHA-256 of its ASCII bytes (MAVProxy's ``passphrase_to_key``)."""
    return hashlib.sha256(passphrase.encode("ascii")).digest()


def _passphrase_problem(text: str) -> str | None:
    if not (_MIN_PASS <= len(text) <= _MAX_PASS):
        return f"a passphrase of {_MIN_PASS}-{_MAX_PASS} characters, got {len(text)}"
    if not all(33 <= ord(c) <= 126 for c in text):
        return "printable ASCII without spaces (MAVProxy's `signing key` takes one word)"
    return None


def read_passphrase(path: str) -> str:
    """The passphrase in key file ``path`` (one line; trailing newline allowed).

    Raises:
        KeyFileError: missing, unreadable, or not a valid passphrase.
    """
    try:
        with open(os.path.expanduser(path), "rb") as fh:
            raw = fh.read(_MAX_PASS + 3)
    except OSError as exc:
        raise KeyFileError(f"{path!r}: {exc.strerror}") from None
    try:
        text = raw.decode("ascii").rstrip("\r\n")
    except UnicodeDecodeError:
        raise KeyFileError(f"{path!r}: not a key file (not ASCII)") from None
    problem = _passphrase_problem(text)
    if problem:
        raise KeyFileError(f"{path!r}: not a key file: need {problem} on one line")
    return text


def read_key(path: str) -> bytes:
    """The 32-byte secret key of key file ``path`` (see the module doc). Raises KeyFileError."""
    return passphrase_to_key(read_passphrase(path))


def key_file_problem(path: str) -> str | None:
    """Config check of ``sitl.signing.key_file``: None when ``path`` is empty or a readable key file."""
    if not path:
        return None
    try:
        read_key(path)
    except KeyFileError as exc:
        return str(exc)
    return None


def new_key_file(path: str) -> str:
    """Write a new random key file (64 hex digits, mode 0600); never overwrites.

    Returns:
        The passphrase written.

    Raises:
        FileExistsError: ``path`` exists.
    """
    passphrase = secrets.token_hex(32)
    fd = os.open(os.path.expanduser(path), os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w", encoding="ascii") as fh:
        fh.write(passphrase + "\n")
    return passphrase
