"""Write models/intents/train.jsonl: the reply-intent training corpus, from templates and lexicons.

Why generated: a reply is a frame ("merge N and M", "segment N says X") filled with words that
vary on their own (the verb, the number and how it is said or misheard, the instruction, the
fillers and politeness around it). Crossing a few hand-written frames per intent with those
lexicons gives many more replies than one could write, each with its slot labels known exactly.
The held-out test split (`test.jsonl`) is NOT made here: it was written by hand, apart, in other
styles (see README.md), and this corpus is deduplicated against it.

Run: `.venv/bin/python models/intents/generate_train.py` (deterministic: a fixed seed), then
`ites train --intents` to refit the classifier.
"""

from __future__ import annotations

import json
import random
import re
from pathlib import Path

HERE = Path(__file__).resolve().parent
SEED = 18

# ----------------------------------------------------------------------------- lexicons
NUM_WORDS = {
    1: "one",
    2: "two",
    3: "three",
    4: "four",
    5: "five",
    6: "six",
    7: "seven",
    8: "eight",
    9: "nine",
    10: "ten",
    11: "eleven",
    12: "twelve",
}
ORDINALS = {
    1: "first",
    2: "second",
    3: "third",
    4: "fourth",
    5: "fifth",
    6: "sixth",
    7: "seventh",
    8: "eighth",
    9: "ninth",
    10: "tenth",
}
#: How a recognizer writes a number said alone (homophones, no context).
HOMOPHONES = {
    1: ["won"],
    2: ["to", "too"],
    3: ["tree", "free"],
    4: ["for", "fore"],
    5: ["fife"],
    6: ["sex"],
    8: ["ate"],
}
SEG_NOUNS = ["segment", "step", "part", "clip", "section", "number", "piece"]
FILLERS = [
    "um",
    "uh",
    "er",
    "erm",
    "hmm",
    "okay so",
    "so",
    "well",
    "uh so",
    "okay um",
    "right so",
    "ah",
    "mm",
]
POLITE_PRE = [
    "please",
    "could you",
    "can you",
    "would you",
    "kindly",
    "could you please",
    "would you please",
    "i'd like you to",
    "i want you to",
    "go ahead and",
    "let's",
    "you can",
    "i think you should",
    "i'd say",
]
POLITE_POST = ["please", "thanks", "thank you", "if you can", "for me", "please thanks"]

INSTR_VERBS = {
    "grasp": ["the cup", "the bottle", "the spam", "the can", "the box", "the mug"],
    "grab": ["the cup", "the bottle", "the can", "the lid", "the sponge"],
    "pick up": ["the bottle", "the spam", "the box", "the cup", "the apple"],
    "lift": ["the box", "the pot", "the bottle"],
    "place": ["the spam on the tray", "the cup on the table", "it on the shelf", "the box down"],
    "put": ["the cup down", "it on the shelf", "the bottle on the tray", "the can back"],
    "bring": ["the juice over", "the cup here", "it to the tray", "the spam over the tray"],
    "move": ["the bottle to the left", "your hand back", "the cup over", "it to the shelf"],
    "release": ["the spam", "the cup", "it", "the bottle"],
    "let go of": ["the cup", "the spam", "it"],
    "open": ["the drawer", "the door", "the fridge", "the cupboard"],
    "close": ["the fridge", "the drawer", "the door", "the lid"],
    "slide": ["the drawer open", "the drawer shut"],
    "pour": ["the water", "the juice into the glass", "the milk"],
    "wipe": ["the table", "the counter", "the plate"],
    "peel": ["the banana", "the orange"],
    "cut": ["the bread", "the cucumber"],
    "hold": ["the cup still", "it there", "the bottle"],
    "drop": ["the can", "the ball"],
    "throw": ["the ball", "the can in the bin"],
}
TASK_WORDS = {
    "GRASP": ["grasping", "a grasp", "grasp", "grabbing"],
    "RELEASE": ["releasing", "a release", "letting go"],
    "PTG11": ["picking up", "a pick up", "lifting"],
    "PTG12": ["bringing", "moving", "carrying"],
    "PTG13": ["placing", "putting down", "a place"],
    "PTG31": ["sliding open", "opening the drawer"],
    "PTG33": ["sliding shut", "closing the drawer"],
    "PTG51": ["opening", "opening the door"],
    "PTG53": ["closing", "closing the door"],
    "STG2": ["wiping", "cleaning"],
    "STG3": ["peeling"],
    "STG5": ["pouring"],
    "STG6": ["holding", "holding still"],
    "MTG1": ["cutting", "slicing"],
}

# Recognizer slips of command words (accent, no context).
SLIPS = {
    "merge": ["march", "marge", "merch", "merged"],
    "segment": ["sediment", "segmen", "statement"],
    "previous": ["previews"],
    "next": ["necks"],
    "ignore": ["ignored"],
    "redo": ["re do", "read do"],
    "undo": ["un do", "undue"],
    "split": ["spit", "slit"],
    "repeat": ["re peat"],
    "help": ["halp"],
    "skip": ["skipped"],
    "save": ["safe"],
}


