"""Errors raised by spd_policy. Every error derives from :class:`SpdPolicyError`."""

from __future__ import annotations


class SpdPolicyError(Exception):
    """Root of every error this package raises."""


class PolicyBatchError(SpdPolicyError, ValueError):
    """A batch field is missing or has the wrong shape or dtype; the message names the field."""


class CheckpointError(SpdPolicyError):
    """A checkpoint is missing, incomplete or does not match the model."""


class WeightLoadingError(SpdPolicyError):
    """A vision-encoder checkpoint could not be mapped onto the encoder; the message lists the keys."""


class UnknownChoiceError(SpdPolicyError, ValueError):
    """A string option is not one of the valid choices; the message lists them."""

    def __init__(self, what: str, value: object, choices: list[str] | tuple[str, ...]) -> None:
        super().__init__(f"unknown {what} {value!r}; valid choices: {', '.join(map(str, choices))}")


class InvalidConfigError(SpdPolicyError, ValueError):
    """A configuration whose numbers do not fit together; the message names the fields and the rule."""


class InvalidInputError(SpdPolicyError, ValueError):
    """An input of the wrong shape, dtype or content (a runtime step's images, a wire observation); the
    message names it, what was expected and what was given."""


class PolicyServerError(SpdPolicyError):
    """The policy server answered a request with an error; the message is the server's."""


class MissingExtraError(SpdPolicyError, ImportError):
    """An optional dependency (an extra of spd-policy) is not installed; the message names the extra."""

    def __init__(self, module: str, extra: str, purpose: str) -> None:
        super().__init__(
            f"{purpose} needs `{module}`: install spd-policy[{extra}] (pip install 'spd-policy[{extra}]')"
        )
