"""Short labels for pictures and viewers: the object's class, or the noun phrase its description opens with.

A description reads "a light blue and gray object about 1.3 m tall and 2.6 m wide, standing on the
floor"; its label is "light blue and gray object". Labels are cut only between phrases, never inside
one: measurements, places ("on another object", "near …") and clauses are dropped whole.
"""

from __future__ import annotations

import re

from daaam_cli.core.scene_graph import ObjectNode

_ARTICLE = re.compile(r"^(?:a|an|the|some|two|three|several)\s+", re.IGNORECASE)
# where the opening noun phrase ends: a measurement, a preposition or participle that starts a place, a clause
_PHRASE_END = re.compile(
    r"\s+(?=(?:about|approximately|around|roughly|on|in|at|near|next|under|below|above|beside|behind|between|"
    r"against|inside|with|without|standing|lying|sitting|hanging|leaning|mounted|placed|that|which|who|"
    r"seen|from|of|\d)\b)|\s*[,.;:()]", re.IGNORECASE)


def noun_phrase(description: str, max_words: int = 5) -> str:
    """The description's opening noun phrase without its article, at most ``max_words`` words.

    A longer phrase keeps its last words (the head noun and the modifiers next to it), so it is
    still a phrase: "white ceramic coffee mug with a handle" → "white ceramic coffee mug".
    """
    text = " ".join(description.split())
    text = _ARTICLE.sub("", text)
    match = _PHRASE_END.search(text)
    phrase = (text[: match.start()] if match else text).strip()
    words = phrase.split()
    if not words:
        return ""
    if len(words) > max_words:
        # drop leading modifiers, and never start on a conjunction ("and gray object")
        words = words[-max_words:]
        while len(words) > 1 and words[0].lower() in ("and", "or", "&"):
            words = words[1:]
    return " ".join(words)


def short_label(obj: ObjectNode, max_words: int = 5) -> str:
    """The class name when the detector named the object, otherwise its description's noun phrase."""
    if obj.class_name:
        return obj.class_name
    return noun_phrase(obj.description, max_words) or f"object {obj.id}"
