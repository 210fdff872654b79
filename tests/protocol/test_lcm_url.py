"""One LCM URL precedence for every program: --lcm-url > $LCM_DEFAULT_URL > the ttl=0 default."""
from __future__ import annotations

from allegro_protocol.lcm_url import DEFAULT_URL, ENV, effective_url


def test_precedence():
    assert effective_url("memq://", {ENV: "udpm://239.255.76.67:7668?ttl=0"}) == "memq://"
    assert effective_url(None, {ENV: "udpm://239.255.76.67:7668?ttl=0"}) == "udpm://239.255.76.67:7668?ttl=0"
    assert effective_url("", {ENV: "memq://"}) == "memq://"      # an empty flag is no flag
    assert effective_url(None, {ENV: ""}) == DEFAULT_URL          # an empty variable is no variable
    assert effective_url(None, {}) == DEFAULT_URL
    assert "ttl=0" in DEFAULT_URL


def test_reads_the_process_environment(monkeypatch):
    monkeypatch.setenv(ENV, "memq://")
    assert effective_url() == "memq://"
    monkeypatch.delenv(ENV)
    assert effective_url() == DEFAULT_URL
