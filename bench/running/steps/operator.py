"""Steps of the person at the bench: `Prompt` and `Mount` (automated on the simulated bench)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from bench.running.plan import Mount, Prompt
from bench.running.steps.context import StepContext, register_step
from common.errors import BenchError, ConfigError, SafetyFault, SafetyKind


@register_step(Prompt)
def run_prompt(ctx: StepContext, step: Prompt) -> None:
    """Simulation: run `sim_action` on ``rig.sim.operator``. Hardware: stop the motion, ask the
    operator (Enter: done, 'abort': end the run) and/or the operator channel (`operator_step`);
    with neither a terminal nor a channel the run cannot ask: an error."""
    rig = ctx.rig
    if rig.sim is not None:
        if step.sim_action is not None:
            action, kwargs = step.sim_action
            rig.sim.operator(action, **dict(kwargs))
        ctx.event("prompt", message=step.message, automated=True,
                  action=None if step.sim_action is None else step.sim_action[0],
                  kwargs={} if step.sim_action is None else dict(step.sim_action[1]))
        return
    what: str | None = None
    how: dict[str, Any] = {}
    if step.sim_action is not None:
        what, how = step.sim_action[0], dict(step.sim_action[1])
    operator_step(ctx, step.message, lambda ch: ch.perform(what, how, text=step.message), action=what,
                  kwargs=how)


def operator_step(ctx: StepContext, message: str, ask: Callable[[Any], Any], **data: Any) -> None:
    """A step done by hand on hardware: asked on the terminal when there is one, then done by the
    operator channel when the config has one (``rig.operator``, ``[operator] channel``: the served
    simulated bench, a lab's automation); without a terminal only the channel can do it."""
    rig = ctx.rig
    channel = rig.operator
    if not ctx.interactive and channel is None:
        raise ConfigError(f"operator step {message!r} needs a person at the bench: run interactively "
                          "(a terminal on stdin), give the config an [operator] channel, or use --sim")
    rig.stop_all("operator prompt")
    ctx.event("operator", text=message, waiting=True)  # live viewers see the prompt now
    if ctx.interactive:
        then = f" (then done by the operator channel {channel.address})" if channel is not None else ""
        try:
            answer = ctx.ask(f"\n[operator] {message}{then} — press Enter when done, or type 'abort': ")
        except EOFError:
            answer = "abort"
        if answer.strip().lower().startswith("a"):
            ctx.abort()
    if channel is not None:
        try:
            ask(channel)
        except BenchError as exc:
            raise SafetyFault(SafetyKind.OPERATOR, f"operator step {message!r}: {exc}", device="operator",
                              t_s=ctx.now()) from None
        ctx.event("prompt", message=message, automated=not ctx.interactive, channel=channel.address, **data)
        return
    ctx.event("prompt", message=message, automated=False)


@register_step(Mount)
def run_mount(ctx: StepContext, step: Mount) -> None:
    """Simulation: mount the fixture and record the plant's truth on ``/truth``; hardware: an operator
    step (the operator channel mounts it when the config has one)."""
    sim = ctx.rig.sim
    if sim is not None:
        sim.mount(step.fixture)
        ctx.event("mount", fixture=step.fixture, automated=True)
        ctx.write("/truth", {"fixture": step.fixture, "truth": sim.truth()})
    else:
        operator_step(ctx, f"mount the {step.fixture!r} fixture", lambda ch: ch.mount(step.fixture))
        automated = ctx.rig.operator is not None and not ctx.interactive
        ctx.event("mount", fixture=step.fixture, automated=automated)