class Gen:
    """The random choices of one corpus, seeded."""

    def __init__(self, seed: int = SEED) -> None:
        self.r = random.Random(seed)

    def pick(self, items):
        return self.r.choice(list(items))

    def num(self, n: int, allow_homophone: bool = True) -> str:
        """A segment number as a person types it or a recognizer writes it."""
        forms = [str(n), str(n), NUM_WORDS[n]]
        if allow_homophone and n in HOMOPHONES:
            forms += HOMOPHONES[n]
        return self.pick(forms)

    def ref(self, n: int) -> str:
        """A reference to segment n: "segment 3", "step three", "the third one", "3"."""
        style = self.r.random()
        if style < 0.45:
            return f"{self.pick(SEG_NOUNS)} {self.num(n)}"
        if style < 0.6 and n in ORDINALS:
            return f"the {ORDINALS[n]} {self.pick(['one', 'segment', 'step', 'part'])}"
        if style < 0.75:
            return f"{self.pick(['segment', 'step'])} {self.num(n)}"
        return self.num(n, allow_homophone=False)

    def pair(self) -> tuple[int, int]:
        a = self.r.randint(1, 9)
        return a, a + self.pick([1, 1, 1, 2])

    def instruction(self) -> str:
        verb = self.pick(INSTR_VERBS)
        return f"{verb} {self.pick(INSTR_VERBS[verb])}"

    def task(self) -> tuple[str, str]:
        label = self.pick(TASK_WORDS)
        return label, self.pick(TASK_WORDS[label])

    def dress(self, text: str, style: str) -> str:
        """Add the habits of a style around a reply."""
        r = self.r.random()
        if style == "filler":
            text = (
                f"{self.pick(FILLERS)} {text}"
                if r < 0.7
                else f"{text} {self.pick(['um', 'uh', 'i guess', 'i think'])}"
            )
        elif style == "polite":
            text = (
                f"{self.pick(POLITE_PRE)} {text}" if r < 0.6 else f"{text} {self.pick(POLITE_POST)}"
            )
        elif style == "asr":
            text = self.asr(text)
        return text

    def asr(self, text: str) -> str:
        """What a recognizer may write: slips of command words, dropped small words, no case."""
        words = text.split()
        out = []
        for w in words:
            if w in SLIPS and self.r.random() < 0.5:
                out.append(self.pick(SLIPS[w]))
            elif w in ("the", "and", "a", "with") and self.r.random() < 0.3:
                continue
            else:
                out.append(w)
        return " ".join(out) if out else text

    def punct(self, text: str) -> str:
        """Typed or recognized: a capital and a full stop, a question mark, or bare."""
        r = self.r.random()
        if r < 0.3:
            return text[:1].upper() + text[1:] + "."
        if r < 0.4:
            return text[:1].upper() + text[1:] + "!"
        return text


def clean(text: str) -> str:
    """The slot values' normal form (as `intents.clean_words` writes them)."""
    text = text.lower().replace("'", "")
    return " ".join(re.findall(r"[a-z0-9]+", text))


# ----------------------------------------------------------------------------- frames
def from_list(g: Gen, base: list[str], intent: str, extra: int, styles=None):
    """Each phrase once as it is, then `extra` random ones dressed in a style."""
    for text in base:
        yield text, intent, {}, "plain"
    for _ in range(extra):
        style = g.pick(styles or ["plain", "filler", "filler", "polite", "asr"])
        yield g.punct(g.dress(g.pick(base), style)), intent, {}, style


def confirm(g: Gen):
    base = [
        "yes",
        "yeah",
        "yep",
        "yes please",
        "sure",
        "right",
        "correct",
        "that's right",
        "that is right",
        "ok",
        "okay",
        "looks good",
        "sounds good",
        "perfect",
        "exactly",
        "fine",
        "alright",
        "all right",
        "affirmative",
        "uh huh",
        "mhm",
        "of course",
        "absolutely",
        "definitely",
        "yes that's it",
        "that's correct",
        "good",
        "great",
        "spot on",
        "you got it",
        "yup",
        "ya",
        "yeah sure",
        "sure thing",
        "why not",
        "go for it",
        "do it",
        "yes do that",
        "yes go ahead",
        "go ahead",
        "please do",
        "agreed",
        "true",
        "indeed",
        "that works",
        "works for me",
        "fine by me",
        "looks right to me",
        "it's fine",
        "that's fine",
        "it's good",
        "leave it as it is",
        "leave it like that",
        "keep it",
        "keep it as it is",
        "keep it as one step",
        "keep it as one",
        "it is one step",
        "it's one step",
        "it's just one step",
        "no it's fine",
        "no that's fine",
        "no, it's ok",
        "nah it's fine",
        "don't change anything",
        "leave it",
        "yes write it",
        "yes, write the task model",
        "yes save it",
        "yes that one",
        "exactly right",
        "bingo",
        "that's the one",
        "yes that is what i said",
        "that's what i said",
        "right on",
        "correct as it is",
        "i'd say so",
        "i agree",
        "that matches what i did",
        "that's what happened",
        "nothing wrong with that",
        "i can live with that",
        "that'll do",
        "seems right",
        "seems fine to me",
        "i believe so",
        "i think so",
        "that's true",
        "yes it is",
        "it is",
        "it does",
        "that's accurate",
        "accurate",
        "mhm",
        "mm hmm",
        "uh huh yes",
        "yes, one step",
        "one step is right",
        "keep it as a single step",
        "it's a single step",
        "leave it as it was",
        "don't split it",
        "no need to split it",
    ]
    for text in base:
        yield text, "CONFIRM", {}, "plain"
    for _ in range(int(120 * SCALE)):
        text = g.pick(base)
        row = {}
        if g.r.random() < 0.12:
            n = g.r.randint(1, 9)
            text = f"{g.pick(['segment', 'step'])} {g.num(n)} is {g.pick(['correct', 'right', 'fine', 'ok', 'good'])}"
            row["segment"] = n
        style = g.pick(["plain", "plain", "filler", "polite", "asr"])
        if style == "polite" and g.r.random() < 0.5:
            text = f"{text} {g.pick(['thanks', 'thank you'])}"
        elif style != "polite":
            text = g.dress(text, style)
        yield g.punct(text), "CONFIRM", row, style


