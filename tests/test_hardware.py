"""Tests against real devices. They run only with ``pytest --hardware`` and the device addresses in
the environment; the suite never needs them."""

import asyncio
import os

import numpy as np
import pytest

pytestmark = pytest.mark.hardware


def _address(var: str) -> str:
    value = os.environ.get(var)
    if not value:
        pytest.fail(f"set {var} to the device's address to run this hardware test")
    return value


def test_polar_h10_streams_ecg_and_heart_rate():
    from hdtfusion.adapters.polar_h10 import PolarH10

    async def main():
        got = {"ecg": 0, "hr": 0}
        async with PolarH10(_address("HDTFUSION_POLAR_ADDRESS"), ecg=True, hr=True) as strap:
            async for c in strap.chunks():
                if c.kind in got:
                    got[c.kind] += 1
                    if c.kind == "ecg":
                        assert c.values.shape == (73,) and np.abs(c.values).max() < 20_000
                if got["ecg"] >= 10 and got["hr"] >= 2:
                    return got
        return got

    got = asyncio.run(asyncio.wait_for(main(), 90))
    assert got["ecg"] >= 10 and got["hr"] >= 2


def test_biosignalsplux_streams_eda():
    from hdtfusion.adapters.plux import PluxHub

    with PluxHub(_address("HDTFUSION_PLUX_ADDRESS"), channels={1: "eda"}, sampling_rate=1000) as hub:
        n = 0
        for chunk in hub.chunks(max_samples=500, timeout=20):
            assert chunk.units == {1: "uS"} and np.all((chunk.values[1] >= 0) & (chunk.values[1] <= 25))
            n += len(chunk)
            if n >= 2000:
                break
    assert n >= 2000
