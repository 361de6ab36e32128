"""One redaction for every storage URL shown (issue 27): passwords holding '/', '?', '#' or
'@', password-like query keys, and the driver's own messages; bad URLs are one clear line."""

from __future__ import annotations

import json

import pytest

from studies.redact import redact_text, redact_url

SECRET_URLS = [
    ("postgresql://u:se/cret@host/db", "postgresql://u:***@host/db", ["se/cret", "cret"]),
    ("postgresql://u:a?b#cdef@host/db", "postgresql://u:***@host/db", ["a?b#cdef", "cdef"]),
    ("postgresql://u:p@zzq9x@host/db", "postgresql://u:***@host/db", ["p@zzq9x", "zzq9x"]),
    (
        "postgresql+psycopg2://u@h/db?sslpassword=topsecret&sslmode=require",
        "postgresql+psycopg2://u@h/db?sslpassword=***&sslmode=require",
        ["topsecret"],
    ),
    ("postgresql://h/db?PASSWORD=hunter22", "postgresql://h/db?PASSWORD=***", ["hunter22"]),
    ("postgresql://h/db?pass%77ord=hunter22", "postgresql://h/db?pass%77ord=***", ["hunter22"]),
]


@pytest.mark.parametrize("url, shown, secrets", SECRET_URLS)
def test_every_password_form_is_hidden(url, shown, secrets):
    assert redact_url(url) == shown
    for s in secrets:
        assert s not in redact_url(url)


@pytest.mark.parametrize(
    "plain", ["tune.log", "/a/b@c/tune.log", "sqlite:///x.db", "postgresql://h/db"]
)
def test_urls_without_a_secret_are_unchanged(plain):
    assert redact_url(plain) == plain


def test_a_drivers_message_is_passed_through_the_redaction():
    url = "postgresql://u:p@zzq9x@host/db"
    # What psycopg2 prints for SQLAlchemy's reading (password 'p', host 'zzq9x@host').
    msg = f'could not translate host name "zzq9x@host" to address (url {url})'
    out = redact_text(msg, url)
    assert "zzq9x" not in out and "p@ss" not in out
    assert "postgresql://u:***@host/db" in out


def test_the_old_name_is_the_same_redaction():
    from studies.tune.config import redact_storage

    assert redact_storage is redact_url


@pytest.mark.parametrize(
    "url, words",
    [
        ("postgresql://u:x@h:notaport/db", ["--storage", "port 'notaport' is not a number"]),
        ("postgresql://u:p@zzq9x@host/db", ["--storage", "%40", "u:***@host"]),
        ("sqlite:///:memory:", ["--storage", "in-memory"]),
        ("sqlite://", ["--storage", "in-memory"]),
    ],
)
def test_bad_storage_urls_are_one_clear_line_without_the_password(cli, tmp_path, url, words):
    r = cli("tune", "--planner", "tapf", "--storage", url, "--trials", "1", cwd=tmp_path)
    line = r.one_error(*words)
    assert "invalid literal" not in line and "zzq9x" not in line
    assert not list(tmp_path.iterdir())


def test_a_password_with_a_slash_never_reaches_stderr_or_json(cli, tmp_path):
    # Nothing listens on port 1: the driver's connection error comes back through the redaction.
    url = "postgresql+psycopg2://u:se/cret@127.0.0.1:1/db"
    pytest.importorskip("psycopg2")
    r = cli("tune", "--planner", "tapf", "--storage", url, "--trials", "1", "--json", cwd=tmp_path)
    assert "se/cret" not in r.err + r.out and "cret" not in r.err + r.out
    r.one_error("--storage", "u:***@127.0.0.1:1")


def test_the_exported_config_document_carries_the_redacted_url():
    from studies.tune.config import load_tune

    cfg = load_tune(
        None,
        overrides={"planner": "tapf", "storage": "postgresql://u:se/cret@h/db?sslpassword=zz9q"},
    )
    doc = json.dumps(cfg.to_json())
    assert "se/cret" not in doc and "zz9q" not in doc
    assert cfg.to_json()["storage"] == "postgresql://u:***@h/db?sslpassword=***"
