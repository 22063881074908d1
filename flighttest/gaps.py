"""Holes in a telemetry channel's vehicle time.

A loaded host, a full socket buffer or a radio fade can lose samples without the link
going quiet long enough to count as lost: the recording then has a hole that nothing
mentions, and metrics computed over it (distance, DRI, battery) silently interpolate
across it. `GapDetector` is fed each channel's vehicle timestamps as they are recorded
and returns a `Gap` whenever consecutive samples lie further apart than the channel's
threshold: `periods` times its usual interval (learned as it goes, since the
autopilot's rates differ — and the embedded simulator thins its streams at high
speed-ups), and never under `min_gap_s`. A channel's first intervals only teach its
rate — their median, so that one burst (two messages feeding one channel while the
autopilot switches between them) or one late sample does not set it — and the few
seconds after the harness asks for new rates (`rates_changed`) are neither judged nor
learned: a 1 Hz stream jitters about 1 s, and a switch-over skips a sample, which is no
loss.
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

MIN_GAP_S = 1.0      # vehicle seconds: shorter holes are jitter at any rate we request
PERIODS = 5.0        # a hole is this many usual intervals without a sample
SMOOTHING = 0.05     # weight of each new interval in the learned usual interval
SETTLE_S = 3.0       # vehicle seconds after a change of stream rates when no hole is judged
WARMUP_INTERVALS = 3  # a channel's first intervals: their median is its usual interval


@dataclass(frozen=True)
class Gap:
    """`channel` had no sample between vehicle times `from_s` and `to_s`."""

    channel: str
    from_s: float
    to_s: float
    threshold_s: float

    @property
    def length_s(self) -> float:
        return self.to_s - self.from_s

    def describe(self) -> str:
        return (f"{self.length_s:.2f} s of vehicle time without {self.channel} "
                f"(t={self.from_s:.2f}..{self.to_s:.2f} s; threshold {self.threshold_s:.2f} s)")


class GapDetector:
    """Watches the vehicle timestamps of `channels` (others are ignored)."""

    def __init__(self, channels: Iterable[str], *, min_gap_s: float = MIN_GAP_S, periods: float = PERIODS):
        self.channels = frozenset(channels)
        self.min_gap_s = min_gap_s
        self.periods = periods
        self._last: dict[str, float] = {}
        self._interval: dict[str, float] = {}
        self._warmup: dict[str, list[float]] = {}
        self._settle_until_s = -float("inf")

    def rates_changed(self) -> None:
        """The streams' rates are being changed (the harness's request at the start): the
        usual intervals are learned afresh, and the switch-over (a sample or two skipped
        or late, which is no loss) is not judged for SETTLE_S of vehicle time."""
        self._interval.clear()
        self._warmup.clear()
        self._settle_until_s = max(self._last.values(), default=0.0) + SETTLE_S

    def threshold_s(self, channel: str) -> float:
        """The longest interval `channel` may have now without it being a gap."""
        usual = self._interval.get(channel)
        return self.min_gap_s if usual is None else max(self.min_gap_s, self.periods * usual)

    def feed(self, channel: str, t_s: float) -> Gap | None:
        """Note a sample of `channel` at vehicle time `t_s`; the gap it ends, if any."""
        if channel not in self.channels:
            return None
        last = self._last.get(channel)
        if last is not None and t_s < last:
            return None   # out of order: the recorder drops it too
        self._last[channel] = t_s
        if last is None or t_s == last:
            return None   # the first sample, or several stamped alike
        interval = t_s - last
        if t_s <= self._settle_until_s:
            return None   # the rates are switching over: neither judged nor learned
        usual = self._interval.get(channel)
        if usual is None:  # the first intervals teach the rate (a 1 Hz stream jitters about 1 s)
            first = self._warmup.setdefault(channel, [])
            first.append(interval)
            if len(first) == WARMUP_INTERVALS:
                self._interval[channel] = sorted(first)[len(first) // 2]
            return None
        threshold = self.threshold_s(channel)
        if interval > threshold:
            return Gap(channel, last, t_s, threshold)
        self._interval[channel] = usual + SMOOTHING * (interval - usual)
        return None
