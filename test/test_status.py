"""Typed servo state: holds keep their kind through text, and Status survives its JSON."""

import pickle

from modal_servo.core.runtime.status import MOVING, HoldReason, Holding, Mode, Status


def test_a_hold_is_its_text_and_knows_its_kind():
    held = Holding(HoldReason.GATED, "point count jumped from ~161 to 216")
    assert held == "gated: point count jumped from ~161 to 216" and held.startswith("gated")
    assert held.reason is HoldReason.GATED and held.detail.startswith("point count")
    assert Holding.parse(str(held)).reason is HoldReason.GATED
    assert Holding.parse("converged").reason is HoldReason.CONVERGED
    assert Holding.parse("").reason is HoldReason.NONE and not MOVING
    assert Holding.parse("something an older bag said").reason is HoldReason.OTHER
    assert pickle.loads(pickle.dumps(held)).reason is HoldReason.GATED


def test_status_survives_its_json_and_feeds_diagnostics():
    held = Holding(HoldReason.STALE_POSE, "0.31 s > safety.pose_timeout")
    status = Status(Mode.RUNNING, str(held),
                    HoldReason.STALE_POSE, True, 42, 1, 140.5, [1, 2], [0, 0], [0.0] * 6,
                    {"e_s_norm": 0.5, "s": [1.0, 2.0]})
    back = Status.from_json(status.to_json())
    assert back == status
    ok, message, values = back.diagnostics()
    assert not ok and message.startswith("pose stale") and values["hold"] == "STALE_POSE"
    assert "s" not in values  # arrays stay out of /diagnostics
    old = Status.from_json('{"mode": "converged", "holding": "converged", "tick": 3}')
    # a status without 'hold' (older bags)
    assert old.converged and old.hold is HoldReason.CONVERGED
