"""The recorder on any call: a message written or an hdtfusion error, never a foreign exception, and
the file whole afterwards with exactly the messages that were written (``benchmarks/fuzz.py
--sweeps`` runs it long)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

import hdtfusion as hf

pytest.importorskip("zstandard", reason="the [mcap] extra is not installed")
from hdtfusion.adapters import mcap_io
from mcap.reader import make_reader

from .helpers import sweep_settings

#: Stamps a caller may pass: plausible seconds, and what is not a time at all.
STAMPS = st.sampled_from([1.7e9, 1.7e9 + 0.5, 0.0, -1.0, np.nan, np.inf, 1e30, -1e30, 2.0**31, "now", None])


def _call(data, rec):
    """One write of any kind, with any arguments."""
    kind = data.draw(st.sampled_from(["skeleton", "signal", "indicators", "transforms", "raw"]))
    topic = data.draw(st.sampled_from(["/a", "/b", "", 3]))
    stamp = data.draw(STAMPS)
    if kind == "skeleton":
        n = data.draw(st.integers(0, 5))
        skel = hf.Skeleton(np.arange(1, n + 1), np.full((n, 3), 0.5), 1.7e9, "cam", check=False)
        return kind, lambda: rec.write_skeleton(topic, skel, log_time=stamp)
    if kind == "signal":
        n = data.draw(st.integers(0, 4))
        stamps = data.draw(st.sampled_from([1.7e9 + np.arange(n), np.full(n, np.nan), ["x"] * n, 1.7e9, []]))
        values = data.draw(st.sampled_from([np.ones(n), np.ones((n, 2)), ["v"] * n, np.ones(n + 1)]))
        rate = data.draw(st.sampled_from([130.0, 0.0, np.nan, -5.0, "fast"]))
        return kind, lambda: rec.write_signal(
            topic, sensor="s", unit="uV", sample_rate=rate, stamps=stamps, values=values, log_time=stamp
        )
    if kind == "indicators":
        names, values = data.draw(st.sampled_from([(["a", "b"], [1.0, np.nan]), (["a"], [1.0, 2.0]), ([], [])]))
        return kind, lambda: rec.write_indicators(topic, stamp, names, values)
    if kind == "transforms":
        T = hf.Transform.identity()
        items = data.draw(st.sampled_from([[("world", "cam", T)], [], [("world", "cam", "T")], [("", "", T)]]))
        return kind, lambda: rec.write_transforms(items, stamp)
    payload = data.draw(st.sampled_from([b"\x00\x01\x00\x00", b"", "text", None]))
    return kind, lambda: rec.write(topic, "std_msgs/msg/Empty", payload, stamp, schema=b"")


@settings(**sweep_settings(60))
@given(data=st.data())
def test_any_write_is_a_message_or_our_error_and_the_file_stays_whole(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("rec") / "r.mcap"
    written = 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with mcap_io.Recorder(path, chunk_size=256) as rec:
            for _ in range(data.draw(st.integers(1, 12))):
                kind, call = _call(data, rec)
                try:
                    call()
                except hf.HdtfusionError as exc:
                    event(f"{kind}: {type(exc).__name__}")
                else:
                    event(f"{kind}: written")
                    written += 1
    with open(path, "rb") as f:
        messages = list(make_reader(f, validate_crcs=True).iter_messages())
    assert len(messages) == written
