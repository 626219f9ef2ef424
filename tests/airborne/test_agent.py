"""The airborne agent, fed only relayed values, against the batch simulator and faults."""


import numpy as np
import pytest

from airborne.agent import FormationAgent
from formation.config import load_config
from guidance.pathset import LineSpec
from sim.simulator import Simulation
from tests import CONFIGS
from wire import formation_dialect as mavlink
from wire.messages import Assignment, Flags, NeighborState


def _relay(status, ids, j, i, held_ms=0):
    return NeighborState.relaying(status[j], ids[i], ids[j], held_ms)


def fly_distributed(name, seed, duration_s, relay_every=1, delay_ticks=0, cut=None, loss=0.0,
                    wire=False):
    """Agents + the batch plant; every ``relay_every`` ticks the 'station' forwards each
    neighbour's status, delivered ``delay_ticks`` later with held_ms = that delay, a share
    ``loss`` of them dropped, packed into MAVLink bytes and parsed back if ``wire``. ``name``:
    a config file, or a config. The meeting law's agents get the batch's speed curves."""
    cfg = load_config(CONFIGS / name) if isinstance(name, str) else name
    sim = Simulation(cfg, seed)  # for the plant and the seeded initial poses only
    plant, dt, ids = sim.plant, sim.dt, cfg.ids
    curves = None
    if sim.needs_curves:
        sim.calibrate()
        curves = sim.guidance.law.curves
    edges = cfg.edge_indices()
    nbrs = {i: tuple(sorted({b for a, b in edges if a == i} | {a for a, b in edges if b == i}))
            for i in range(len(ids))}
    agents = [FormationAgent(d.id, sim.gains, d.path.spec(), tuple(ids[j] for j in nbrs[i]),
                             dt_hint_s=dt,
                             curves=None if curves is None else (curves[0][:, i], curves[1][:, i]))
              for i, d in enumerate(cfg.drones)]
    rng = np.random.default_rng(seed)
    codec = (mavlink.MAVLink(None), mavlink.MAVLink(None)) if wire else None
    queue, gaps = [], []
    for k in range(round(duration_s / dt) + 1):
        t = k * dt
        vx, vy = plant.velocity()
        omega = np.array([a.step(t, dt, plant.px[i], plant.py[i], vx[i], vy[i])
                          for i, a in enumerate(agents)])
        status = [a.status(round(t * 1000)) for a in agents]
        if k % relay_every == 0:
            for i in range(len(ids)):
                for j in nbrs[i]:
                    if (cut is None or j != cut[0] or t < cut[1]) and not rng.random() < loss:
                        msg = _relay(status, ids, j, i, int(delay_ticks * dt * 1000))
                        if codec:
                            packed = msg.to_message().pack(codec[0])
                            msg = NeighborState.from_message(codec[1].decode(bytearray(packed)))
                        queue.append((k + delay_ticks, i, msg))
        due = [q for q in queue if q[0] <= k + 1]
        queue = [q for q in queue if q[0] > k + 1]
        for _, i, msg in due:
            agents[i].on_neighbour(msg, t + dt)
        xb = np.array([s.x_bar_m for s in status])
        gaps.append(max(abs(xb[a] - xb[b]) for a, b in edges))
        plant.step(omega, dt)
    gaps = np.array(gaps)
    above = np.flatnonzero(gaps >= 1.0)
    conv = None if above.size and above[-1] == gaps.size - 1 else (above[-1] + 1) * dt
    return conv, agents, gaps


@pytest.mark.parametrize("seed", [0, 3])
def test_distributed_agents_match_the_batch_simulator(seed):
    batch = Simulation(load_config(CONFIGS / "default_8.yaml"), seed).run(90.0, log_every=1)
    conv, _, _ = fly_distributed("default_8.yaml", seed, 90.0)
    assert conv is not None
    assert conv == pytest.approx(batch.converged_at(), rel=0.05)


def test_relay_at_5_hz_with_200_ms_delay_still_converges():
    batch = Simulation(load_config(CONFIGS / "default_8.yaml"), 1).run(120.0, log_every=1)
    conv, _, _ = fly_distributed("default_8.yaml", 1, 120.0, relay_every=20, delay_ticks=20)
    assert conv is not None and conv < 1.3 * batch.converged_at()


def test_a_silent_neighbour_goes_stale_and_all_stale_holds_amplitude():
    # drone 1 has one neighbour (2); cut 2's relay at 20 s
    _, agents, _ = fly_distributed("default_8.yaml", 0, 25.0, cut=(1, 20.0))
    a1 = agents[0]
    assert a1.stale == (2,)
    st = a1.status(25000)
    assert st.flags & Flags.STALE_NEIGHBOUR and st.flags & Flags.ALL_STALE
    held = a1.guidance.x_bar_dot_d.copy()
    a1.step(25.01, 0.01, 1000.0, 0.0, 8.0, 0.0)
    assert np.array_equal(a1.guidance.x_bar_dot_d, held)


