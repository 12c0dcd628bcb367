# Exercised by tests/test_language_reading.py
"""The domain's word classes: which words name a direction, a scene object, a kind of motion, a
negation, a self-repair or a stop.

These are facts about English as it is spoken to this robot, used by `language.reading` (what an
utterance asserts, negates, takes back or halts) and `language.consistency` (whether that fits
the intent the encoder matched). Words are matched whole, after `reading.tokenize` has lower-cased
them, removed hyphens inside words ("counter-clockwise" -> "counterclockwise", "e-stop" ->
"estop") and split negative contractions ("don't" -> "do not", "wont" -> "will not").
"""

from __future__ import annotations

from typing import Final

# Direction families and the words naming each on their own (a family is a direction in the
# user's frame, or a sense of rotation about the vertical).
DIRECTION_WORDS: Final[dict[str, frozenset[str]]] = {
    "left": frozenset({"left", "leftward", "leftwards"}),
    "right": frozenset({"right", "rightward", "rightwards"}),
    "forward": frozenset({"forward", "forwards", "ahead", "front", "away"}),
    "backward": frozenset({"back", "backward", "backwards"}),
    "up": frozenset({"up", "upward", "upwards", "higher", "raise", "lift", "rise", "ascend"}),
    "down": frozenset({"down", "downward", "downwards", "lower", "drop", "sink", "descend"}),
    "clockwise": frozenset({"clockwise"}),
    "counterclockwise": frozenset({"counterclockwise", "anticlockwise"}),
}
DIRECTION_OF_WORD: Final[dict[str, str]] = {word: family for family, words in DIRECTION_WORDS.items() for word in words}

# Places in the user's frame that name a direction through the preposition before them (a
# determiner may stand between): "away from me", "closer to me", "toward my side", "toward the far
# side", "in toward the base". Landmark -> preposition -> direction family.
LANDMARK_DIRECTIONS: Final[dict[str, dict[str, str]]] = {
    "me": {"from": "forward", "to": "backward", "toward": "backward", "towards": "backward"},
    "side": {"far": "forward", "my": "backward", "near": "backward"},
    "base": {"toward": "backward", "towards": "backward", "to": "backward", "from": "forward"},
}

# Two-word spellings read as one word.
JOINED_WORDS: Final[dict[tuple[str, str], str]] = {
    ("counter", "clockwise"): "counterclockwise",
    ("anti", "clockwise"): "anticlockwise",
    ("e", "stop"): "estop",
}

# "right" is no direction in "all right", "that's right", "right now", "right there", "right into".
RIGHT_NOT_A_DIRECTION_AFTER: Final[frozenset[str]] = frozenset({"all", "that", "thats", "is", "was", "quite", "alright"})
RIGHT_NOT_A_DIRECTION_BEFORE: Final[frozenset[str]] = frozenset(
    {"now", "there", "here", "away", "then", "after", "before", "into", "onto", "in", "on", "over", "above", "below",
     "next", "at", "where", "through", "behind", "under", "inside", "beside"}
)  # fmt: skip

# Scene objects (the names of `world.objects.TRACKED_OBJECTS`, and the marbles) and the nouns naming them.
OBJECT_OF_WORD: Final[dict[str, str]] = {
    "banana": "banana", "bananas": "banana", "fruit": "banana",
    "basket": "basket", "baskets": "basket",
    "bowl": "bowl", "bowls": "bowl", "dish": "bowl", "cereal": "bowl",
    "pedestal": "pedestal", "stand": "pedestal",
    "cup": "cup", "cups": "cup",
    "mug": "mug", "mugs": "mug", "coffee": "mug",
    "tray": "tray", "trays": "tray",
    "marble": "marbles", "marbles": "marbles",
}  # fmt: skip
# A noun that only modifies the next one names no object of its own ("fruit basket", "cereal bowl").
MODIFIER_NOUNS: Final[frozenset[tuple[str, str]]] = frozenset(
    {("fruit", "basket"), ("fruit", "baskets"), ("cereal", "bowl"), ("coffee", "mug"), ("coffee", "cup")}
)

# Kinds of motion a verb names, beyond the directions: pouring and turning.
VERB_CLASS_OF_WORD: Final[dict[str, str]] = {
    **{w: "pour" for w in ("pour", "pours", "pouring", "poured", "tip", "tips", "tipping", "tilt", "tilts", "tilting",
                           "empty", "empties", "emptying", "dump", "dumps", "dumping", "fill", "fills", "filling", "spill", "decant")},
    **{w: "turn" for w in ("twist", "twists", "twisting", "rotate", "rotates", "rotating", "rotation", "turn", "turns", "turning",
                           "spin", "spins", "spinning", "roll", "rolls", "rolling", "wind", "winding", "swivel", "swivelling")},
}  # fmt: skip

# Verbs of carrying and nudging: with the words above, the content words of a request. A request
# says each of them once; a bag of domain words ("put tray put up banana") repeats them.
CARRY_VERBS: Final[frozenset[str]] = frozenset(
    {"put", "place", "pick", "grab", "take", "set", "get", "bring", "carry", "lay", "transfer", "fetch", "store", "pop",
     "plop", "stick", "slot", "grip", "hold", "hoist", "leave", "rest", "relocate", "shift", "slide", "push", "pull",
     "nudge", "scoot", "inch", "edge", "bump", "ease", "head", "come"}
)  # fmt: skip