def reject(g: Gen):
    base = [
        "no",
        "nope",
        "nah",
        "no thanks",
        "no thank you",
        "wrong",
        "that's wrong",
        "incorrect",
        "not right",
        "that's not right",
        "not correct",
        "negative",
        "not quite",
        "no way",
        "definitely not",
        "absolutely not",
        "that's not it",
        "not really",
        "no, don't",
        "please don't",
        "don't",
        "no don't do that",
        "don't merge them",
        "don't join them",
        "don't combine them",
        "don't ignore it",
        "don't skip it",
        "don't leave it out",
        "do not ignore that",
        "do not merge those",
        "leave them separate",
        "keep them separate",
        "keep them apart",
        "they are separate",
        "they are two different steps",
        "no they're different",
        "no, that's not what i said",
        "that's not what i said",
        "false",
        "not that",
        "no no",
        "no no no",
        "certainly not",
        "i don't think so",
        "no, leave it in",
        "no, keep it in",
        "nope not that one",
        "not at all",
        "no it isn't",
        "no it is not",
        "that is wrong",
        "wrong task",
        "that's the wrong task",
        "not that task",
        "no, that's a different step",
        "nope, wrong",
        "i'd rather not",
        "rather not",
        "better not",
        "i wouldn't",
        "uh uh",
        "nuh uh",
        "not so",
        "that's not what i did",
        "that's not how it went",
        "no, that's not true",
        "you got that wrong",
        "you're wrong",
        "that doesn't match",
        "that's a mistake",
        "no, not like that",
        "no, don't change it",
    ]
    negated = [
        "don't {v} it",
        "don't {v} that one",
        "please don't {v} it",
        "do not {v} that",
        "no, don't {v} it",
        "you shouldn't {v} it",
        "never {v} that one",
        "don't {v} this step",
        "no need to {v} it",
        "don't {v} them",
        "don't {v} those",
    ]
    for _ in range(int(60 * SCALE)):
        verb = g.pick(IGNORE_VERBS[:12] + MERGE_VERBS[:6])
        base.append(g.pick(negated).format(v=verb))
    for text in base[:70]:
        yield text, "REJECT", {}, "plain"
    for _ in range(int(140 * SCALE)):
        text = g.pick(base)
        row = {}
        if g.r.random() < 0.12:
            n = g.r.randint(1, 9)
            text = f"{g.pick(['segment', 'step'])} {g.num(n)} is {g.pick(['wrong', 'not right', 'incorrect', 'not correct'])}"
            row["segment"] = n
        style = g.pick(["plain", "plain", "filler", "polite", "asr"])
        if style == "polite":
            text = f"{text} {g.pick(['sorry', 'thanks', 'please'])}"
        else:
            text = g.dress(text, style)
        yield g.punct(text), "REJECT", row, style


MERGE_VERBS = [
    "merge",
    "merge",
    "combine",
    "join",
    "put together",
    "glue together",
    "fuse",
    "stick together",
    "lump together",
    "connect",
    "unite",
    "make one step of",
]


def merge(g: Gen):
    for _ in range(int(230 * SCALE)):
        verb = g.pick(MERGE_VERBS)
        r = g.r.random()
        row: dict = {}
        if r < 0.4:
            a, b = g.pair()
            link = g.pick(["and", "and", "with", "&", "plus", "into"])
            if g.r.random() < 0.5:
                text = (
                    f"{verb} {g.pick(['segments', 'steps', 'parts'])} {g.num(a)} {link} {g.num(b)}"
                )
            else:
                text = f"{verb} {g.ref(a)} {link} {g.ref(b)}"
            row = {"segment": a, "segment2": b}
        elif r < 0.65:
            d = g.pick(["previous", "next"])
            words = {
                "previous": [
                    "the previous one",
                    "the one before",
                    "the previous",
                    "the preceding one",
                    "the one before it",
                    "the last one",
                ],
                "next": [
                    "the next one",
                    "the next",
                    "the one after",
                    "the following one",
                    "the one after it",
                ],
            }[d]
            subject = g.pick(["it", "this", "this one", "that", "that one", ""])
            if g.r.random() < 0.35:
                n = g.r.randint(2, 9)
                subject = g.ref(n)
                row["segment"] = n
            text = " ".join(f"{verb} {subject} with {g.pick(words)}".split())
            row["direction"] = d
        elif r < 0.8:
            text = f"{verb} {g.pick(['them', 'these two', 'those two', 'both', 'the two', 'them together', 'both of them'])}"
        else:
            a, b = g.pair()
            x, y = g.num(a), g.num(b)
            text, row = g.pick(
                [
                    (f"{x} and {y} are one step", {"segment": a, "segment2": b}),
                    (f"{x} and {y} belong together", {"segment": a, "segment2": b}),
                    (f"{x} and {y} are the same step", {"segment": a, "segment2": b}),
                    (f"make {x} and {y} one step", {"segment": a, "segment2": b}),
                    (
                        f"{g.ref(a)} and {g.ref(b)} should be one step",
                        {"segment": a, "segment2": b},
                    ),
                    (f"{x} and {y} go together", {"segment": a, "segment2": b}),
                    ("they are one step", {}),
                    ("it's all one step, join them", {}),
                    ("they belong together", {}),
                    ("those two are the same step", {}),
                    ("make them one step", {}),
                    ("make it one step with the next one", {"direction": "next"}),
                    ("yes merge them", {}),
                    ("yes join them", {}),
                    ("yes combine them", {}),
                    (f"{g.ref(a)} is part of {g.ref(b)}", {"segment": a, "segment2": b}),
                    (f"{g.ref(b)} belongs with {g.ref(a)}", {"segment": b, "segment2": a}),
                    (f"add {g.ref(b)} to {g.ref(a)}", {"segment": b, "segment2": a}),
                    (f"{g.ref(b)} goes with {g.ref(a)}", {"segment": b, "segment2": a}),
                    ("it goes with the previous one", {"direction": "previous"}),
                    ("that belongs to the next one", {"direction": "next"}),
                    ("it's the same step as the one before", {"direction": "previous"}),
                    ("those are really one movement", {}),
                    ("it's one action, put them together", {}),
                ]
            )
        style = g.pick(["plain", "plain", "filler", "polite", "asr", "asr"])
        yield g.punct(g.dress(text, style)), "MERGE", row, style