def _agent():
    cfg = load_config(CONFIGS / "delta_3.yaml")
    return FormationAgent(2, cfg.gains.gains(), cfg.drones[1].path.spec(), (1, 3), revision=4)


def test_values_not_for_us_or_older_are_dropped():
    a = _agent()
    ns = NeighborState(2, 1, 4, 5000, 0, 10.0, 8.0)
    assert a.on_neighbour(ns, 1.0)
    assert not a.on_neighbour(NeighborState(2, 1, 4, 4000, 0, 99.0, 8.0), 1.1)  # older
    assert not a.on_neighbour(NeighborState(5, 1, 4, 6000, 0, 10.0, 8.0), 1.1)  # not for us
    assert not a.on_neighbour(NeighborState(2, 7, 4, 6000, 0, 10.0, 8.0), 1.1)  # not a nbr
    assert a.heard[1].state.x_bar_m == 10.0


def test_neighbour_values_are_extrapolated_by_hold_and_age():
    a = _agent()
    a.on_neighbour(NeighborState(2, 1, 4, 5000, 100, 10.0, 8.0), now_s=3.0)
    nb, fresh = a._neighbour_values(now_s=3.2)
    assert fresh and nb.x_bar[0] == pytest.approx(10.0 + 8.0 * 0.3)


def test_assignments_apply_whole_or_not_at_all():
    a = _agent()
    old_guidance = a.guidance
    ack = a.on_assignment(Assignment(2, 3, LineSpec(0, 50, 0), (1,)), 255)
    assert ack.result == "old_revision" and a.guidance is old_guidance and a.revision == 4
    ack = a.on_assignment(Assignment(2, 5, LineSpec(0, 50, 0.1), (3,)), 255)
    assert ack.result == "accepted" and ack.revision == 5
    assert a.neighbours == (3,) and a.path == LineSpec(0, 50, 0.1) and a.revision == 5
    assert a.guidance is not old_guidance


def test_the_meeting_law_needs_the_drones_speed_curve_and_is_refused_whole_without_it():
    # the plan asks each drone for an achieved speed, which only its curve turns into a model
    # speed: an agent without one neither starts on the meeting law nor switches to it, and
    # keeps flying what it had; with one it switches in flight, the curve in place
    cfg = load_config(CONFIGS / "wind_mismatch_8.yaml")
    line = LineSpec(0.0, 0.0, 0.0)
    agent = FormationAgent(1, cfg.gains.gains(), line, (2,))
    reason = agent.set_param("FORM_LAW", 2.0)
    assert reason is not None and "speed curve" in reason and "drone 1" in reason
    assert agent.gains.consensus_law == "rearmost"
    assert agent.guidance.law.name == "rearmost"
    meeting = type(cfg.gains.gains())(**dict(vars(cfg.gains.gains()), consensus_law="meeting"))
    with pytest.raises(ValueError, match=r"meeting.*speed curve"):
        FormationAgent(1, meeting, line, (2,))
    curve = (np.linspace(2.0, 8.0, 5), np.linspace(4.0, 8.5, 5))
    agent = FormationAgent(1, cfg.gains.gains(), line, (2,), curves=curve)
    assert agent.set_param("FORM_LAW", 2.0) is None
    model, achieved = agent.guidance.law.curves
    assert np.array_equal(achieved[:, 0], curve[1]) and model.shape == (5, 1)


def test_the_meeting_law_relayed_at_5_hz_200_ms_late_with_loss_flies_like_the_batch():
    # the relay line (20 % loss, 200 ms delay) for the law that meets its batch line:
    # the plan's twelve estimates go through MAVLink bytes (float32, positions relative to
    # x_bar) and each copy is advanced by its age. wind_mismatch_8, seed 8: 71.7 s in the batch
    cfg, seed, duration_s = load_config(CONFIGS / "wind_mismatch_8_meeting.yaml"), 8, 110.0
    batch = Simulation(cfg, seed).run(duration_s, log_every=1)
    conv, agents, gaps = fly_distributed(cfg, seed, duration_s, relay_every=20, delay_ticks=20,
                                         loss=0.2, wire=True)
    assert all(a.heard[n].state.plan for a in agents for n in a.neighbours)
    assert conv is not None
    assert conv == pytest.approx(batch.converged_at(), rel=0.15)
    dt = cfg.sim.dt_s
    rms = float(np.sqrt(np.mean(gaps[round(conv / dt):] ** 2)))
    after = batch.max_gap_m[batch.gap_t_s > batch.converged_at()]
    assert rms < 1.15 * float(np.sqrt(np.mean(after ** 2)))