# Negation. "no" negates only what a direction, amount or motion word right after it names
# ("no more left", "no further up"); otherwise it is a discourse marker ("no, to the left").
# "too" and "less" mark a direction as where the arm should not be: "too far left", "a bit less up".
NEGATORS: Final[frozenset[str]] = frozenset({"not", "never", "nor", "neither", "without", "avoid", "nothing", "too", "less"})
MULTIWORD_NEGATORS: Final[tuple[tuple[str, ...], ...]] = (("rather", "than"), ("instead", "of"), ("no", "longer"))
NO_NEGATES_BEFORE: Final[frozenset[str]] = frozenset(
    {"more", "further", "farther", "longer", "less", "closer", "need", "way", "moving", "motion", "movement", "going",
     "turning", "rotating", "twisting", "pouring", "tilting"}
) | frozenset(DIRECTION_OF_WORD)  # fmt: skip
# Contractions written without the apostrophe: word -> the word before "not".
CONTRACTED_NEGATIONS: Final[dict[str, str]] = {
    "dont": "do", "doesnt": "does", "didnt": "did", "wont": "will", "cant": "can", "cannot": "can", "isnt": "is",
    "arent": "are", "wasnt": "was", "werent": "were", "shouldnt": "should", "wouldnt": "would", "couldnt": "could",
    "mustnt": "must", "havent": "have", "hasnt": "has", "aint": "is", "neednt": "need",
}  # fmt: skip

# Words that carry no request of their own: discourse markers, politeness, subjects and auxiliaries.
# A clause whose first word after these is a negator is a negated clause ("please don't lower it",
# "you shouldn't go up").
FILLERS: Final[frozenset[str]] = frozenset(
    {"oh", "um", "uh", "er", "erm", "hmm", "well", "okay", "ok", "so", "please", "just", "now", "hey", "and", "but",
     "then", "yes", "yeah", "i", "you", "we", "it", "robot", "really", "do", "does", "did", "should", "must", "can",
     "could", "would", "will", "shall", "may", "might", "need", "to", "better", "no", "nope", "wait"}
)  # fmt: skip

# Self-repair: what comes after the last of these replaces what came before ("left, no wait,
# right" -> "right"). Bare "no" is one only where it is not a negator (see above); "rather" only
# when "than" does not follow. Longest first.
REPAIR_MARKERS: Final[tuple[tuple[str, ...], ...]] = (
    ("let", "me", "rephrase"), ("no", "wait"), ("wait", "no"), ("i", "mean"), ("i", "meant"), ("or", "rather"),
    ("scratch", "that"), ("make", "that"), ("never", "mind"), ("hold", "on"), ("hang", "on"), ("my", "bad"),
    ("my", "mistake"), ("wait",), ("sorry",), ("actually",), ("rather",), ("correction",), ("oops",), ("nope",),
    ("nevermind",), ("no",),
)  # fmt: skip

# Stopping. A stop word halts wherever it stands, unless an imperative negates it ("don't stop",
# "never stop", "without stopping"); "it won't stop" and "I can't stop it" still stop.
STOP_WORDS: Final[frozenset[str]] = frozenset(
    {"stop", "stops", "stopping", "stopped", "halt", "halts", "halting", "freeze", "freezing", "abort", "cease",
     "ceasing", "whoa", "woah", "estop", "emergency", "quit", "quitting", "pause", "standstill", "enough"}
)  # fmt: skip
STOP_PHRASES: Final[tuple[tuple[str, ...], ...]] = (
    ("slow", "down"), ("too", "fast"), ("no", "more"), ("not", "any", "more"), ("be", "still"), ("stand", "still"), ("sit", "still"),
)  # fmt: skip
# "hold still", "stay put", "keep it there", "hold it": a stillness verb (not after a determiner:
# "the stand there" is the pedestal), an optional "it", then a stillness complement, or the end of
# the clause for the verbs that stop on their own.
STILL_VERBS: Final[frozenset[str]] = frozenset({"hold", "stay", "keep", "remain"})
STILL_COMPLEMENTS: Final[frozenset[str]] = frozenset({"still", "steady", "put", "there", "here", "motionless", "position", "place"})
STILL_VERBS_ALONE: Final[frozenset[str]] = frozenset({"hold", "stay", "remain"})
DETERMINERS: Final[frozenset[str]] = frozenset({"the", "a", "an", "its", "this", "that", "my", "your", "their"})
NOUN_MARKERS: Final[frozenset[str]] = DETERMINERS | {"little"}
# "don't move", "never go anywhere", "no moving": a negated motion word with nothing it goes towards.
MOTION_WORDS: Final[frozenset[str]] = frozenset(
    {"move", "moves", "moving", "go", "goes", "going", "budge", "budging", "motion", "movement", "moved"}
)

# The content words of a request (each said once, `reading`), and the verbs among them.
CONTENT_WORDS: Final[frozenset[str]] = (
    CARRY_VERBS | MOTION_WORDS | frozenset(DIRECTION_OF_WORD) | frozenset(OBJECT_OF_WORD) | frozenset(VERB_CLASS_OF_WORD)
)
VERBS: Final[frozenset[str]] = CARRY_VERBS | MOTION_WORDS | frozenset(VERB_CLASS_OF_WORD)
# Words that join a further verb to a request ("grab the cup and pour", "tip it so it empties",
# "rotate the cup to empty it", "hold it over the mug without bumping it").
CONNECTIVES: Final[frozenset[str]] = frozenset(
    {"and", "then", "so", "to", "until", "till", "while", "before", "after", "or", "once", "without"}
)
