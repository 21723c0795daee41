"""The results of the layout checks (`proact.workspace.team_check`): one `Finding` per error or
warning, the `TeamCheck` that holds them with the measured clearances, and `LayoutWarning`, the
warning category the findings are emitted as (`emit_warnings`).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from proact.errors import ConfigError

__all__ = ["BODY_WORDS", "Finding", "LayoutWarning", "TeamCheck", "emit_warnings", "format_range"]

BODY_WORDS = {
    "robot": "the robot's footprint",
    "object": "the object",
    "person": "the person's body",
}


class LayoutWarning(UserWarning):
    """A layout the team can use only with a compromise (a shifted start, a tight place).

    ``source`` is the layout's file (or ``builtin:NAME``); ``str(w)`` the one-line message."""

    def __init__(self, message: str, source: str | None = None) -> None:
        super().__init__(message)
        self.source = source


@dataclass(frozen=True)
class Finding:
    """One result of the checks: ``level`` error | warning; ``where`` start | goal | route;
    ``message`` one line naming the layout file, the field (start, goal, route) and the values."""

    level: str
    where: str
    configuration: str | None
    message: str

    def to_dict(self) -> dict[str, Any]:
        return {
            "level": self.level,
            "where": self.where,
            "configuration": self.configuration,
            "message": self.message,
        }


@dataclass
class TeamCheck:
    """The results of `check_team_fit`: per configuration the start and goal clearances (the worst
    over the persons), the start shifts, the route's narrowest place and sweep minima, findings."""

    layout: str
    source: str
    object: str
    margin: float
    persons: list[tuple[float, float]]
    start: dict[str, dict[str, Any]] = field(default_factory=dict)
    goal: dict[str, dict[str, Any]] = field(default_factory=dict)
    route: dict[str, Any] = field(default_factory=dict)
    findings: list[Finding] = field(default_factory=list)

    @property
    def errors(self) -> list[Finding]:
        return [f for f in self.findings if f.level == "error"]

    @property
    def warnings(self) -> list[Finding]:
        return [f for f in self.findings if f.level == "warning"]

    @property
    def ok(self) -> bool:
        return not self.errors

    def to_dict(self) -> dict[str, Any]:
        return {
            "layout": self.layout,
            "source": self.source,
            "object": self.object,
            "margin_m": self.margin,
            "persons": [{"arm_reach": r, "body_radius": b} for r, b in self.persons],
            "start": self.start,
            "goal": self.goal,
            "route": self.route,
            "errors": [f.message for f in self.errors],
            "warnings": [f.message for f in self.warnings],
        }

    def summary_lines(self) -> list[str]:
        """Human-readable lines: per configuration start and goal, the route's narrowest place."""
        out = []
        for cfg in self.start:
            st, gl = self.start[cfg], self.goal.get(cfg, {})
            shifts = st.get("shift_m", [])
            known = [s for s in shifts if s is not None]
            shift = (
                "no start within reach"
                if len(known) < len(shifts)
                else f"start shift {format_range(known)} m"
                if any(s > 0 for s in known)
                else "no start shift"
            )
            out.append(
                f"{cfg}: start clearance {_clear_text(st.get('clearance', {}))}; {shift}; "
                f"goal clearance {_clear_text(gl.get('clearance', {}))}"
            )
        nar = self.route.get("narrowest")
        if nar and nar["width_m"] is not None:
            out.append(
                f"route {self.route['length_m']:.2f} m: narrowest {nar['width_m']:.2f} m at "
                f"s = {nar['s_m']:.2f} m ({nar['xy'][0]:.2f}, {nar['xy'][1]:.2f}); the team needs "
                f"{self.route['team_width_m']:.2f} m + 2 x {self.margin:g} m margin"
            )
        for cfg, sweep in self.route.get("sweep", {}).items():
            worst = min(sweep.values(), key=lambda c: c["clearance_m"])
            out.append(
                f"{cfg}: along the route (each body on it) closest: {BODY_WORDS[worst['body']]} "
                f"{worst['clearance_m']:.2f} m at s = {worst['s_m']:.2f} m"
            )
        return out

    def raise_for_errors(self) -> None:
        """`ConfigError` (a ValueError: the layout cannot work) with every error, one per line,
        where there are any."""
        if self.errors:
            raise ConfigError(
                "layout check failed:\n" + "\n".join(f"  {f.message}" for f in self.errors)
            )


def emit_warnings(check: TeamCheck, stacklevel: int = 2) -> None:
    """Each warning of `check` as a `LayoutWarning`."""
    for f in check.warnings:
        warnings.warn(LayoutWarning(f.message, check.source), stacklevel=stacklevel + 1)


def format_range(values: Sequence[float]) -> str:
    lo, hi = min(values), max(values)
    return f"{lo:.2f}" if abs(hi - lo) < 1e-9 else f"{lo:.2f}-{hi:.2f}"


def _clear_text(clear: dict[str, dict[str, Any]]) -> str:
    return ", ".join(f"{b} {c['clearance_m']:.2f} m" for b, c in clear.items()) or "-"
