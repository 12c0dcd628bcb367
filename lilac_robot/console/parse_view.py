# Exercised by tests/test_console_parts.py
"""What the console page shows about an utterance's parse (a `language.parser.ParseResult`): the
markdown of what was understood, and the intents offered for teaching."""

from __future__ import annotations

from typing import Any

from lilac_robot.intents import STOP_INTENT


def describe_parse(parse: Any) -> str:
    """Markdown of what the system understood an utterance as."""
    if parse is None:
        return "*Nothing said yet.*"
    said = f"**You said:** {parse.utterance!r}"
    if parse.intent == STOP_INTENT:
        return f"{said}\n\n**Stop**: the arm holds still until the stick is centred or a new instruction is understood."
    if not parse.accepted:
        return f"{said}\n\n**Not understood:** {(parse.reason or 'rejected').removeprefix('not understood: ')}\n\nClosest: " + ", ".join(
            f"*{n.exemplar}* ({n.intent}, {n.similarity:.2f})" for n in parse.closest
        )
    via = f" (taught phrase *{parse.taught}*)" if getattr(parse, "taught", None) else ""
    return (f"{said}\n\n**Understood** as **{parse.intent}**{via}\n\n| exemplar | alpha | similarity |\n|---|---|---|\n"
            f"| {parse.exemplar} | {parse.alpha:g} | {parse.similarity:.2f} |")  # fmt: skip


def teach_candidates(parse: Any, intents: tuple[str, ...]) -> list[str]:
    """The three closest intents to offer for a parse: its own, then its neighbours', then others."""
    ordered = [parse.intent] + [n.intent for n in parse.closest] + list(intents)
    unique = [i for i in dict.fromkeys(ordered) if i in intents and i != STOP_INTENT]
    return unique[:3]