IGNORE_VERBS = [
    "ignore",
    "ignore",
    "skip",
    "drop",
    "delete",
    "remove",
    "discard",
    "leave out",
    "throw away",
    "get rid of",
    "scrap",
    "forget",
    "exclude",
    "toss",
    "cut out",
    "don't use",
    "throw out",
    "bin",
]


def ignore(g: Gen):
    for _ in range(int(220 * SCALE)):
        verb = g.pick(IGNORE_VERBS)
        r = g.r.random()
        row: dict = {}
        if r < 0.45:
            n = g.r.randint(1, 10)
            if verb == "leave out" and g.r.random() < 0.5:
                text = f"leave {g.ref(n)} out"
            else:
                text = f"{verb} {g.ref(n)}"
            row = {"segment": n}
        elif r < 0.6:
            text = f"{verb} {g.pick(['it', 'this one', 'that one', 'this', 'that', 'this segment', 'that step'])}"
        elif r < 0.72:
            n = g.r.randint(1, 9)
            text = g.pick(
                [
                    f"{g.ref(n)} is nothing",
                    f"{g.ref(n)} is not a step",
                    f"{g.ref(n)} doesn't count",
                    f"nothing happens in {g.ref(n)}",
                    f"{g.ref(n)} is just noise",
                    f"{g.ref(n)} is no step",
                    f"{g.ref(n)} shouldn't be there",
                    f"there is no step in {g.ref(n)}",
                ]
            )
            row = {"segment": n}
        elif r < 0.82:
            text = g.pick(
                [
                    "that's not a step",
                    "it's not a step",
                    "that doesn't count",
                    "that was nothing",
                    "nothing happened there",
                    "it's just noise",
                    "that's just me talking",
                    "that one is empty",
                    "there's nothing in it",
                    "it's no step at all",
                    "not a real step",
                    "we don't need that one",
                    "we don't need it",
                    "that's garbage",
                ]
            )
        elif r < 0.86:
            reason = g.pick(
                [
                    "i was just talking",
                    "i was scratching my head",
                    "that was a false start",
                    "i was only thinking",
                    "nothing happens there",
                    "i was waiting",
                    "my hand slipped",
                    "i was looking at my notes",
                    "that's just me resting",
                    "i was fixing my sleeve",
                    "i was answering the phone",
                ]
            )
            where = g.pick(["in that one", "there", "in that segment", "then", ""])
            verb = g.pick(IGNORE_VERBS)
            text = " ".join(f"{reason} {where}, you can {verb} it".split())
            if g.r.random() < 0.4:
                n = g.r.randint(1, 9)
                text = f"{reason} in {g.ref(n)}, {verb} it"
                row = {"segment": n}
        elif r < 0.92:
            a = g.r.randint(1, 8)
            b = a + g.pick([1, 2])
            text = g.pick(
                [
                    f"{verb} not {g.num(a, False)} but {g.num(b, False)}",
                    f"{verb} {g.num(b, False)} not {g.num(a, False)}",
                    f"{verb} segment {g.num(a, False)} no sorry {g.num(b, False)}",
                    f"{verb} {g.num(a, False)} i mean {g.num(b, False)}",
                    f"not {g.num(a, False)}, {verb} {g.num(b, False)}",
                ]
            )
            row = {"segment": b}
        else:
            d = g.pick(["previous", "next"])
            text = f"{verb} the {d} one"
            row = {"direction": d}
        style = g.pick(["plain", "plain", "filler", "polite", "asr"])
        yield g.punct(g.dress(text, style)), "IGNORE", row, style


