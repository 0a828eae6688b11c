"""Every test here runs torch on one thread, as every harness run does
(``harness.runner.limit_threads``): on a shared 2-core machine torch's
default of one thread per core made a backward pass tens of times slower
whenever another process held a core."""

from __future__ import annotations

from collections.abc import Iterator

import pytest


@pytest.fixture(scope="module", autouse=True)
def one_thread() -> Iterator[None]:
    try:
        import torch
    except ImportError:  # the numpy-only tests still run
        yield
        return
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
