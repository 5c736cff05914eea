"""Steps of the person at the bench: `Prompt`, `Mount` and `RecordTruth`, answered by the backend.

The backend declares what it answers itself (`rig.capabilities`, drivers.backend.Capabilities):
an operator capability (the simulated plant, the recorded answer on replay) does the action; without
one a person at the terminal is asked (the motion stops first). The truth capability, where there
is one (simulation), records the world's true state on ``/truth``. No handler asks which backend
runs it.
"""

from __future__ import annotations

from bench.running.actions import MountFixture, OperatorAction
from bench.running.plan import Mount, Prompt, RecordTruth
from bench.running.steps.context import StepContext, register_step
from common.errors import ConfigError


def perform(ctx: StepContext, action: OperatorAction) -> bool:
    """Have `action` done: by the backend's operator capability (True: automated) or by the person
    at the bench (False; Enter: done, 'abort': end the run). Recorded on ``/events`` ("prompt")."""
    operator = ctx.rig.capabilities.operator
    message = action.instruction()
    if operator is not None:
        try:
            answer = dict(operator.perform(action) or {})
        except ValueError as exc:  # e.g. a plant that does not know the action
            raise ConfigError(f"operator step {message!r}: {exc}") from None
        answer.pop("automated", None)
        ctx.event("prompt", message=message, automated=True, action=action.kind, kwargs=action.params(),
                  **answer)
        return True
    if not ctx.interactive:
        raise ConfigError(f"operator step {message!r} needs a person at the bench: run "
                          "interactively (a terminal on stdin) or use --sim")
    ctx.rig.stop_all("operator prompt")
    ctx.event("operator", text=message, waiting=True, action=action.kind)  # live viewers see it now
    try:
        reply = ctx.ask(f"\n[operator] {message} — press Enter when done, or type 'abort': ")
    except EOFError:
        reply = "abort"
    if reply.strip().lower().startswith("a"):
        ctx.abort()
    ctx.event("prompt", message=message, automated=False, action=action.kind, kwargs=action.params())
    return False


@register_step(Prompt)
def run_prompt(ctx: StepContext, step: Prompt) -> None:
    perform(ctx, step.operator_action)


@register_step(Mount)
def run_mount(ctx: StepContext, step: Mount) -> None:
    """Mount the fixture (the operator capability or the person), then record the truth, if known."""
    automated = perform(ctx, MountFixture(step.fixture))
    ctx.event("mount", fixture=step.fixture, automated=automated)
    truth = ctx.rig.capabilities.truth
    if truth is not None:
        ctx.write("/truth", {"fixture": step.fixture, "truth": truth()})


@register_step(RecordTruth)
def run_record_truth(ctx: StepContext, step: RecordTruth) -> None:
    """The backend's truth snapshot on ``/truth`` with the step's label and tags; nothing without one."""
    caps = ctx.rig.capabilities
    snapshot = caps.truth_snapshot or caps.truth
    if snapshot is not None:
        ctx.write("/truth", {"label": step.label, "tags": dict(step.tags), "truth": snapshot()})