def keep(g: Gen):
    verbs = [
        "keep",
        "bring back",
        "restore",
        "put back",
        "include",
        "keep in",
        "reinstate",
        "don't leave out",
        "un ignore",
        "add back",
        "use",
        "take back in",
        "unskip",
    ]
    for _ in range(int(120 * SCALE)):
        n = g.r.randint(1, 9)
        r = g.r.random()
        row = {"segment": n}
        if r < 0.55:
            verb = g.pick(verbs)
            text = f"{verb} {g.ref(n)}"
        elif r < 0.85:
            text = g.pick(
                [
                    f"i want {g.ref(n)} back",
                    f"{g.ref(n)} should stay",
                    f"{g.ref(n)} is a step after all",
                    f"put {g.ref(n)} back in",
                    f"{g.ref(n)} stays in",
                    f"bring {g.ref(n)} back",
                    f"keep {g.ref(n)} in",
                    f"{g.ref(n)} should be kept",
                    f"{g.ref(n)} is needed",
                    f"add {g.ref(n)} back in",
                ]
            )
        else:
            text = g.pick(
                [
                    "bring it back",
                    "put it back in",
                    "keep that one in",
                    "bring that one back",
                    "i want it back in",
                ]
            )
            row = {}
        style = g.pick(["plain", "plain", "filler", "polite", "asr"])
        yield g.punct(g.dress(text, style)), "KEEP", row, style


def split(g: Gen):
    for _ in range(int(120 * SCALE)):
        n = g.r.randint(1, 9)
        r = g.r.random()
        row = {"segment": n}
        if r < 0.45:
            text = g.pick(
                [
                    f"split {g.ref(n)}",
                    f"split {g.ref(n)} in two",
                    f"cut {g.ref(n)} in two",
                    f"divide {g.ref(n)}",
                    f"break {g.ref(n)} up",
                    f"split up {g.ref(n)}",
                    f"separate {g.ref(n)} into two",
                    f"break up {g.ref(n)}",
                    f"cut {g.ref(n)} in half",
                    f"split {g.ref(n)} at the pause",
                ]
            )
        elif r < 0.7:
            text = g.pick(
                [
                    f"{g.ref(n)} is two steps",
                    f"{g.ref(n)} has two steps",
                    f"make {g.ref(n)} two steps",
                    f"{g.ref(n)} should be two steps",
                    f"there are two steps in {g.ref(n)}",
                    f"{g.ref(n)} holds two steps",
                ]
            )
        else:
            text = g.pick(
                [
                    "split it",
                    "split",
                    "yes split it",
                    "split it in two",
                    "cut it in two",
                    "it's two steps",
                    "make it two steps",
                    "those are two steps",
                    "break it up",
                    "separate them",
                    "divide it",
                    "split that one",
                    "no, split it",
                    "please split it up",
                    "it should be two steps",
                    "two steps, split it",
                ]
            )
            row = {}
        style = g.pick(["plain", "plain", "filler", "polite", "asr"])
        yield g.punct(g.dress(text, style)), "SPLIT", row, style


def redo(g: Gen):
    for _ in range(int(150 * SCALE)):
        r = g.r.random()
        row: dict = {}
        if r < 0.35:
            n = g.r.randint(1, 9)
            text = g.pick(
                [
                    f"redo {g.ref(n)}",
                    f"do {g.ref(n)} again",
                    f"let me redo {g.ref(n)}",
                    f"record {g.ref(n)} again",
                    f"i want to redo {g.ref(n)}",
                    f"show {g.ref(n)} again",
                    f"let me show {g.ref(n)} again",
                    f"redo {g.ref(n)} please",
                    f"i'll do {g.ref(n)} again",
                    f"{g.ref(n)} again from the start",
                ]
            )
            row = {"segment": n}
        else:
            text = g.pick(
                [
                    "redo",
                    "redo it",
                    "redo that",
                    "do it again",
                    "do that again",
                    "let me do it again",
                    "i'll do it again",
                    "start over",
                    "start again",
                    "let me start over",
                    "one more time",
                    "retry",
                    "try again",
                    "let me try again",
                    "record it again",
                    "rerecord it",
                    "let me show you again",
                    "i'll show it again",
                    "from the top",
                    "do it over",
                    "do over",
                    "retake",
                    "let me redo the step",
                    "i messed up, let me do it again",
                    "i want to redo that step",
                    "can i do it again",
                    "can i redo that",
                    "let me demonstrate it again",
                    "i'll repeat the step",
                    "let me repeat the movement",
                    "again",
                    "redo the last step",
                    "do the last one again",
                    "once again from the start",
                    "let me have another go",
                    "i'll have another try",
                    "another attempt",
                    "i want another try",
                    "give me another chance",
                    "let me try once more",
                    "i'll do it better this time",
                    "that went wrong, i'll show it again",
                ]
            )
            if g.r.random() < 0.25:
                n = g.r.randint(1, 9)
                text = g.pick(
                    [
                        f"another go at {g.ref(n)}",
                        f"let me try {g.ref(n)} once more",
                        f"i'll have another try at {g.ref(n)}",
                    ]
                )
                row = {"segment": n}
        style = g.pick(["plain", "plain", "filler", "polite", "asr"])
        yield g.punct(g.dress(text, style)), "REDO", row, style


