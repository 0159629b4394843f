"""Grasp type from hand landmarks, with the object's prior (synthetic hands and a real grasp)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ites_agent.perception import grasp as G
from ites_agent.taskmodel import GRASP_TYPES


def _jitter(rng, a: G.HandAngles, deg: float = 6.0) -> G.HandAngles:
    fingers = tuple(tuple(v + rng.normal(0, deg) for v in f) for f in a.fingers)
    return dataclasses.replace(
        a, fingers=fingers, spread=a.spread + rng.normal(0, deg / 2),
        thumb_yaw=a.thumb_yaw + rng.normal(0, deg), thumb_pitch=a.thumb_pitch + rng.normal(0, deg),
        thumb_mcp=a.thumb_mcp + rng.normal(0, deg), thumb_ip=a.thumb_ip + rng.normal(0, deg))


def test_there_are_the_twelve_types_with_families():
    assert set(G.PROTOTYPES) == set(GRASP_TYPES)
    est = G.classify_landmarks(G.synthesize_hand(G.PROTOTYPES["Tripod"]))
    assert est.family == GRASP_TYPES[est.type]
    assert set(est.scores) == set(GRASP_TYPES)
    assert sum(est.scores.values()) == pytest.approx(1.0)


def test_noisy_prototype_hands_are_recognised():
    rng = np.random.default_rng(12)
    right = total = 0
    for name, angles in G.PROTOTYPES.items():
        for _ in range(8):
            pts = G.synthesize_hand(_jitter(rng, angles)) + rng.normal(0, 0.002, (21, 3))
            right += G.classify_landmarks(pts).type == name
            total += 1
    assert right / total >= 0.8


def test_features_ignore_position_rotation_size_and_side():
    pts = G.synthesize_hand(G.PROTOTYPES["MediumWrap"])
    theta = np.radians(70)
    c, s = np.cos(theta), np.sin(theta)
    rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    moved = 1.3 * pts @ rot.T + [0.2, -0.1, 0.5]
    mirrored = pts * [-1, 1, 1]  # a left hand
    np.testing.assert_allclose(G.hand_features(moved), G.hand_features(pts), atol=1e-6)
    np.testing.assert_allclose(G.hand_features(mirrored), G.hand_features(pts), atol=1e-6)


def test_the_object_prior_settles_an_ambiguous_hand():
    a, b = G.PROTOTYPES["MediumWrap"], G.PROTOTYPES["Tripod"]
    mid = G.HandAngles(
        fingers=tuple(tuple((x + y) / 2 for x, y in zip(fa, fb))
                      for fa, fb in zip(a.fingers, b.fingers)),
        spread=0.0, thumb_yaw=(a.thumb_yaw + b.thumb_yaw) / 2,
        thumb_pitch=(a.thumb_pitch + b.thumb_pitch) / 2, thumb_mcp=(a.thumb_mcp + b.thumb_mcp) / 2,
        thumb_ip=(a.thumb_ip + b.thumb_ip) / 2)
    pts = G.synthesize_hand(mid)
    with_mug = G.classify_landmarks(pts, "the red mug")
    with_pen = G.classify_landmarks(pts, "a pen")
    assert with_mug.type == "MediumWrap" and with_mug.prior_word == "mug"
    assert with_pen.type == "Tripod" and with_pen.family == "Precision"
    assert G.object_prior("cups")[1] == "cup"
    prior, word = G.object_prior("gizmo")
    assert word is None and len(set(prior.values())) == 1


def test_curled_fingers_with_the_thumb_away_are_a_hook():
    hook = G.HandAngles(((15, 95, 60),) * 4, 0, 70, 5, 0, 0)
    est = G.classify_landmarks(G.synthesize_hand(hook))
    assert est.family == "Hook"
    assert G.classify_landmarks(G.synthesize_hand(G.PROTOTYPES["MediumWrap"])).family == "Power"


def test_real_can_grasp_is_a_power_wrap(demos_dir):
    from ites_agent.media import read_frames
    from ites_agent.perception.hands import default_hand_detector

    frame = read_frames(demos_dir / "place.webm", [320])[320]
    hands = default_hand_detector().detect(np.ascontiguousarray(frame[:, :, ::-1]))
    assert hands, "the grasping hand is in view at frame 320 of place"
    est = G.classify_grasp(hands[0], "spam")
    assert est.family == "Power"
    assert est.type in {"MediumWrap", "LargeDiameter", "PowerSphere"}
    assert 0.0 < est.confidence <= 1.0
    assert est.extra()["object_prior"] == "spam"
