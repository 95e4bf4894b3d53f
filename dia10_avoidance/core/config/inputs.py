"""The ``inputs.*`` parameters every node takes: when an input counts as silent."""

from __future__ import annotations

from dataclasses import dataclass

from dia10_avoidance.core.config.schema import param


@dataclass(frozen=True)
class InputsConfig:
    """How each node watches its subscriptions (nodes/_liveness.py, docs/transport.md)."""

    silent_timeout: float = param(
        2.0, 'a streaming input with a matched publisher that delivers nothing for this long '
        'is reported silent on /diagnostics (level ERROR)', low=0.1, high=600.0, unit='s')
    period: float = param(1.0, 'period of the inputs diagnostic of a node that publishes no '
                          'diagnostics of its own (the others carry it in theirs)', low=0.05,
                          high=60.0,
                          unit='s')
    exit_when_deaf: float = param(
        10.0, 'a node that dia10-bringup started again after a death exits with code 3 when '
        'one of its streaming inputs has had a matched publisher for this long and has '
        'never delivered a message (a participant that came up deaf), so that bringup '
        'starts it once more; 0: never. A first start is never ended this way', low=0.0,
        high=600.0, unit='s')