def repeat(g: Gen):
    base = [
        "say again",
        "say that again",
        "say it again",
        "repeat that",
        "repeat",
        "repeat please",
        "repeat the question",
        "what",
        "what?",
        "pardon",
        "pardon me",
        "sorry?",
        "come again",
        "what did you say",
        "can you repeat that",
        "could you repeat",
        "i didn't hear you",
        "i didn't catch that",
        "didn't catch that",
        "say it once more",
        "huh",
        "huh?",
        "excuse me?",
        "read it again",
        "read that again",
        "what was the question",
        "what was that",
        "i missed that",
        "again please, i didn't hear",
        "can you say that again",
        "sorry, what?",
        "please repeat",
        "repeat the last part",
        "speak up",
        "louder please",
        "i couldn't hear",
        "what do you mean by that question",
        "read it back again",
        "tell me again",
        "could you say it again",
        "ask again",
        "ask me again",
        "what were you asking",
        "what's the question",
        "sorry i was distracted, again?",
        "you cut out",
        "didn't get that",
        "eh?",
        "say again please",
        "repeat the question please",
        "come again please",
        "again? i didn't hear",
        "what did you ask me",
        "i didn't get the question",
        "what do you want to know",
        "can you ask that again",
        "what's that",
        "sorry i missed what you said",
        "too fast, say it again",
        "slower please",
    ]
    yield from from_list(g, base, "REPEAT", int(140 * SCALE))


def undo(g: Gen):
    base = [
        "undo",
        "undo that",
        "undo it",
        "undo the last one",
        "undo the last change",
        "take that back",
        "take it back",
        "revert",
        "revert that",
        "cancel that",
        "go back",
        "back up",
        "never mind",
        "nevermind",
        "scratch that",
        "reverse that",
        "put it back the way it was",
        "oops",
        "oops undo",
        "i didn't mean that",
        "that was a mistake",
        "that was wrong, undo it",
        "cancel the last change",
        "no wait, undo",
        "wait, go back",
        "undo what you just did",
        "change it back",
        "restore it",
        "un do that",
        "roll back",
        "roll that back",
        "unmerge them",
        "i made a mistake",
        "go back one",
        "undo the merge",
        "undo the last edit",
        "forget what i just said",
        "ignore what i just said",
        "back",
        "step back",
        "revert the last change",
        "i changed my mind, undo it",
        "no wait, put it back",
        "that's not what i wanted, undo",
        "whoops",
        "go back one step",
        "undo the last thing you did",
        "cancel",
        "cancel the change",
    ]
    yield from from_list(g, base, "UNDO", int(110 * SCALE))


def help_(g: Gen):
    base = [
        "help",
        "help me",
        "i need help",
        "what can i say",
        "what do i say",
        "what should i say",
        "what can i do",
        "what are my options",
        "options",
        "i don't understand",
        "how does this work",
        "what are the commands",
        "commands",
        "what can you do",
        "i'm lost",
        "i am confused",
        "confused",
        "instructions",
        "explain",
        "explain please",
        "i don't know what to say",
        "what do i do now",
        "what now",
        "how do i merge",
        "how do i ignore a segment",
        "how do i correct it",
        "how do i fix the text",
        "how do i change a task",
        "what commands do you know",
        "list the commands",
        "what are the options",
        "tell me what i can say",
        "how do i use this",
        "can you help",
        "help please",
        "assist me",
        "what am i supposed to say",
        "what does that mean",
        "i'm stuck",
        "show me the commands",
        "how do i save",
        "what can i tell you",
        "guide me",
        "what choices do i have",
        "how do i undo",
        "sos",
        "i don't get it",
        "what do you want me to say",
        "what am i meant to do",
        "no idea what to do",
        "how do i answer",
        "what's expected of me",
        "how do i split a segment",
        "how do i say a segment is wrong",
        "teach me the commands",
    ]
    yield from from_list(g, base, "HELP", int(110 * SCALE))


def save(g: Gen):
    base = [
        "save",
        "save it",
        "save now",
        "save the task model",
        "write the task model",
        "write it",
        "write it out",
        "write it now",
        "save and finish",
        "save please",
        "export it",
        "export the task model",
        "store it",
        "write the file",
        "save the file",
        "save everything",
        "i'm done, save it",
        "that's all, save",
        "finish and save",
        "save the result",
        "write the json",
        "save the session and write it",
        "go ahead and save",
        "save and quit",
        "output the task model",
        "write out the model",
        "commit it",
        "save it to disk",
        "save what we have",
        "save it as it is",
        "ok save",
        "now save",
        "please save it",
        "write it down",
        "create the task model",
        "make the task model",
        "produce the task model",
        "generate the task model",
        "safe it",
        "we're done, write it",
        "that's everything, save",
        "finish up and save",
        "save my work",
        "keep the result and write it",
        "write the output",
        "save the steps",
    ]
    yield from from_list(g, base, "SAVE", int(100 * SCALE))


