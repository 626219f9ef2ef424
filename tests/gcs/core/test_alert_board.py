"""Alerts worth reading: a flag that flickers with the oscillation is shown once, held, and
cleared once it is really gone; errors are shown and cleared at once."""

from gcs.core.alerts import CLEAR_AFTER_S, RAISE_AFTER_S, AlertBoard


def _alert(kind, sysid, severity="warning", text=None):
    return {"kind": kind, "severity": severity, "sysid": sysid, "text": text or f"{kind} {sysid}"}


def test_a_flickering_flag_is_raised_once_not_25_times():
    board, raised, cleared = AlertBoard(), [], []
    t = 0.0
    while t < 108.0:  # outside Omega_b 0.6 s of every 2 s (a drone oscillating at its edge)
        # until 20 s, then outside for 20 s, then blips 5 s apart
        blip = (t % 2.0) < 0.6 if t < 20 else (t % 5.0) < 0.6
        raw = [_alert("outside_omega_b", 4)] if blip or 20 <= t < 40 else []
        r, c = board.update(raw, t)
        raised += r
        cleared += c
        t = round(t + 0.2, 6)  # the relay rounds, 5 Hz
    # the short blips never show; the 20 s outside shows once, RAISE_AFTER_S late; once shown
    # it stays up through gaps shorter than CLEAR_AFTER_S and clears after a longer one
    assert len(raised) == 1 and len(cleared) == 1
    assert raised[0]["since_s"] == 20.0 + RAISE_AFTER_S and raised[0]["times"] == 1
    assert board.shown() == []


def test_errors_pass_at_once_and_the_board_counts_and_orders():
    board = AlertBoard()
    r, _ = board.update([_alert("amplitude_cap", 2, "info"), _alert("lost", 3, "error")], 0.0)
    assert [a["kind"] for a in r] == ["lost"]  # the debounced one waits
    r, c = board.update([_alert("amplitude_cap", 2, "info")], 0.2)
    assert r == [] and [a["kind"] for a in c] == ["lost"]  # an error clears at once
    board.update([_alert("amplitude_cap", 2, "info"), _alert("lost", 3, "error")], 2.2)
    shown = board.shown()
    assert [(a["kind"], a["times"]) for a in shown] == [("lost", 2), ("amplitude_cap", 1)]
    # a condition that comes back before CLEAR_AFTER_S is the same alert, not a new one
    board.update([_alert("lost", 3, "error")], 2.4)
    board.update([_alert("amplitude_cap", 2, "info", "cap again"), _alert("lost", 3, "error")],
                 2.4 + CLEAR_AFTER_S - 0.2)
    cap = next(a for a in board.shown() if a["kind"] == "amplitude_cap")
    assert cap["times"] == 1 and cap["text"] == "cap again" and cap["since_s"] == 2.2
