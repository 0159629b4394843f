"""Sequence sense: a demonstration is grasp-manipulation-release, so context decides and checks.

Why: an instruction alone can be unclear ("the juice." when a caption split "Grasp | the
juice.", "open it" with no object named, "move it back"), and people misspeak or the segmenter
misses a step. The grasp-manipulation-release (GMR) grammar (docs/ARCHITECTURE.md) says what can
come next: with an empty hand only a hand approach (PTG12) or a GRASP; while holding, a
manipulation or a RELEASE; after a RELEASE a PTG12 is a retreat. So:

- an unclear step (the recognizer abstained, or it has no verb at all) is decided by combining
  the recognizer's probabilities with a prior over what may follow the previous step
  (`TRANSITIONS`); after GRASP a lift is picking, after an approach a bare object is the grasp;
- "open"/"close" take the sliding or the hinge task from the object, named or carried over
  ("grasp the drawer handle" ... "open it" is PTG31, a fridge door PTG51);
- a step that the grammar forbids (placing before any grasp, grasping while holding, ending
  while still holding) is kept as said and flagged with a `SequenceWarning` for the dialogue.

Objects carry across steps: pronouns resolve to the last named object; a manipulation that names
nothing acts on the held object; "move your hand here" has no object.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from ites_agent.catalogue import GRASP, MOVE, RELEASE, TASK_LABELS, TASKS, label_of
from ites_agent.config import LanguageSettings
from ites_agent.language.objects import get_nlp, object_from_doc
from ites_agent.language.tasks import NONE, UNKNOWN, Recognition, default_recognizer

if TYPE_CHECKING:
    from ites_agent.language.tasks import TaskRecognizer

TASK_NAMES: dict[str, str] = {t.label: t.spoken_name for t in TASKS.values()}
"""How the agent names each task in a sentence (the catalogue's `spoken_name`)."""

EMPTY_HAND_TASKS = frozenset(t.label for t in TASKS.values() if t.role in ("grasp", "move"))
"""What a hand that holds nothing can do: approach something (PTG12) or grasp it."""
HOLDING_TASKS = frozenset(TASK_LABELS) - {GRASP}
"""What a holding hand can do: every manipulation, carrying (PTG12), or letting go."""

_STATES = ("start", "approach", GRASP, label_of("pick"), "carry", label_of("place"),
           "manipulation", RELEASE)
TRANSITIONS: dict[str, dict[str, float]] = {
    state: {t.label: t.after[state] for t in TASKS.values() if state in t.after}
    for state in _STATES
}
"""Prior weight of each task after the previous step (1 for any other allowed task): where the
recognizer is unsure, what usually comes next decides. Keys: the previous step's role."""
FORBIDDEN_WEIGHT = 0.02
"""Prior weight of a task the hand state forbids (kept above zero: people do skip steps)."""
CLEAR_CONFIDENCE = 0.8
"""A step the hand state forbids is re-decided from context unless the recognizer is at least
this sure (then it is kept as said and flagged): "take it" while holding is a carry."""
FRAGMENT_TEMPER = 0.25
"""Exponent on the recognizer's probabilities for a verbless fragment ("the juice."): its words
carry little evidence about the task, so the sequence prior dominates."""

SLIDING_THINGS = frozenset(
    {"drawer", "drawers", "draw", "droor", "rack", "tray", "pantry", "shutter", "panel",
     "keyboard"}
)
"""Head nouns opened by sliding (PTG31/PTG33)."""
HINGED_THINGS = frozenset(
    {"door", "fridge", "refrigerator", "freezer", "microwave", "oven", "cabinet", "cupboard",
     "lid", "dishwasher", "wardrobe", "closet", "gate", "hatch", "flap", "laptop", "book",
     "chest", "mailbox", "cooler", "notebook", "box"}
)
"""Head nouns opened on a hinge (PTG51/PTG53), unless said to slide ("the sliding door")."""
HAND_MOTION_WORDS = frozenset(
    {"hand", "hands", "arm", "arms", "reach", "approach", "go", "come", "retreat", "retract",
     "back", "away", "yourself"}
)
"""Words that make a PTG12 a movement of the hand (approach, retreat), not carrying an object."""
_OPEN_CLOSE = {t.label: t.motion[0] for t in TASKS.values() if t.motion}
_BY_KIND = {t.motion: t.label for t in TASKS.values() if t.motion}


@dataclass(frozen=True)
class SequenceWarning:
    """A step the grasp-manipulation-release grammar does not allow, for the dialogue to ask."""

    step_index: int
    message: str


@dataclass
class SequenceResult:
    """The steps after the sequence rules, with what looked wrong."""

    steps: list[Recognition]
    warnings: list[SequenceWarning] = field(default_factory=list)
    roles: list[str | None] = field(default_factory=list)
    """Per step: `approach` / `carry` / `retreat` for PTG12, else None (NONE and others)."""


def object_kind(name: str | None, attribute: str | None = None) -> str | None:
    """`slide`, `hinge` or None for an object name like "drawer handle" or "fridge door"."""
    if not name:
        return None
    words = name.lower().split()
    attrs = (attribute or "").lower().split()
    if "sliding" in attrs or "sliding" in words:
        return "slide"
    for word in reversed(words):  # the head noun decides, then its owner: "fridge drawer"
        if word in SLIDING_THINGS:
            return "slide"
        if word in HINGED_THINGS:
            return "hinge"
    return None


def is_fragment(doc) -> bool:
    """True for a verbless piece of speech that still names something ("the juice.")."""
    has_verb = any(t.pos_ in ("VERB", "AUX") for t in doc)
    has_noun = any(t.pos_ in ("NOUN", "PROPN") for t in doc)
    return has_noun and not has_verb


def _decide(scores: dict[str, float], allowed: frozenset[str], prior: dict[str, float],
            temper: float) -> tuple[str, float]:
    """Best task under recognizer probability x sequence prior, and its posterior."""
    posterior = {}
    for label, p in scores.items():
        if label == NONE:
            weight = 1.0
        elif label in allowed:
            weight = prior.get(label, 1.0)
        else:
            weight = FORBIDDEN_WEIGHT
        posterior[label] = (max(p, 1e-9) ** temper) * weight
    total = sum(posterior.values())
    best = max(posterior, key=posterior.__getitem__)
    return best, posterior[best] / total


def _threshold(recognizer, abstain_below: float | None) -> float:
    """The recognizer's own threshold, else the caller's, else the built-in default."""
    if getattr(recognizer, "abstain_below", None) is not None:
        return recognizer.abstain_below
    return abstain_below if abstain_below is not None else LanguageSettings().abstain_below


def recognize_sequence(
    texts: Sequence[str],
    recognizer: TaskRecognizer | None = None,
    fixed: Mapping[int, str] | None = None,
    abstain_below: float | None = None,
) -> SequenceResult:
    """Recognize a demonstration's instructions in order, applying the GMR sequence rules.

    `fixed`: step position -> the task the user set for it ("step 2 is grasping"). Such a step
    keeps its task (decided by "user"), and the sequence, its warnings included, follows it.
    `abstain_below`: the command's `language.abstain_below` (None: the recognizer's own, which
    `recognizer_for(settings)` sets; else the built-in default).
    """
    recognizer = recognizer or default_recognizer()
    texts = list(texts)
    classified = recognizer.classify(texts)
    docs = list(get_nlp().pipe(texts))
    threshold = _threshold(recognizer, abstain_below)

    steps: list[Recognition] = []
    warnings: list[SequenceWarning] = []
    roles: list[str | None] = []
    holding = False
    held: tuple[str | None, str | None] = (None, None)
    last: tuple[str | None, str | None] = (None, None)
    previous = "start"
    grasped_at: int | None = None
    any_grasp = False

    steps_in = zip(texts, classified, docs, strict=True)
    for index, (text, (task, conf, scores), doc) in enumerate(steps_in):
        obj, attr = object_from_doc(doc, last[0])  # a pronoun becomes the last named object
        if obj is not None and obj == last[0] and attr is None:
            attr = last[1]
        decided_by = "text"
        by_user = fixed is not None and index in fixed
        if by_user:
            task, conf, decided_by = fixed[index], 1.0, "user"
        allowed = HOLDING_TASKS if holding else EMPTY_HAND_TASKS
        prior = TRANSITIONS.get(previous, {})

        fragment = is_fragment(doc) and conf < CLEAR_CONFIDENCE
        forbidden_but_unsure = (
            task not in (UNKNOWN, NONE) and task not in allowed and conf < CLEAR_CONFIDENCE
        )
        if not by_user and (task == UNKNOWN or fragment or forbidden_but_unsure):
            best, posterior = _decide(scores, allowed, prior, FRAGMENT_TEMPER if fragment else 1.0)
            if posterior >= threshold and best != NONE:
                task, conf, decided_by = best, posterior, "context"

        # open/close: the object decides between sliding and hinge
        if task in _OPEN_CLOSE and not by_user:
            kind_obj, kind_attr = (obj, attr) if obj else held
            kind = object_kind(kind_obj, kind_attr)
            if kind is not None:
                wanted = _BY_KIND[(_OPEN_CLOSE[task], kind)]
                if wanted != task:
                    task, decided_by = wanted, "context"
                    conf = max(conf, float(scores.get(wanted, 0.0)))

        if task == GRASP and obj is None:
            obj, attr = last  # "move your hand to the cup" ... "grasp": the cup

        role: str | None = None
        carries_unheld = False
        if task == MOVE:
            role = "carry" if holding else ("retreat" if previous == RELEASE else "approach")
            words = {t.text.lower() for t in doc}
            if not holding and obj is not None and not words & HAND_MOTION_WORDS:
                role, carries_unheld = "carry", True  # "bring the spam" with an empty hand
        elif holding and task not in (NONE, UNKNOWN, GRASP) and obj is None:
            obj, attr = held  # "lift it" / "pick up." act on what the hand holds

        # grammar checks
        if task not in (NONE, UNKNOWN):
            name = TASK_NAMES.get(task, task)
            if not holding and (task not in EMPTY_HAND_TASKS or carries_unheld):
                when = "before any grasp" if not any_grasp else "after the release"
                warnings.append(SequenceWarning(
                    index, f"{name} ({text.strip()!r}) comes {when}: the hand holds nothing"))
            if holding and task == GRASP:
                what = held[0] or "something"
                warnings.append(SequenceWarning(
                    index, f"grasping while the hand still holds {what} "
                           f"(grasped at step {(grasped_at or 0) + 1}, no release since)"))
        elif task == UNKNOWN:
            warnings.append(SequenceWarning(index, f"{text.strip()!r} was not recognized"))

        steps.append(Recognition(text, task, round(float(conf), 6), scores, obj, attr, decided_by))
        roles.append(role)

        # state update
        if obj is not None:
            last = (obj, attr)
        step_role = TASKS[task].role if task in TASKS else None
        if step_role == "grasp":
            holding, held, grasped_at, any_grasp = True, (obj, attr), index, True
            previous = task
        elif step_role == "release":
            holding, previous = False, task
        elif step_role == "move":
            holding = holding or carries_unheld  # carrying implies the grasp nobody said
            previous = "carry" if holding else "approach"
        elif step_role in ("pick", "place"):
            previous = task
            holding = True  # a pick or place implies the grasp someone forgot to say
        elif step_role is not None:
            previous, holding = "manipulation", True

    if holding:
        what = held[0] or "the object"
        warnings.append(SequenceWarning(
            len(steps) - 1, f"the demonstration ends while the hand still holds {what}: "
                            "no release"))
    return SequenceResult(steps, warnings, roles)


def operations(labels: Sequence[str]) -> list[list[int]]:
    """Group step positions into grasp-manipulation-release operations.

    An operation runs from the approach before a GRASP to the retreat after its RELEASE: a
    second GRASP while the operation already has one starts the next operation, and after a
    RELEASE anything but a retreat (PTG12) does.
    """
    groups: list[list[int]] = []
    current: list[int] = []
    released = False
    for i, label in enumerate(labels):
        if label == GRASP and any(labels[j] == GRASP for j in current):
            groups.append(current)
            current = []
            released = False
        elif released and label != MOVE:
            groups.append(current)
            current = []
            released = False
        current.append(i)
        if label == RELEASE:
            released = True
    if current:
        groups.append(current)
    return groups