def correct(g: Gen):
    for _ in range(int(360 * SCALE)):
        r = g.r.random()
        row: dict = {}
        instr = g.instruction()
        if r < 0.28:
            n = g.r.randint(1, 9)
            verb = g.pick(
                [
                    "says",
                    "said",
                    "should say",
                    "should be",
                    "is",
                    "was",
                    "reads",
                    "should read",
                    "is actually",
                    "is really",
                    "means",
                    "says that",
                ]
            )
            if g.r.random() < 0.5:
                text = f"{g.pick(SEG_NOUNS[:4])} {g.num(n)} {verb} {instr}"
            else:
                text = g.pick(
                    [
                        f"in {g.ref(n)} i said {instr}",
                        f"change {g.ref(n)} to {instr}",
                        f"the text of {g.ref(n)} is {instr}",
                        f"{g.ref(n)} should say {instr}",
                        f"for {g.pick(['segment', 'step'])} {g.num(n, False)} it's {instr}",
                        f"correct {g.ref(n)} to {instr}",
                        f"{g.ref(n)}: {instr}",
                        f"{g.ref(n)}, {instr}",
                        f"fix {g.ref(n)}, it should say {instr}",
                    ]
                )
            row = {"segment": n, "new_text": clean(instr)}
        elif r < 0.5:
            prefix = g.pick(
                [
                    "it should say",
                    "it should be",
                    "should say",
                    "i said",
                    "i meant",
                    "what i said was",
                    "change it to",
                    "change that to",
                    "correct it to",
                    "replace it with",
                    "make it",
                    "the text is",
                    "the right text is",
                    "it says",
                    "the instruction is",
                    "it was",
                    "it's",
                    "actually it's",
                    "i actually said",
                    "i was saying",
                    "the words were",
                    "it's meant to be",
                    "i wanted to say",
                    "no it says",
                    "no it should say",
                    "no i said",
                    "the text should be",
                    "i told you to",
                ]
            )
            text = f"{prefix} {instr}"
            row = {"new_text": clean(instr)}
        elif r < 0.62:
            text = g.pick(
                [
                    f"no, {instr}",
                    f"no {instr}",
                    f"wrong, {instr}",
                    f"nope, {instr}",
                    f"{instr} instead",
                    f"no, it's {instr}",
                    f"actually, {instr}",
                    f"rather {instr}",
                    f"no no, {instr}",
                ]
            )
            row = {"new_text": clean(instr)}
        elif r < 0.69:  # which segment to correct, the text still to come
            n = g.r.randint(1, 9)
            text = g.pick(
                [
                    f"correct {g.ref(n)}",
                    f"correct {g.num(n)}",
                    f"fix {g.num(n)}",
                    f"correct {g.ref(n)} please",
                    f"i'd like to correct {g.ref(n)}",
                    f"correct {g.ref(n)}",
                    f"fix {g.ref(n)}",
                    f"edit {g.ref(n)}",
                    f"change {g.ref(n)}",
                    f"{g.ref(n)} needs fixing",
                    f"i want to correct {g.ref(n)}",
                    f"the text of {g.ref(n)} is wrong",
                    f"{g.ref(n)} has the wrong words",
                    f"let me correct {g.ref(n)}",
                    f"fix the text of {g.ref(n)}",
                    f"change the task of {g.ref(n)}",
                    f"rename {g.ref(n)}",
                    f"{g.ref(n)} was misheard",
                    f"you misheard {g.ref(n)}",
                    f"correct the transcript of {g.ref(n)}",
                ]
            )
            row = {"segment": n}
        elif r < 0.8:
            other = g.instruction()
            while other == instr:
                other = g.instruction()
            text = g.pick(
                [
                    f"not {other}, {instr}",
                    f"not {other} but {instr}",
                    f"{instr}, not {other}",
                    f"it's {instr} not {other}",
                    f"i said {instr}, not {other}",
                    f"no, not {other}, {instr}",
                    f"not {other} i said {instr}",
                ]
            )
            row = {"new_text": clean(instr)}
        elif r < 0.92:
            label, word = g.task()
            n = g.r.randint(1, 9)
            text = g.pick(
                [
                    f"{g.pick(['step', 'segment'])} {g.num(n)} is {word}",
                    f"{g.ref(n)} is {word}",
                    f"make {g.ref(n)} {word}",
                    f"change {g.ref(n)} to {word}",
                    f"the task of {g.ref(n)} is {word}",
                    f"{g.ref(n)} should be {word}",
                    f"{g.ref(n)} is actually {word}",
                    f"set {g.ref(n)} to {word}",
                ]
            )
            row = {"segment": n, "task": label}
        else:
            label, word = g.task()
            olabel, oword = g.task()
            while olabel == label:
                olabel, oword = g.task()
            text = g.pick(
                [
                    f"it's {word}",
                    f"that's {word}",
                    f"it is {word}",
                    f"not {oword}, {word}",
                    f"it's {word} not {oword}",
                    f"no, it's {word}",
                    f"the task is {word}",
                    f"that one is {word}",
                    f"{word}, not {oword}",
                ]
            )
            row = {"task": label}
        style = g.pick(["plain", "plain", "filler", "polite", "asr"])
        if style == "asr":  # the frame may be misheard, the instruction is kept as said
            text = text.replace("segment", g.pick(SLIPS["segment"] + ["segment"]))
        else:
            text = g.dress(text, style)
        yield g.punct(text), "CORRECT", row, style


