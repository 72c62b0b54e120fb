"""What the simulated operator did in one episode: takeovers, hand-backs, expert recoveries, and
decisions to keep control.

``SimulatedOperator.trace()`` returns an :class:`OperatorTrace`; ``to_dict()`` makes it JSON-ready so
the recording and rounds code can store it next to an episode. Frames count the operator's ``gate``
calls since ``reset_episode`` (frame ``t`` is the episode's ``t``-th control step, from 0), so every
intervention ``[takeover.frame, handback.frame)`` is exactly one run of INTV frames in the recorded
episode.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

TAKEOVER, HANDBACK, RECOVER, KEEP = "takeover", "handback", "recover", "keep"
OPERATOR, ROBOT = "operator", "robot"


@dataclass
class OperatorEvent:
    """One decision of the operator, taken at the start of control step ``frame``.

    ``reason`` for a takeover: ``no_progress``, ``stalled``, ``overreach``, ``divergence``,
    ``dropped``, ``bad_grasp`` (trouble that lasted the reaction time) or ``time_short`` (too little
    time left for anything but finishing now, taken at once); for a hand-back: ``cleared`` (the
    bottleneck's milestone held for the stable time) or ``preempted`` (a fleet's allocator sent the
    operator to a riskier robot); for a recovery: ``jammed`` (the expert itself
    made no progress and the arm hardly moved), ``no_progress`` (it made none for much longer,
    however it moved) or ``outstretched`` (the arm is nearly straight, where it jams); for a keep:
    ``time_short`` (the bottleneck was cleared, but too little time is left to hand back). ``hold``
    is set on takeovers after which the operator means to keep control to the end, and on keeps, and
    says why: ``final_bottleneck`` (the last bottleneck: it hands back no more), ``repeat_failure``
    (a second failure at the same bottleneck) or ``time_short``.
    """

    frame: int
    kind: str
    reason: str
    stage: int
    stage_name: str
    phase: str
    time_left: int
    bottleneck: int | None = None
    hold: str | None = None


@dataclass
class Intervention:
    """Frames ``[frame, end)`` driven by the operator; ``hold`` is why it kept control to the end (from
    the takeover, or from a keep during the intervention), None where it meant to hand back."""

    frame: int
    end: int
    reason: str
    stage: int
    hold: str | None

    @property
    def length(self) -> int:
        return self.end - self.frame


@dataclass
class OperatorTrace:
    """Per-episode record of the simulated operator; see the module docstring."""

    seed: int | None = None
    horizon: int = 0
    frames: int = 0
    events: list[OperatorEvent] = field(default_factory=list)
    # Who drove the episode's last control step when it was the horizon's (None: ended before it).
    horizon_holder: str | None = None
    # Stage and who drove, at the last gated frame.
    last_stage: int = 0
    last_active: bool = False

    def of_kind(self, kind: str) -> list[OperatorEvent]:
        return [e for e in self.events if e.kind == kind]

    @property
    def takeovers(self) -> list[OperatorEvent]:
        return self.of_kind(TAKEOVER)

    @property
    def handbacks(self) -> list[OperatorEvent]:
        return self.of_kind(HANDBACK)

    @property
    def recoveries(self) -> list[OperatorEvent]:
        return self.of_kind(RECOVER)

    @property
    def keeps(self) -> list[OperatorEvent]:
        return self.of_kind(KEEP)

    def interventions(self, frames: int | None = None) -> list[Intervention]:
        """Each takeover with the hand-back that ended it; an open one ends at ``frames`` (default: all
        frames gated so far)."""
        end_of_episode = self.frames if frames is None else frames
        out, handbacks = [], iter(self.handbacks)
        for takeover in self.takeovers:
            handback = next(handbacks, None)
            end = end_of_episode if handback is None else handback.frame
            kept = next((k.hold for k in self.keeps if takeover.frame <= k.frame < end), None)
            hold = takeover.hold or kept
            out.append(Intervention(takeover.frame, end, takeover.reason, takeover.stage, hold))
        return out

    def to_dict(self) -> dict:
        """JSON-ready: the fields, plus the interventions (``frame`` to ``end``) with their reasons."""
        interventions = [asdict(i) | {"length": i.length} for i in self.interventions()]
        return {**asdict(self), "interventions": interventions}
