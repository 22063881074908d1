"""Pass/fail criteria: what a flight must show for its scenario to pass.

A criterion judges one flight's `FlightOutcome` (scenarios.jobs), whose `facts` were
read from its MCAP by logs; comparison criteria also see the other flights of the
same trial. Each criterion has a `key`, the name it has in a scenario file's
`[criteria]` table, and `from_value` builds it from that table's value.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Sequence

from logs.dri import DRI_CLASSES as DRI_ORDER

NUMERIC_FACTS = ("time_s", "distance_m", "battery_used_pct", "energy_kj", "avg_speed_ms", "coverage_pct")


@dataclass(frozen=True)
class Verdict:
    criterion: str
    passed: bool
    detail: str


class Criterion:
    """Base: subclasses are frozen dataclasses with a `key` and `check`."""

    key: ClassVar[str]

    @property
    def active(self) -> bool:
        """False for a default criterion a scenario turned off (`key = false`)."""
        return True

    @property
    def kind_name(self) -> str:
        return self.key

    def check(self, outcome, trial: Sequence) -> Verdict:  # pragma: no cover - interface
        raise NotImplementedError

    def verdict(self, passed: bool, detail: str) -> Verdict:
        return Verdict(self.describe(), bool(passed), detail)

    def describe(self) -> str:  # pragma: no cover - interface
        raise NotImplementedError


def _number(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{key} must be a number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class Completed(Criterion):
    """The mission was flown to the end and the vehicle landed (or, with
    expected=False, it did NOT complete: a failsafe drill)."""

    expected: bool = True
    key: ClassVar[str] = "completed"

    @classmethod
    def from_value(cls, value: Any) -> Completed:
        if not isinstance(value, bool):
            raise ValueError(f"completed must be true or false, got {value!r}")
        return cls(value)

    def describe(self) -> str:
        return "mission completed" if self.expected else "mission not completed"

    def check(self, outcome, trial) -> Verdict:
        done = outcome.status == "completed"
        return self.verdict(done == self.expected, f"status {outcome.status}: {outcome.reason}".rstrip(": "))


@dataclass(frozen=True)
class CoverageAtLeast(Criterion):
    """Planner coverage of at least `percent`, under the rule the flight was planned to
    (Eq. 4.1 for the seed's; for the robust rule, of the elements the altitude band can
    robustly see, the others named by the plan as not coverable), the rule named."""

    percent: float
    key: ClassVar[str] = "coverage_min"

    @classmethod
    def from_value(cls, value: Any) -> CoverageAtLeast:
        return cls(_number(cls.key, value))

    def describe(self) -> str:
        return f"coverage >= {self.percent:g} %"

    def check(self, outcome, trial) -> Verdict:
        facts = outcome.facts
        rule = facts.get("coverage_rule", "seed")
        got = facts.get("coverage_pct") if rule == "seed" else facts.get("coverage_coverable_pct")
        if got is None:
            return self.verdict(False, "no coverage (planning failed)")
        if rule == "seed":
            return self.verdict(got >= self.percent - 1e-9, f"coverage {got:.2f} % (seed rule, Eq. 4.1)")
        return self.verdict(got >= self.percent - 1e-9,
                            f"coverage {got:.2f} % of the coverable elements under the {rule} rule "
                            f"({facts.get('coverage_rule_pct', got):.2f} % of all; Eq. 4.1 "
                            f"{facts.get('coverage_pct', got):.2f} %)")


@dataclass(frozen=True)
class CoverageAsFlownAtLeast(Criterion):
    """Coverage as flown (logs/flown_coverage.py: the side-face area and open ground the
    recorded camera positions saw, faces from the front at >= 5 deg) of at least
    `percent`; `true` in a scenario file is DEFAULT percent."""

    percent: float = 99.0
    key: ClassVar[str] = "coverage_as_flown_min"
    DEFAULT: ClassVar[float] = 99.0

    @classmethod
    def from_value(cls, value: Any) -> CoverageAsFlownAtLeast:
        if value is True:
            return cls(cls.DEFAULT)
        got = _number(cls.key, value)
        if not 0.0 <= got <= 100.0:
            raise ValueError(f"{cls.key} must be a percentage 0..100, got {value!r}")
        return cls(got)

    def describe(self) -> str:
        return f"coverage as flown >= {self.percent:g} %"

    def check(self, outcome, trial) -> Verdict:
        got = outcome.facts.get("coverage_as_flown_pct")
        if got is None:
            return self.verdict(False, "no coverage as flown (no map, FOV or camera position recorded)")
        return self.verdict(got >= self.percent - 1e-9, f"coverage as flown {got:.2f} %")


@dataclass(frozen=True)
class PredictedReserve(Criterion):
    """The plan's predicted flight (planner.operations.budget.predicted_flight: the vehicle profile's
    energy model at the flight's cruise speed, what `plan` prints and `fly` warns of)
    lands with at least `reserve` of the battery. Judged on every flight of a scenario by
    default (DEFAULT_CRITERIA); `predicted_reserve = false` opts out (a drill that means to
    run the battery down), a fraction in [0, 1) sets the reserve (`true`: DEFAULT)."""

    reserve: float | None = 0.25
    key: ClassVar[str] = "predicted_reserve"
    DEFAULT: ClassVar[float] = 0.25

    @classmethod
    def from_value(cls, value: Any) -> PredictedReserve:
        if value is True:
            return cls(cls.DEFAULT)
        if value is False:
            return cls(None)
        got = _number(cls.key, value)
        if not 0.0 <= got < 1.0:
            raise ValueError(f"{cls.key} must be true, false or a fraction of the battery in [0, 1), got {value!r}")
        return cls(got)

    @property
    def active(self) -> bool:
        return self.reserve is not None

    def describe(self) -> str:
        return f"predicted landing with >= {self.reserve:.0%} battery"

    def check(self, outcome, trial) -> Verdict:
        left = outcome.facts.get("predicted_battery_at_landing")
        if left is None:
            why = outcome.facts.get("predicted_unavailable") or "planning failed"
            return self.verdict(False, f"no prediction ({why})")
        minutes = outcome.facts.get("predicted_time_s", 0.0) / 60.0
        detail = f"predicted {left:.0%} left at landing after {minutes:.1f} min"
        if outcome.facts.get("sorties", 1) > 1:
            detail += f" (the lowest of its {outcome.facts['sorties']} sorties)"
        if left < self.reserve - 1e-9:
            detail += f": below the {self.reserve:.0%} reserve, fly it as sorties or lower the altitudes"
        return self.verdict(left >= self.reserve - 1e-9, detail)


@dataclass(frozen=True)
class BatteryUsedAtMost(Criterion):
    """Battery used over the flight, from the recorded battery, at most `percent`."""

    percent: float
    key: ClassVar[str] = "battery_used_max"

    @classmethod
    def from_value(cls, value: Any) -> BatteryUsedAtMost:
        return cls(_number(cls.key, value))

    def describe(self) -> str:
        return f"battery used <= {self.percent:g} %"

    def check(self, outcome, trial) -> Verdict:
        packs = outcome.facts.get("battery_used_per_sortie_pct")
        if packs:   # flown in sorties, a charged battery each: each pack judged
            if any(p is None for p in packs):
                return self.verdict(False, "no battery record of a sortie")
            got = max(packs)
            return self.verdict(got <= self.percent + 1e-9,
                                f"battery used {got:.1f} % in the most drawn of its {len(packs)} sorties "
                                f"({', '.join(f'{p:.1f}' for p in packs)} %)")
        got = outcome.facts.get("battery_used_pct")
        if got is None:
            return self.verdict(False, "no battery record")
        return self.verdict(got <= self.percent + 1e-9, f"battery used {got:.1f} %")


@dataclass(frozen=True)
class TargetsAtLeast(Criterion):
    """Every ground target reaches at least DRI class `level` (Mesnik, Table 5.2)."""

    level: str = "detectable"
    key: ClassVar[str] = "targets_min_class"

    @classmethod
    def from_value(cls, value: Any) -> TargetsAtLeast:
        if value not in DRI_ORDER[1:]:
            raise ValueError(f"{cls.key} must be one of {', '.join(DRI_ORDER[1:])}, got {value!r}")
        return cls(value)

    def describe(self) -> str:
        return f"every target {self.level}"

    def check(self, outcome, trial) -> Verdict:
        classes: dict = outcome.facts.get("target_classes") or {}
        if not classes:
            return self.verdict(False, "no targets were evaluated")
        need = DRI_ORDER.index(self.level)
        short = sorted(n for n, c in classes.items() if DRI_ORDER.index(c) < need)
        detail = ", ".join(f"{n} {classes[n]}" for n in short) if short else f"all {len(classes)} targets"
        return self.verdict(not short, detail)


@dataclass(frozen=True)
class FailsafeSeen(Criterion):
    """The autopilot entered flight mode `mode` on its own (a failsafe), e.g.
    RETURN_TO_LAUNCH after low battery or LAND after GPS loss."""

    mode: str = "RETURN_TO_LAUNCH"
    key: ClassVar[str] = "failsafe"

    @classmethod
    def from_value(cls, value: Any) -> FailsafeSeen:
        if not isinstance(value, str) or not value:
            raise ValueError(f"{cls.key} must be a flight mode name such as RETURN_TO_LAUNCH, got {value!r}")
        return cls(value.upper())

    def describe(self) -> str:
        return f"failsafe {self.mode}"

    def check(self, outcome, trial) -> Verdict:
        modes = outcome.facts.get("failsafe_modes") or []
        return self.verdict(self.mode in modes, f"modes after the mission started: {', '.join(modes) or 'none'}")


@dataclass(frozen=True)
class LandedNearHome(Criterion):
    """The flight ended on the ground within `metres` (horizontal) of its launch point."""

    metres: float
    key: ClassVar[str] = "landed_home_within_m"

    @classmethod
    def from_value(cls, value: Any) -> LandedNearHome:
        return cls(_number(cls.key, value))

    def describe(self) -> str:
        return f"landed within {self.metres:g} m of home"

    def check(self, outcome, trial) -> Verdict:
        landed = outcome.facts.get("landed")
        dist = outcome.facts.get("home_distance_m")
        if dist is None:
            return self.verdict(False, "no position record")
        return self.verdict(bool(landed) and dist <= self.metres,
                            f"{'landed' if landed else 'not landed'} {dist:.1f} m from home")


@dataclass(frozen=True)
class Landed(Criterion):
    """The recording ends with the vehicle on the ground (landing seen)."""

    expected: bool = True
    key: ClassVar[str] = "landed"

    @classmethod
    def from_value(cls, value: Any) -> Landed:
        if not isinstance(value, bool):
            raise ValueError(f"landed must be true or false, got {value!r}")
        return cls(value)

    def describe(self) -> str:
        return "landed" if self.expected else "still in the air at the end"

    def check(self, outcome, trial) -> Verdict:
        landed = bool(outcome.facts.get("landed"))
        return self.verdict(landed == self.expected, "landing recorded" if landed else "no landing recorded")


@dataclass(frozen=True)
class EventsSeen(Criterion):
    """The recording holds every one of these /flight/event events (e.g. link_lost)."""

    events: tuple[str, ...]
    key: ClassVar[str] = "events"

    @classmethod
    def from_value(cls, value: Any) -> EventsSeen:
        if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
            raise ValueError(f"{cls.key} must be a list of event names, got {value!r}")
        return cls(tuple(value))

    def describe(self) -> str:
        return f"events {', '.join(self.events)}"

    def check(self, outcome, trial) -> Verdict:
        seen = set(outcome.facts.get("events") or [])
        missing = [e for e in self.events if e not in seen]
        return self.verdict(not missing, f"missing {', '.join(missing)}" if missing else "all recorded")


@dataclass(frozen=True)
class StatusTextSeen(Criterion):
    """The autopilot said each of these (case-insensitive substrings of its
    STATUSTEXT messages), e.g. "data link lost"."""

    texts: tuple[str, ...]
    key: ClassVar[str] = "status_text"

    @classmethod
    def from_value(cls, value: Any) -> StatusTextSeen:
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list) or not value or not all(isinstance(v, str) and v for v in value):
            raise ValueError(f"{cls.key} must be a text or a list of texts, got {value!r}")
        return cls(tuple(value))

    def describe(self) -> str:
        return "status text " + ", ".join(repr(t) for t in self.texts)

    def check(self, outcome, trial) -> Verdict:
        said = [m.lower() for m in outcome.facts.get("status_texts") or []]
        missing = [t for t in self.texts if not any(t.lower() in m for m in said)]
        return self.verdict(not missing, f"missing {', '.join(map(repr, missing))}" if missing else "all said")


@dataclass(frozen=True)
class RecordingAfter(Criterion):
    """Position samples were recorded for at least `seconds` of vehicle time after
    the first `event` (the recording kept going)."""

    event: str
    seconds: float = 5.0
    key: ClassVar[str] = "recording_after"

    @classmethod
    def from_value(cls, value: Any) -> RecordingAfter:
        if not isinstance(value, str) or not value:
            raise ValueError(f"{cls.key} must be an event name such as link_lost, got {value!r}")
        return cls(value)

    def describe(self) -> str:
        return f"recording continues after {self.event}"

    def check(self, outcome, trial) -> Verdict:
        after = (outcome.facts.get("recorded_after_s") or {}).get(self.event)
        if after is None:
            return self.verdict(False, f"no {self.event} event recorded")
        return self.verdict(after >= self.seconds, f"{after:.1f} s of positions recorded after {self.event}")


@dataclass(frozen=True)
class Exceeds(Criterion):
    """Each metric of this flight is larger than the same metric of flight `flight`
    of the same trial (e.g. a windy flight takes longer and uses more battery)."""

    flight: str
    metrics: tuple[str, ...] = ("time_s", "battery_used_pct")
    key: ClassVar[str] = "exceeds"

    @classmethod
    def from_value(cls, value: Any) -> Exceeds:
        if not isinstance(value, dict) or not isinstance(value.get("flight"), str):
            raise ValueError(f"{cls.key} must be a table with a 'flight' label, e.g. "
                             "{ flight = \"calm\", metrics = [\"time_s\"] }")
        metrics = value.get("metrics", list(cls.metrics))
        bad = [m for m in metrics if m not in NUMERIC_FACTS]
        if bad or not metrics:
            raise ValueError(f"{cls.key}.metrics: unknown metric(s) {bad} (one of {', '.join(NUMERIC_FACTS)})")
        extra = set(value) - {"flight", "metrics"}
        if extra:
            raise ValueError(f"{cls.key}: unknown key(s) {', '.join(sorted(extra))}")
        return cls(value["flight"], tuple(metrics))

    def describe(self) -> str:
        return f"{', '.join(self.metrics)} > flight {self.flight!r}"

    def check(self, outcome, trial) -> Verdict:
        ref = next((o for o in trial if o.label == self.flight), None)
        if ref is None:
            return self.verdict(False, f"no flight {self.flight!r} in this trial")
        parts, ok = [], True
        for m in self.metrics:
            mine, theirs = outcome.facts.get(m), ref.facts.get(m)
            if mine is None or theirs is None:
                ok = False
                parts.append(f"{m} missing")
                continue
            ok &= mine > theirs
            parts.append(f"{m} {mine:.1f} vs {theirs:.1f}")
        return self.verdict(ok, "; ".join(parts))


CRITERIA: dict[str, type[Criterion]] = {
    c.key: c for c in (Completed, CoverageAtLeast, CoverageAsFlownAtLeast, PredictedReserve, BatteryUsedAtMost, TargetsAtLeast, FailsafeSeen,
                       LandedNearHome, Landed, EventsSeen, StatusTextSeen, RecordingAfter,
                       Exceeds)
}


def criterion_from(key: str, value: Any) -> Criterion:
    """Build the criterion a scenario file's `[criteria]` entry names (ValueError
    saying what is wrong otherwise)."""
    if key not in CRITERIA:
        raise ValueError(f"unknown criterion {key!r} (one of {', '.join(CRITERIA)})")
    return CRITERIA[key].from_value(value)


# Judged on every flight a scenario runs unless its criteria name the key (`key = false`
# turns one off): a plan predicted to land below the reserve fails its run.
DEFAULT_CRITERIA: tuple[Criterion, ...] = (PredictedReserve(),)


def with_defaults(criteria: Sequence[Criterion]) -> tuple[Criterion, ...]:
    """`criteria` plus each of DEFAULT_CRITERIA whose key they do not name, without
    the ones turned off."""
    given = {c.key for c in criteria}
    return tuple(c for c in (*criteria, *(d for d in DEFAULT_CRITERIA if d.key not in given)) if c.active)


def judge(outcome, trial: Sequence, criteria: Sequence[Criterion]) -> list[Verdict]:
    """Every criterion's verdict on one flight; a flight that never flew fails all."""
    return [c.check(outcome, trial) for c in criteria]
