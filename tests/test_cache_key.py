"""The results cache's key (shimmylib.cache.code_version): a change of the package's code or of a
numerical library's version gives a new key, so a stale result is never served."""

import importlib.metadata

from shimmylib import cache


def test_the_key_is_stable_and_moves_with_a_numerical_library_version(monkeypatch):
    version = cache.code_version.__wrapped__  # the function itself, not its per-process memo
    key = version()
    assert len(key) == 16 and key == version()
    real = importlib.metadata.version

    def upgraded(name):
        return "99.0" if name == "scipy" else real(name)

    monkeypatch.setattr(importlib.metadata, "version", upgraded)
    assert version() != key


def test_the_key_moves_with_the_package_code(monkeypatch, tmp_path):
    version = cache.code_version.__wrapped__
    key = version()
    real = type(tmp_path).read_bytes

    def edited(path):
        data = real(path)
        return data + b"# edited" if path.name == "kernel.py" else data

    monkeypatch.setattr(type(tmp_path), "read_bytes", edited)
    assert version() != key
