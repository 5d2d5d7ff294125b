"""Stored records with integrity checks: every record granmix keeps on disk has a checksum.

A record (a sweep's DSMC point, a reproduction cache entry) is stored as JSON
text ``{"granmix_record": 1, "sha256": ..., "body": {...}}``, the SHA-256
taken over the canonical JSON of the body; arrays (a sweep's theory) as an
``.npz`` with an extra array ``__sha256__`` over the names, dtypes, shapes
and bytes of the others.  Reading checks the checksum and, where the caller
gives one, the record's shape (``check``): a record that is truncated, empty,
corrupt, edited by hand or of the wrong shape is never used: the reader
returns None after a :class:`~granmix.errors.RecordWarning` that says which
file and why, and the caller computes the record again (and overwrites it
atomically).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import warnings
from pathlib import Path

import numpy as np

from granmix._atomic import atomic_write_bytes, atomic_write_text, not_regular
from granmix.errors import RecordWarning

__all__ = ["seal", "unseal", "write_record", "read_record", "write_arrays", "read_arrays",
           "RecordWarning"]

RECORD_VERSION = 1


def _canonical(body) -> bytes:
    return json.dumps(body, sort_keys=True, separators=(",", ":")).encode()


def seal(body: dict) -> str:
    """The JSON text of ``body`` with its checksum."""
    digest = hashlib.sha256(_canonical(body)).hexdigest()
    return json.dumps({"granmix_record": RECORD_VERSION, "sha256": digest, "body": body},
                      sort_keys=True)


def unseal(text: str, check=None) -> tuple[dict | None, str]:
    """(body, "") for a sound record, (None, reason) otherwise.

    ``check``: a callable that raises (any exception; its text is the reason)
    or returns False where the body has the wrong shape.
    """
    if not text.strip():
        return None, "empty file"
    try:
        data = json.loads(text)
    except (ValueError, RecursionError) as exc:
        # JSONDecodeError has .msg; an integer of too many digits or nesting too deep not
        why = getattr(exc, "msg", None) or type(exc).__name__
        return None, f"not valid JSON (truncated or corrupt: {why})"
    if not isinstance(data, dict) or "body" not in data or "sha256" not in data:
        return None, "no checksum (not a granmix record, or written by an older granmix)"
    if data.get("granmix_record") != RECORD_VERSION:
        return None, f"record version {data.get('granmix_record')!r}, expected {RECORD_VERSION}"
    body = data["body"]
    if hashlib.sha256(_canonical(body)).hexdigest() != data["sha256"]:
        return None, "checksum mismatch (the file was changed after granmix wrote it)"
    reason = _shape_problem(check, body)
    return (None, reason) if reason else (body, "")


def _shape_problem(check, value) -> str:
    """"" where ``check`` (None: no check) accepts ``value``, else why not."""
    if check is None:
        return ""
    try:
        ok = check(value)
    except Exception as exc:  # noqa: BLE001 - any failure of the check: wrong shape
        return f"wrong shape ({type(exc).__name__}: {exc})"
    return "wrong shape" if ok is False else ""


def write_record(path, body: dict, **options) -> None:
    """Store ``body`` with its checksum at ``path``, atomically."""
    atomic_write_text(path, seal(body), **options)


def _warn(path, reason):
    warnings.warn(f"{path}: {reason}; not used, computed again", RecordWarning, stacklevel=3)


def _read(path, decode, check):
    """decode(bytes, check) -> (value, reason) on the file's bytes; None if there is no
    file (silently) or it fails (with a RecordWarning naming the file and the reason)."""
    path = Path(path)
    try:
        # a FIFO would block the read, a device (/dev/zero) be read without end
        what = not_regular(path)
        if what is not None:
            _warn(path, f"{what}, not a regular file")
            return None
        raw = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as exc:
        _warn(path, f"unreadable ({exc.strerror})")
        return None
    value, reason = decode(raw, check)
    if value is None:
        _warn(path, reason)
    return value


def _decode_record(raw: bytes, check):
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        return None, "not UTF-8 text (corrupt)"
    return unseal(text, check)


def read_record(path, check=None) -> dict | None:
    """The body stored at ``path``; None (with a RecordWarning) if it fails its checks,
    None (silently) if there is no file."""
    return _read(path, _decode_record, check)


def _arrays_digest(arrays: dict) -> str:
    digest = hashlib.sha256()
    for name in sorted(arrays):
        arr = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}\0{arr.dtype.str}\0{arr.shape}\0".encode())
        digest.update(arr.tobytes() if arr.dtype != object else repr(arr.tolist()).encode())
    return digest.hexdigest()


def write_arrays(path, arrays: dict, **options) -> None:
    """Store named arrays (no object arrays) with their checksum at ``path`` (.npz)."""
    buf = io.BytesIO()
    np.savez(buf, __sha256__=np.array(_arrays_digest(arrays)), **arrays)
    atomic_write_bytes(path, buf.getvalue(), **options)


def _decode_arrays(raw: bytes, check):
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except Exception as exc:  # noqa: BLE001 - any read failure: truncated or corrupt
        return None, f"unreadable ({type(exc).__name__}: truncated or corrupt)"
    stored = arrays.pop("__sha256__", None)
    if stored is None:
        return None, "no checksum (written by an older granmix)"
    if str(stored[()]) != _arrays_digest(arrays):
        return None, "checksum mismatch (the file was changed after granmix wrote it)"
    reason = _shape_problem(check, arrays)
    return (None, reason) if reason else (arrays, "")


def read_arrays(path, check=None) -> dict | None:
    """The arrays stored at ``path``; None (with a RecordWarning) if they fail their checks,
    None (silently) if there is no file."""
    return _read(path, _decode_arrays, check)
