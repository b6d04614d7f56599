"""glibc's thresholds: raised here and in child processes, left alone where the user set them."""

from __future__ import annotations

import os
import platform
import subprocess
import sys

import pytest

from experiments import allocator

GLIBC = sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc"
CLEAN = {k: v for k, v in os.environ.items() if k not in (*allocator.ENVIRONMENT, "GLIBC_TUNABLES")}


def _unset(monkeypatch) -> None:
    """The thresholds' variables removed, and removed again (or restored) after the test."""
    for name in (*allocator.ENVIRONMENT, "GLIBC_TUNABLES"):
        monkeypatch.setenv(name, "")
        monkeypatch.delenv(name)


FAULTS = """
import resource, sys
import numpy as np
if sys.argv[1] == "tuned":
    from experiments.allocator import keep_freed_memory
    assert keep_freed_memory()
faults = []
for _ in range(4):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    a = np.ones(5_000_000)  # 40 MB: above glibc's largest automatic mmap threshold (32 MB)
    del a
    faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
print(*faults[1:])
"""


def _faults(mode: str, env: dict | None = None) -> list[int]:
    done = subprocess.run(
        [sys.executable, "-c", FAULTS, mode],
        capture_output=True,
        text=True,
        env={**CLEAN, **(env or {})},
        check=True,
    )
    return [int(n) for n in done.stdout.split()]


@pytest.mark.skipif(not GLIBC, reason="glibc's mallopt only")
def test_an_array_freed_is_reused_without_page_faults_only_with_the_thresholds_raised():
    """A 40 MB array made and freed again and again.

    By default glibc maps it afresh each time, and each of its pages faults
    once as it is written: at least one fault per 2 MiB (numpy asks for huge
    pages, where the kernel grants them), 9,766 with 4 KiB pages. With the
    thresholds raised the heap keeps it and no new page is touched.
    """
    huge_pages = 5_000_000 * 8 // (2 << 20)
    default, tuned = _faults("default"), _faults("tuned")
    assert all(n >= huge_pages for n in default), default
    assert max(tuned) <= 2, tuned
    # glibc reads the variables the processes started from here inherit, as it starts
    assert max(_faults("default", allocator.ENVIRONMENT)) <= 2


@pytest.mark.skipif(not GLIBC, reason="glibc's mallopt only")
def test_processes_started_afterwards_inherit_the_thresholds(monkeypatch):
    _unset(monkeypatch)
    assert allocator.keep_freed_memory()
    code = f"import os; print(*(os.environ[k] for k in {tuple(allocator.ENVIRONMENT)!r}))"
    child = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert child.stdout.split() == [str(allocator.MMAP_THRESHOLD), str(allocator.TRIM_THRESHOLD)]
    assert list(allocator.ENVIRONMENT) == ["MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_"]


@pytest.mark.parametrize(
    "setting",
    [
        {"MALLOC_TRIM_THRESHOLD_": "1000"},
        {"MALLOC_MMAP_THRESHOLD_": "1000"},
        {"GLIBC_TUNABLES": "glibc.malloc.trim_threshold=1000"},
        {"GLIBC_TUNABLES": "glibc.cpu.x86_ibt=on:glibc.malloc.mmap_threshold=1000"},
    ],
)
def test_a_threshold_the_user_set_is_kept(monkeypatch, setting):
    _unset(monkeypatch)
    for name, value in setting.items():
        monkeypatch.setenv(name, value)
    assert allocator.keep_freed_memory() is False
    assert {k: os.environ.get(k) for k in setting} == setting
    assert all(os.environ.get(k) == setting.get(k) for k in allocator.ENVIRONMENT)


def test_elsewhere_than_glibc_nothing_is_changed(monkeypatch):
    _unset(monkeypatch)
    monkeypatch.setattr(allocator.platform, "libc_ver", lambda: ("", ""))
    assert allocator.keep_freed_memory() is False
    assert not any(name in os.environ for name in allocator.ENVIRONMENT)


@pytest.mark.skipif(not GLIBC, reason="glibc's mallopt only")
def test_other_tunables_do_not_keep_them_down(monkeypatch):
    _unset(monkeypatch)
    monkeypatch.setenv("GLIBC_TUNABLES", "glibc.cpu.x86_ibt=on")
    assert allocator.keep_freed_memory()
    assert all(os.environ[k] == v for k, v in allocator.ENVIRONMENT.items())


def test_the_command_raises_them_before_parsing_its_arguments(monkeypatch):
    from experiments import cli

    calls = []
    monkeypatch.setattr(cli, "keep_freed_memory", lambda: calls.append("raised"))
    with pytest.raises(SystemExit):
        cli.main(["--version"])
    assert calls == ["raised"]
