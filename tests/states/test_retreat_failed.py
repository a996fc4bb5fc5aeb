"""A failed giver retreat: the shaft is handed over, but the open hand did not get clear.

The giver's machine ends in ``retreat_failed`` (its edges are driven in test_transitions);
the judge reports that final as its own outcome, never as ``success``, and a physical fault
of the exchange (a drop) still takes precedence.
"""

from __future__ import annotations

from types import SimpleNamespace

from fsm_handover.scenarios.shaft_r2r.judge import OUTCOMES, judge


class JudgedFields(SimpleNamespace):
    """The monitor's judged fields, with its derived ``fell``."""

    @property
    def fell(self) -> bool:
        return self.dropped or self.in_free_fall


def handed_over() -> SimpleNamespace:
    """The truth of a completed exchange (the monitor's judged fields): lifted, released
    while the receiver held it, the receiver holds it off the table, the giver does not."""
    return JudgedFields(lifted=True, t_lift_s=4.0, t_giver_released_s=12.0,
                           released_while_receiver_held=True, receiver_holds=True,
                           giver_holds=False, shaft_on_env=False, dropped=False, in_free_fall=False,
                           t_drop_s=None, tug_of_war=False, collisions=[])


def test_retreat_failed_is_its_own_outcome():
    assert "retreat_failed" in OUTCOMES
    done = {"giver": "done", "receiver": "done"}
    assert judge(handed_over(), done, timed_out=False) == "success"
    stuck = {"giver": "retreat_failed", "receiver": "done"}
    assert judge(handed_over(), stuck, timed_out=False) == "retreat_failed"
    # also when the episode ran out while the receiver was still pulling away
    assert judge(handed_over(), {"giver": "retreat_failed", "receiver": None},
                 timed_out=True) == "retreat_failed"


def test_a_drop_outranks_a_failed_retreat():
    m = handed_over()
    m.dropped, m.t_drop_s, m.receiver_holds = True, 13.0, False
    assert judge(m, {"giver": "retreat_failed", "receiver": "object_lost"},
                 timed_out=False) == "drop"


def test_a_handover_the_receiver_did_not_confirm_is_its_own_outcome():
    """In truth the shaft is the receiver's and the giver let go, but the receiver's machine
    ended in giver_kept: `handover_unconfirmed`, not a bare `failed`; without the shaft in
    the receiver's hand the same finals are `failed`."""
    assert "handover_unconfirmed" in OUTCOMES
    finals = {"giver": "done", "receiver": "giver_kept"}
    assert judge(handed_over(), finals, timed_out=False) == "handover_unconfirmed"
    m = handed_over()
    m.receiver_holds = False
    assert judge(m, finals, timed_out=False) == "failed"
