"""Steps that only pass time or mark the log: `Wait`, `Mark`, `Checkpoint`."""

from __future__ import annotations

from bench.running.plan import Checkpoint, Mark, Wait
from bench.running.steps.context import StepContext, register_step


@register_step(Wait)
def run_wait(ctx: StepContext, step: Wait) -> None:
    ctx.wait(step.duration_s, label="wait")


@register_step(Mark)
def run_mark(ctx: StepContext, step: Mark) -> None:
    ctx.event(step.event, **dict(step.data))


@register_step(Checkpoint)
def run_checkpoint(ctx: StepContext, step: Checkpoint) -> None:
    ctx.event("checkpoint", label=step.label)
