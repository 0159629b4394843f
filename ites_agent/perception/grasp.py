"""Grasp type: one of the reference's 12 types (and its family) from the hand's landmarks.

How: the 21 metric landmarks of the grasping hand (MediaPipe's hand world landmarks, in the
grasp segment's last frame) are turned into pose features that do not depend on the hand's
position, rotation, size or side: the flexion of every finger joint, the thumb's bend, the
thumb tip's distance to each fingertip and to the index knuckle, the fingers' spread. Each grasp
type has a prototype hand, built by a small kinematic hand model from joint angles that describe
the grasp (after Feix et al.'s taxonomy, which the reference's 12 types come from); the
features of the observed hand are compared with the prototypes' (a Gaussian likelihood per
type). The object named in the instruction gives a prior (Wake et al.'s idea that the object's
affordance narrows the grasp: a mug is wrapped, a pen held in a tripod); the posterior's best
type is the answer and its probability the confidence.

Family: each type maps to Power or Precision (`taskmodel.GRASP_TYPES`); a hand whose fingers
are curled while the thumb stays away from them is reported in the Hook family (carrying a bag,
pulling a handle), with the nearest of the 12 types still given.

This is a model built by hand, not trained on labelled grasps (none are available offline), so
its confidence is a relative figure: trust the family more than the exact type.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from ites_agent.perception.hands import FINGERS, Hand
from ites_agent.taskmodel import GRASP_TYPES

# ---------------------------------------------------------------------------------------------
# a kinematic hand (metres; x toward the thumb side, y from the wrist to the fingers, z palmar)

_MCP = {0: (0.022, 0.088), 1: (0.002, 0.092), 2: (-0.017, 0.087), 3: (-0.033, 0.077)}
_LENGTHS = {0: (0.040, 0.024, 0.020), 1: (0.045, 0.028, 0.021), 2: (0.042, 0.026, 0.021),
            3: (0.032, 0.019, 0.019)}
_FAN = {0: 6.0, 1: 0.0, 2: -6.0, 3: -12.0}
_THUMB_CMC = np.array([0.022, 0.022, 0.0])
_THUMB_LENGTHS = (0.040, 0.032, 0.027)


@dataclass(frozen=True)
class HandAngles:
    """Joint angles in degrees describing a hand posture."""

    fingers: tuple[tuple[float, float, float], ...]
    """(MCP, PIP, DIP) flexion of index, middle, ring, little finger."""
    spread: float = 0.0
    """Extra abduction between neighbouring fingers."""
    thumb_yaw: float = 45.0
    """Thumb metacarpal's angle from the index side, in the palm's plane."""
    thumb_pitch: float = 30.0
    """Thumb metacarpal's lift out of the palm's plane (palmar abduction)."""
    thumb_mcp: float = 10.0
    thumb_ip: float = 10.0


def synthesize_hand(angles: HandAngles) -> np.ndarray:
    """21 landmarks (MediaPipe order, metres) of a hand in the posture `angles`."""
    pts = np.zeros((21, 3))
    z = np.array([0.0, 0.0, 1.0])
    for k, (lo, *_) in enumerate(FINGERS):
        a = np.radians(_FAN[k] + angles.spread * (1.5 - k))
        base = np.array([np.sin(a), np.cos(a), 0.0])
        p = np.array([_MCP[k][0], _MCP[k][1], 0.0])
        pts[lo] = p
        phi = 0.0
        for j, (flex, length) in enumerate(zip(angles.fingers[k], _LENGTHS[k])):
            phi += np.radians(flex)
            p = p + length * (np.cos(phi) * base + np.sin(phi) * z)
            pts[lo + 1 + j] = p
    y, pch = np.radians(angles.thumb_yaw), np.radians(angles.thumb_pitch)
    d = np.cos(pch) * np.array([np.sin(y), np.cos(y), 0.0]) + np.sin(pch) * z
    w = np.array([-1.0, 0.0, 0.6])
    w = w - (w @ d) * d
    w /= np.linalg.norm(w)
    pts[1] = _THUMB_CMC
    pts[2] = pts[1] + _THUMB_LENGTHS[0] * d
    m, ip = np.radians(angles.thumb_mcp), np.radians(angles.thumb_mcp + angles.thumb_ip)
    pts[3] = pts[2] + _THUMB_LENGTHS[1] * (np.cos(m) * d + np.sin(m) * w)
    pts[4] = pts[3] + _THUMB_LENGTHS[2] * (np.cos(ip) * d + np.sin(ip) * w)
    return pts


# ---------------------------------------------------------------------------------------------
# features


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    den = np.linalg.norm(a) * np.linalg.norm(b)
    return float(np.degrees(np.arccos(np.clip(a @ b / den, -1.0, 1.0)))) if den > 0 else 0.0


FEATURE_NAMES: tuple[str, ...] = tuple(
    [f"{f}_{j}" for f in ("index", "middle", "ring", "little") for j in ("mcp", "pip", "dip")]
    + ["thumb_mcp", "thumb_ip", "tip_index", "tip_middle", "tip_ring", "tip_little",
       "thumb_to_index_knuckle", "spread"]
)
#: How much a feature may differ from a prototype and still look alike (degrees or palm lengths).
_SCALES = np.array([22.0] * 12 + [20.0, 20.0] + [0.25] * 4 + [0.25, 12.0])


def hand_features(landmarks: np.ndarray) -> np.ndarray:
    """Pose features of 21 3D landmarks (see FEATURE_NAMES); invariant to rigid motion and size."""
    p = np.asarray(landmarks, dtype=float)
    palm = np.linalg.norm(p[9] - p[0]) or 1.0
    feats: list[float] = []
    for lo, a, b, tip in FINGERS:
        bones = [p[lo] - p[0], p[a] - p[lo], p[b] - p[a], p[tip] - p[b]]
        feats += [_angle(bones[i], bones[i + 1]) for i in range(3)]
    t = [p[2] - p[1], p[3] - p[2], p[4] - p[3]]
    feats += [_angle(t[0], t[1]), _angle(t[1], t[2])]
    feats += [float(np.linalg.norm(p[4] - p[k])) / palm for k in (8, 12, 16, 20)]
    feats.append(float(np.linalg.norm(p[4] - p[5])) / palm)
    feats.append(_angle(p[6] - p[5], p[18] - p[17]))
    return np.array(feats)


# ---------------------------------------------------------------------------------------------
# prototypes of the 12 types

_CURLED = (60.0, 90.0, 50.0)
PROTOTYPES: dict[str, HandAngles] = {
    "LargeDiameter": HandAngles(((25, 25, 15),) * 4, 2, 35, 65, 5, 5),
    "MediumWrap": HandAngles(((50, 65, 35),) * 4, 0, 25, 45, 25, 20),
    "PowerSphere": HandAngles(((35, 40, 25),) * 4, 12, 50, 60, 15, 15),
    "PowerDisk": HandAngles(((25, 20, 10),) * 4, 18, 70, 35, 5, 5),
    "PrecisionSphere": HandAngles(((30, 30, 20),) * 4, 14, 45, 70, 25, 20),
    # the pad-opposition types' thumb and finger angles were solved so that the thumb tip meets
    # the index tip (2-finger) or the index and middle tips (3-finger, tripod)
    "Prismatic_2-finger": HandAngles(((63, 49, 24),) + (_CURLED,) * 3, 0, 24, 40, 23, 23),
    "Prismatic_3-finger": HandAngles(((61, 52, 22), (64, 55, 19)) + (_CURLED,) * 2, 0, 7, 46,
                                     12, 17),
    "Prismatic_4-finger": HandAngles(((50, 15, 5),) * 4, 0, 20, 65, 20, 10),
    "Sphere_4-finger": HandAngles(((40, 45, 30),) * 4, 10, 35, 65, 30, 20),
    "Tripod": HandAngles(((64, 56, 22), (59, 58, 25), (70, 95, 45), (75, 95, 45)), 0, 15, 43,
                         21, 22),
    "AdductedThumb": HandAngles(((55, 75, 40),) * 4, 0, 5, 0, 0, 0),
    "ExtensionType": HandAngles(((30, 5, 5),) * 4, 0, 75, 25, 5, 5),
}
_PROTO_FEATURES = {name: hand_features(synthesize_hand(a)) for name, a in PROTOTYPES.items()}

# ---------------------------------------------------------------------------------------------
# object prior

#: Object words -> the grasp types people use for them (weights, normalised later). Words are
#: matched on the object phrase's words, singular or plural.
_PRIORS: list[tuple[tuple[str, ...], dict[str, float]]] = [
    (("can", "spam", "juice", "bottle", "cup", "mug", "glass", "jar", "tumbler", "flask",
      "thermos", "soda", "coke", "drink", "carton", "tube", "spray"),
     {"MediumWrap": 4, "LargeDiameter": 3, "Prismatic_4-finger": 1, "PowerSphere": 0.5}),
    (("pen", "pencil", "marker", "chopstick", "chopsticks", "brush", "toothbrush", "straw",
      "needle", "stick"),
     {"Tripod": 4, "Prismatic_2-finger": 2, "Prismatic_3-finger": 2, "AdductedThumb": 0.5}),
    (("spoon", "fork", "knife", "spatula", "ladle", "screwdriver", "hammer", "handle", "pan",
      "kettle", "pot", "racket", "broom"),
     {"MediumWrap": 3, "AdductedThumb": 2, "Tripod": 1, "Prismatic_3-finger": 1}),
    (("ball", "apple", "orange", "lemon", "fruit", "onion", "tomato", "potato", "egg", "bulb",
      "knob", "sponge"),
     {"PowerSphere": 3, "PrecisionSphere": 3, "Sphere_4-finger": 2, "Tripod": 0.5}),
    (("plate", "dish", "lid", "cap", "disk", "disc", "coaster", "cd", "frisbee"),
     {"PowerDisk": 3, "ExtensionType": 2, "PrecisionSphere": 1, "Prismatic_4-finger": 1}),
    (("book", "box", "tray", "board", "notebook", "laptop", "tablet", "phone", "remote",
      "package", "parcel", "cereal"),
     {"ExtensionType": 3, "Prismatic_4-finger": 2, "LargeDiameter": 1, "MediumWrap": 1}),
    (("card", "key", "coin", "paper", "sheet", "ticket", "note", "envelope", "sticker"),
     {"AdductedThumb": 3, "Prismatic_2-finger": 3, "Tripod": 1}),
    (("cloth", "towel", "rag", "napkin", "tissue", "bag", "shirt", "sock"),
     {"MediumWrap": 2, "Prismatic_4-finger": 2, "Prismatic_2-finger": 1, "PowerSphere": 1}),
    (("door", "drawer", "fridge", "refrigerator", "cabinet", "cupboard", "microwave", "oven"),
     {"MediumWrap": 3, "LargeDiameter": 2, "Prismatic_4-finger": 1}),
]
#: How much of the prior stays uniform, so an unusual grasp of a known object is still seen.
_PRIOR_FLOOR = 0.25


def object_prior(object_name: str | None) -> tuple[dict[str, float], str | None]:
    """(prior over the 12 types, the matched word) for an object phrase; uniform when unknown."""
    names = list(GRASP_TYPES)
    uniform = {n: 1.0 / len(names) for n in names}
    if not object_name:
        return uniform, None
    words = re.findall(r"[a-z]+", object_name.lower())
    for word in reversed(words):  # the head noun comes last ("the red juice box")
        for candidate in (word, word[:-1] if word.endswith("s") else word,
                          word[:-2] if word.endswith("es") else word):
            for keys, weights in _PRIORS:
                if candidate in keys:
                    total = sum(weights.values())
                    prior = {n: _PRIOR_FLOOR / len(names)
                             + (1 - _PRIOR_FLOOR) * weights.get(n, 0.0) / total for n in names}
                    return prior, candidate
    return uniform, None


# ---------------------------------------------------------------------------------------------
# classification


@dataclass(frozen=True)
class GraspEstimate:
    """The grasp type and how sure the estimate is."""

    type: str
    family: str
    confidence: float
    scores: dict[str, float] = field(default_factory=dict)
    """Posterior of every type."""
    prior_word: str | None = None
    """The word of the object name whose prior was used, if any."""

    def extra(self) -> dict:
        """What rides along with the parameter in the task model."""
        top = sorted(self.scores.items(), key=lambda kv: -kv[1])[:3]
        out = {"family": self.family, "confidence": round(self.confidence, 3),
               "alternatives": {k: round(v, 3) for k, v in top[1:]}}
        if self.prior_word:
            out["object_prior"] = self.prior_word
        return out


def is_hook(features: np.ndarray) -> bool:
    """Fingers curled (PIP flexed) while the thumb stays well away from every fingertip."""
    pip = features[[1, 4, 7, 10]]
    tips = features[14:18]
    return bool(np.mean(pip) > 55.0 and np.min(tips) > 0.9 and features[18] > 0.6)


def classify_landmarks(landmarks: np.ndarray, object_name: str | None = None,
                       temperature: float = 4.0) -> GraspEstimate:
    """The grasp type of a hand given as 21 metric landmarks.

    `temperature` widens the likelihood: the features are correlated (a curled finger bends at
    all three joints), so their squared distances are not independent evidence.
    """
    f = hand_features(landmarks)
    names = list(GRASP_TYPES)
    d2 = np.array([np.sum(((f - _PROTO_FEATURES[n]) / _SCALES) ** 2) for n in names])
    loglik = -0.5 * d2 / temperature
    prior, word = object_prior(object_name)
    logpost = loglik + np.log([prior[n] for n in names])
    post = np.exp(logpost - logpost.max())
    post /= post.sum()
    best = int(np.argmax(post))
    family = "Hook" if is_hook(f) else GRASP_TYPES[names[best]]
    return GraspEstimate(type=names[best], family=family, confidence=float(post[best]),
                         scores={n: float(p) for n, p in zip(names, post)}, prior_word=word)


def classify_grasp(hand: Hand, object_name: str | None = None) -> GraspEstimate:
    """The grasp type of a detected hand (its metric landmarks), with the object's prior."""
    return classify_landmarks(hand.world, object_name)
