"""Steps of the person at the bench: `Prompt`, `Mount` and `RecordTruth`, answered by the backend.

The backend declares what it answers itself (`rig.capabilities`, drivers.backend.Capabilities):
an operator capability (the simulated plant, the recorded answer on replay, the ``[operator]``
channel of a hardware config) does the action; without one a person at the terminal is asked (the
motion stops first). The truth capability, where there
is one (simulation), records the world's true state on ``/truth``. No handler asks which backend
runs it.
"""

from __future__ import annotations

from bench.running.actions import MountFixture, OperatorAction
from bench.running.plan import Mount, Prompt, RecordTruth
from bench.running.steps.context import StepContext, register_step
from common.errors import BenchError, ConfigError, SafetyFault, SafetyKind


def perform(ctx: StepContext, action: OperatorAction) -> bool:
    """Have `action` done: by the backend's operator capability (True: automated) or by the person
    at the bench (False; Enter: done, 'abort': end the run). Recorded on ``/events`` ("prompt").

    A capability that is ``hands_on`` (the ``[operator]`` channel of a real or served bench,
    `drivers.operator`) acts on moving hardware: the motion is stopped first and a person at the
    terminal is asked first (then the channel does it; the step is automated only without one); a
    channel that fails stops the run (SafetyFault "operator")."""
    operator = ctx.rig.capabilities.operator
    message = action.instruction()
    hands_on = operator is not None and bool(getattr(operator, "hands_on", False))
    if operator is None and not ctx.interactive:
        raise ConfigError(f"operator step {message!r} needs a person at the bench: run interactively "
                          "(a terminal on stdin), give the config an [operator] channel, or use --sim")
    asked = operator is None or (hands_on and ctx.interactive)
    if operator is None or hands_on:
        ctx.rig.stop_all("operator prompt")
        ctx.event("operator", text=message, waiting=True, action=action.kind)  # live viewers see it now
    if asked:
        then = f" (then done by the operator channel {getattr(operator, 'address', '')})" if hands_on else ""
        try:
            reply = ctx.ask(f"\n[operator] {message}{then} — press Enter when done, or type 'abort': ")
        except EOFError:
            reply = "abort"
        if reply.strip().lower().startswith("a"):
            ctx.abort()
    if operator is None:
        ctx.event("prompt", message=message, automated=False, action=action.kind, kwargs=action.params())
        return False
    try:
        answer = dict(operator.perform(action) or {})
    except ValueError as exc:  # e.g. a plant that does not know the action
        raise ConfigError(f"operator step {message!r}: {exc}") from None
    except BenchError as exc:  # the channel unreachable, refusing, or failing: the step was not done
        raise SafetyFault(SafetyKind.OPERATOR, f"operator step {message!r}: {exc}", device="operator",
                          t_s=ctx.now()) from None
    answer.pop("automated", None)
    ctx.event("prompt", message=message, automated=not asked, action=action.kind, kwargs=action.params(),
              **answer)
    return not asked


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
