"""How the engine runs each step type: the handlers, and the public `StepContext` they use.

::

    from bench.running.steps import StepContext, register_step

    @register_step(MyStep)
    def run_my_step(ctx: StepContext, step: MyStep): ...   # what it returns goes back into the plan

Built-in handlers: `motion` (Move, MoveMany, Home), `sensing` (Tare, WaitSettle, Capture,
CaptureImage), `operator` (Prompt, Mount), `flow` (Wait, Mark, Checkpoint). docs/contracts.md "Steps".
"""

from __future__ import annotations

from bench.running.steps import flow, motion, operator, sensing  # noqa: F401  (register the built-ins)
from bench.running.steps.context import (
    LONG_STEP_S,
    POLL_S,
    STEP_HANDLERS,
    MeasureFrame,
    StepContext,
    StepHandler,
    find_handler,
    register_step,
)

__all__ = ["LONG_STEP_S", "POLL_S", "STEP_HANDLERS", "MeasureFrame", "StepContext", "StepHandler",
           "find_handler", "register_step"]
