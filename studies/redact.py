"""Passwords out of every storage URL the toolkit shows: messages, JSON, summaries, headers.

One parser, used by everything that prints or writes a storage URL (``auvoa tune``'s summary
line and ``--json`` document, its error messages, the exported study header) and by every
message a database driver returns before it reaches the user.

* The user info is everything between ``scheme://`` and the *last* ``@``: a password holding
  ``/``, ``?``, ``#`` or ``@`` (``postgresql://u:se/cret@host/db``, ``u:p@ss@host``) is hidden
  whole, as a connection library may read it (SQLAlchemy takes ``se/cret``; it takes ``p`` of
  ``p@ss`` and the host ``ss@host``, which its driver then prints).
* Every password-like query parameter (``password``, ``sslpassword``, ``passwd``, ``pwd``,
  ``secret``, ``token``, ...; any case, percent-encoded or not) has its value hidden.
* :func:`redact_text` hides, in any text (a driver's message), the URL itself and every secret
  the URL holds, in the forms a library prints it (raw, percent-decoded, as SQLAlchemy's host).

A journal path, or a URL without a secret, is returned unchanged.
"""

from __future__ import annotations

import re
from urllib.parse import unquote

__all__ = ["MASK", "redact_text", "redact_url", "secrets_of"]

MASK = "***"
_SCHEME = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]*)://")
#: Query keys whose values are secrets (matched anywhere in the lower-cased, decoded key).
_SECRET_KEY = re.compile(r"pass|pwd|secret|token|credential|auth|apikey|api_key")
#: Secrets shorter than this are not searched for inside free text (a one-letter password
#: would blank every such letter of a message; the URL forms are still hidden).
_MIN_FREE_TEXT = 3


def _split(url: str) -> tuple[str, str | None, str | None, str] | None:
    """``(scheme://, user, password, rest)`` of a URL, None for a plain path. ``user`` and
    ``password`` are None without user info / without a password; ``rest`` follows the ``@``."""
    m = _SCHEME.match(url)
    if not m:
        return None
    head, body = m.group(0), url[m.end() :]
    at = body.rfind("@")
    if at < 0:
        return head, None, None, body
    info, rest = body[:at], body[at + 1 :]
    user, sep, password = info.partition(":")
    if "/" in user:  # no user info (an '@' further on, in a path or a query value)
        return head, None, None, body
    return head, user, (password if sep else None), rest


def _query_secret(key: str) -> bool:
    return bool(_SECRET_KEY.search(unquote(key).lower()))


def _redact_query(text: str) -> str:
    """Hide the values of password-like keys of the query string in ``text`` (after ``?``)."""
    q = text.find("?")
    if q < 0:
        return text
    base, query = text[: q + 1], text[q + 1 :]
    frag = ""
    if "#" in query:
        query, frag = query.split("#", 1)
        frag = "#" + frag
    parts = []
    for item in re.split(r"([&;])", query):
        if item in ("&", ";"):
            parts.append(item)
            continue
        key, sep, value = item.partition("=")
        parts.append(f"{key}={MASK}" if sep and value and _query_secret(key) else item)
    return base + "".join(parts) + frag


def redact_url(url: object) -> str:
    """``url`` with its password and every password-like query value replaced by ``***``:
    ``postgresql://u:***@host/db?sslpassword=***``. A journal path is returned unchanged."""
    text = str(url)
    parts = _split(text)
    if parts is None:
        return text
    head, user, password, rest = parts
    if password is not None:
        return f"{head}{user}:{MASK}@{_redact_query(rest)}"
    if user is not None:
        return f"{head}{user}@{_redact_query(rest)}"
    return head + _redact_query(rest)


def secrets_of(url: object) -> list[str]:
    """Every secret ``url`` holds, in each form a library may print it, longest first."""
    text = str(url)
    parts = _split(text)
    if parts is None:
        return []
    _, _, password, rest = parts
    found: set[str] = set()
    if password:
        found.update({password, unquote(password)})
        # SQLAlchemy splits 'u:p@ss@host' at the first '@': password 'p', host 'ss@host'.
        first, _, tail = password.partition("@")
        if tail:
            found.update({first, tail, f"{tail}@"})
    q = rest.find("?")
    if q >= 0:
        for item in re.split(r"[&;]", rest[q + 1 :].split("#", 1)[0]):
            key, sep, value = item.partition("=")
            if sep and value and _query_secret(key):
                found.update({value, unquote(value)})
    return sorted((s for s in found if s), key=len, reverse=True)


def redact_text(text: object, url: object) -> str:
    """``text`` (a message, a driver's error) with ``url`` shown redacted and no secret of
    ``url`` left in it."""
    out = str(text)
    raw = str(url)
    shown = redact_url(raw)
    if raw and raw != shown:
        out = out.replace(raw, shown)
    for secret in secrets_of(raw):
        if secret in shown:
            continue  # e.g. a password equal to the user name: the redacted URL shows it anyway
        if secret.endswith("@"):
            out = out.replace(secret, MASK + "@")
        elif len(secret) >= _MIN_FREE_TEXT:
            out = out.replace(secret, MASK)
    return out