def unknown(g: Gen):
    base = [
        "blah blah",
        "thank you",
        "thanks for watching",
        "the weather is nice today",
        "what time is it",
        "i like turtles",
        "the cat is on the mat",
        "hello",
        "hi there",
        "is it recording",
        "one two three testing",
        "let me think",
        "wait",
        "wait a second",
        "hold on",
        "let me see",
        "give me a second",
        "hmm let me think",
        "i'm hungry",
        "where is my phone",
        "bye",
        "see you",
        "the and to",
        "you",
        "okay so um",
        "mm hmm hmm",
        "banana",
        "the quick brown fox",
        "what's for lunch",
        "did you hear that",
        "sorry i was talking to someone else",
        "ignore me i'm on the phone",
        "nice robot",
        "this is fun",
        "the light is too bright",
        "it's cold in here",
        "is the camera on",
        "my arm hurts",
        "let me get some coffee",
        "that's interesting",
        "tell me a joke",
        "who are you",
        "ha ha",
        "seriously",
        "whatever",
        "maybe later",
        "i'm not sure",
        "hmm maybe",
        "let me check something",
        "oh wow",
        "music",
        "applause",
        "[inaudible]",
        "silence",
        "the kids are home",
        "call mom",
        "turn on the lights",
        "what is this",
        "is this thing working",
        "test test",
        "uh",
        "er um",
        "so yeah",
        "anyway",
        "interesting",
        "right, so, hmm",
        "i don't know maybe",
        "the red one or the blue one",
        "how are you",
        "good morning",
        "thank you",
        "thanks",
        "thank you very much",
        "cheers",
        "you're welcome",
        "where did i put my keys",
        "the bus is late again",
        "i need a coffee",
        "can you turn the music down",
        "open the window please",
        "pass me the pen",
        "hand me that",
        "what's the weather like",
        "my phone is ringing",
        "who's there",
        "the kettle is boiling",
        "i'm going to lunch",
        "let's go home",
        "nice weather",
        "i forgot what i was doing",
        "where's the remote",
        "watch this",
        "look at that",
        "the printer is broken",
        "did you see the game",
        "turn it up",
        "so tired today",
    ]
    yield from from_list(g, base, "UNKNOWN", int(60 * SCALE), styles=["plain", "filler"])
    # bare instructions: a step said with no correction frame is no reply to a question
    for _ in range(int(45 * SCALE)):
        yield g.punct(g.instruction()), "UNKNOWN", {}, "plain"
    # undecided: two answers at once is no answer (the dialogue asks again)
    short = {
        "yes": "CONFIRM",
        "no": "REJECT",
        "merge": "MERGE",
        "ignore": "IGNORE",
        "keep it": "KEEP",
        "split it": "SPLIT",
        "redo": "REDO",
        "undo": "UNDO",
        "save": "SAVE",
        "skip it": "IGNORE",
        "join them": "MERGE",
        "right": "CONFIRM",
        "wrong": "REJECT",
    }
    for _ in range(int(30 * SCALE)):
        a, b = g.pick(short), g.pick(short)
        if short[a] == short[b]:
            continue
        yield (
            g.pick(
                [
                    f"{a} or {b}",
                    f"{a} or {b} i'm not sure",
                    f"either {a} or {b}",
                    f"i can't decide, {a} or {b}",
                    f"{a} or {b}, i don't know",
                ]
            ),
            "UNKNOWN",
            {},
            "undecided",
        )
    for text in [
        "not sure",
        "i'm not sure",
        "i don't know",
        "hard to say",
        "no idea",
        "could be",
        "who knows",
        "i can't decide",
        "let me think about it",
    ]:
        yield text, "UNKNOWN", {}, "undecided"
    nouns = [
        "apple",
        "window",
        "river",
        "pencil",
        "cloud",
        "guitar",
        "carpet",
        "lemon",
        "tiger",
        "bucket",
        "piano",
        "rocket",
        "blanket",
        "mirror",
        "garden",
        "ticket",
        "orange",
        "yellow",
        "quickly",
        "maybe",
        "always",
        "purple",
        "sandwich",
        "engine",
    ]
    small = ["the", "of", "and", "a", "to", "in", "is", "it", "that", "on", "for", "with"]
    for _ in range(int(50 * SCALE)):
        words = [g.pick(nouns if g.r.random() < 0.6 else small) for _ in range(g.r.randint(1, 4))]
        yield " ".join(words), "UNKNOWN", {}, "noise"


FRAMES = [
    confirm,
    reject,
    merge,
    ignore,
    keep,
    split,
    redo,
    repeat,
    undo,
    help_,
    save,
    correct,
    unknown,
]


SCALE = 1.5
"""More draws per frame than phrases: the same frames with other numbers, words and habits."""


def generate(seed: int = SEED) -> list[dict]:
    """Every training reply with its intent, slots and style, deduplicated, in a stable order."""
    g = Gen(seed)
    rows: list[dict] = []
    seen: set[str] = set()
    held_out = set()
    test_file = HERE / "test.jsonl"
    if test_file.is_file():
        held_out = {
            clean(json.loads(line)["text"])
            for line in test_file.read_text(encoding="utf-8").splitlines()
            if line.strip()
        }
    for frame in FRAMES:
        for text, intent, slots, style in frame(g):
            text = " ".join(text.split())
            key = clean(text)
            if not key and intent != "UNKNOWN":
                continue
            if key in seen or key in held_out:
                continue
            seen.add(key)
            rows.append({"text": text, "intent": intent, **slots, "style": style})
    return rows


def main() -> None:
    rows = generate()
    out = HERE / "train.jsonl"
    out.write_text(
        "".join(json.dumps(r, ensure_ascii=False) + "\n" for r in rows), encoding="utf-8"
    )
    counts: dict[str, int] = {}
    for r in rows:
        counts[r["intent"]] = counts.get(r["intent"], 0) + 1
    print(f"{out}: {len(rows)} replies; " + ", ".join(f"{k} {v}" for k, v in counts.items()))


if __name__ == "__main__":
    main()
