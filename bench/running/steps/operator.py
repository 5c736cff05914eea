"""Steps of the person at the bench: `Prompt` and `Mount` (automated on the simulated bench)."""

from __future__ import annotations

from bench.running.plan import Mount, Prompt
from bench.running.steps.context import StepContext, register_step
from common.errors import ConfigError


@register_step(Prompt)
def run_prompt(ctx: StepContext, step: Prompt) -> None:
    """Simulation: run `sim_action` on ``rig.sim.operator``. Hardware: stop the motion, ask the
    operator (Enter: done, 'abort': end the run); without a terminal the run cannot ask: an error."""
    rig = ctx.rig
    if rig.sim is not None:
        if step.sim_action is not None:
            action, kwargs = step.sim_action
            rig.sim.operator(action, **dict(kwargs))
        ctx.event("prompt", message=step.message, automated=True,
                  action=None if step.sim_action is None else step.sim_action[0],
                  kwargs={} if step.sim_action is None else dict(step.sim_action[1]))
        return
    if not ctx.interactive:
        raise ConfigError(f"operator step {step.message!r} needs a person at the bench: run "
                          "interactively (a terminal on stdin) or use --sim")
    rig.stop_all("operator prompt")
    ctx.event("operator", text=step.message, waiting=True)  # live viewers see the prompt now
    try:
        answer = ctx.ask(f"\n[operator] {step.message} — press Enter when done, or type 'abort': ")
    except EOFError:
        answer = "abort"
    if answer.strip().lower().startswith("a"):
        ctx.abort()
    ctx.event("prompt", message=step.message, automated=False)


@register_step(Mount)
def run_mount(ctx: StepContext, step: Mount) -> None:
    """Simulation: mount the fixture and record the plant's truth on ``/truth``; hardware: a prompt."""
    sim = ctx.rig.sim
    if sim is not None:
        sim.mount(step.fixture)
        ctx.event("mount", fixture=step.fixture, automated=True)
        ctx.write("/truth", {"fixture": step.fixture, "truth": sim.truth()})
    else:
        run_prompt(ctx, Prompt(f"mount the {step.fixture!r} fixture"))
        ctx.event("mount", fixture=step.fixture, automated=False)
