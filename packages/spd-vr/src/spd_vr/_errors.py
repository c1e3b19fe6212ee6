"""Errors of spd-vr. Each names the problem and, where there is a choice, the valid choices."""

from __future__ import annotations


class SpdVrError(Exception):
    """Root of every error raised by spd_vr."""


class MessageRejected(SpdVrError, ValueError):
    """A client message that was dropped; `reason` is one of `spd_vr._messages.REJECT_REASONS`."""

    def __init__(self, reason: str, detail: str):
        self.reason = reason
        self.detail = detail
        super().__init__(f"{reason}: {detail}")


class InvalidConfigError(SpdVrError, ValueError):
    """A collection or server setting that cannot work (unknown task for the scene, half a TLS pair, ...)."""


class UnknownScriptedTask(SpdVrError, LookupError):
    """A task the scripted operator has no script for; `valid` lists the scripted tasks."""

    def __init__(self, task: str, valid: list[str]):
        self.task = task
        self.valid = list(valid)
        super().__init__(f"no operator script for task {task!r}; scripted tasks: {', '.join(self.valid)}")
