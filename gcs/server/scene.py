"""The viser 3D scene: a display sink updated from the station at a fixed rate.

viser runs its own thread and loop, bound to 127.0.0.1 on a port of its own that is never
given to browsers: they reach it only through the station's authenticated ``/viser`` proxy
(``gcs.server.viser_proxy``). The share button is hidden and share requests are refused at
the proxy.

Contents (ENU metres, z up): every path (a line drawn ±``LINE_HALF_M`` from its origin, an
ellipse as a closed polyline), the ±A envelope along each path at its drone's current
amplitude, the drones as **one** batched mesh node (a dart pointing along the course), trails
in frozen chunks plus one open chunk (only the open chunk is re-sent), the communication graph
between drones coloured by the ground monitor's edge error, and labels for the drones listed
in the GUI (all by default up to 20 drones), a ground grid under them; the camera follows the
formation (``gcs.server.camera``). Nodes are created once and then updated by
property; envelopes are re-sent only when the amplitude moved by 0.25 m. Ellipse envelopes are
the ellipses with semi-axes ± A, an approximation of the true offset curves.

Editing: a transform gizmo on each path's origin (line) or centre (ellipse), yaw only;
releasing it proposes a revision (that path moved and turned), shown in the GUI panel with
Apply / Discard, and applied through the same ``FormationManager.apply`` as the API. The GUI
panel also edits the consensus slope and k_e. viser's callbacks run on its own threads: work
is handed to the app's loop with ``run_coroutine_threadsafe``.
"""

from __future__ import annotations

import asyncio
import math

import numpy as np

from gcs.core.geometry import path_points
from gcs.server.camera import Follow
from gcs.server.deps import view
from gcs.server.palette import drone_hex, drone_rgb, error_colour
from guidance.pathset import LineSpec
from wire.loop import ticks

TRAIL_EVERY_S = 2.0
ENVELOPE_STEP_M = 0.25  # re-send a drone's envelope when its amplitude moved this much
LABEL_EVERY_FRAMES = 5  # label positions at a fifth of the frame rate
MAX_DEFAULT_LABELS = 20  # label every drone by default only up to this many
CHUNK_POINTS = 30
MAX_CHUNKS = 30  # per drone: 30 min of trail at one point every 2 s
DART_SCALE = 4.0  # a 5 m dart x 4: visible at formation scale

DART_V = np.array([[3.0, 0, 0], [-2.0, 2.5, 0], [-1.2, 0, 0.4], [-2.0, -2.5, 0]], np.float32)
DART_F = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 1], [1, 3, 2]], np.uint32)


def _yaw_wxyz(theta: float) -> tuple[float, float, float, float]:
    return (math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2))


def segments(poly: np.ndarray) -> np.ndarray:
    return np.stack([poly[:-1], poly[1:]], axis=1)


class Scene:
    def __init__(self, app_state, loop: asyncio.AbstractEventLoop) -> None:
        from gcs.server.viser_proxy import guarded_viser

        self.app_state, self.loop = app_state, loop
        self.server, self.secret = guarded_viser(host="127.0.0.1", port=0,
                                                 label="formation-gcs", verbose=False)
        self.server.gui.configure_theme(show_share_button=False)
        self._frame_camera(view(app_state).cfg)
        self.drones_node = None
        self.n_drones = 0
        self.trails: dict[int, dict] = {}
        self.proposal = None
        self.proposal_rev: int | str | None = None  # the revision the proposal edits
        self.paths_drawn: object = None
        self._label_nodes: dict[int, object] = {}
        self._env: dict[int, tuple] = {}  # sysid -> (handle, path spec, amplitude drawn)
        self._graph_node = None
        self.frame = 0
        self._shown: tuple = ()
        self._where = np.zeros((0, 3), np.float32)  # the drones drawn last [m]
        self._ids: list[int] = []  # their sysids, in that order
        self._order: list[int] = []  # the order the batched node was built in
        self._colours = np.zeros((0, 3), np.uint8)
        self._gui()
        self.follow = Follow(self.server)

    def _frame_camera(self, cfg) -> None:
        """Start the camera above and behind the paths' origins, looking along them."""
        pts = np.concatenate([path_points(d.path.spec())[:, :2] for d in cfg.drones])
        centre = np.array([np.median(pts[:, 0]), np.median(pts[:, 1])])
        span = float(np.ptp(pts[:, 1]) + 100.0)
        cam = self.server.initial_camera
        cam.look_at = (float(centre[0]) + 100.0, float(centre[1]), 0.0)
        cam.position = (float(centre[0]) - 0.8 * span, float(centre[1]) - 0.8 * span,
                        0.7 * span)
        cam.up = (0.0, 0.0, 1.0)

    @property
    def port(self) -> int:
        return self.server.get_port()

    # -- GUI -----------------------------------------------------------------------------
    def _gui(self) -> None:
        gui = self.server.gui
        g = view(self.app_state).cfg.gains
        many = len(view(self.app_state).cfg.drones) > MAX_DEFAULT_LABELS
        self.labels = gui.add_text("Labelled drones", initial_value="" if many else "all")
        self.slope = gui.add_number("Consensus slope [1/s]", g.consensus.slope_mps_per_m,
                                    min=0.001, max=10.0, step=0.001)
        self.k_e = gui.add_number("k_e [1/s]", g.k_e_per_s, min=0.001, max=10.0, step=0.01)
        self._panel = (self._revision(), self._gain_values())  # what the fields were set from
        self.apply_gains_btn = apply_gains = gui.add_button("Apply gains")
        self.proposal_md = gui.add_markdown("No proposal. Drag a path's gizmo to propose one.")
        self.apply_btn = gui.add_button("Apply proposal", disabled=True)
        self.discard_btn = gui.add_button("Discard proposal", disabled=True)
        self.result_md = gui.add_markdown("")
        ids = [d.id for d in view(self.app_state).cfg.drones]
        self.legend = gui.add_html("<div style='font-size:12px'>" + " ".join(
            f"<span style='white-space:nowrap'><span style='display:inline-block;width:9px;"
            f"height:9px;background:{drone_hex(i)}'></span> {i}</span>" for i in ids)
            + "</div>")  # the dashboard's colours, drone by drone
        apply_gains.on_click(lambda _: self._propose_gains())
        self.apply_btn.on_click(lambda _: self._submit(self.proposal) if self.proposal else None)
        self.discard_btn.on_click(lambda _: self._set_proposal(None))

    def _revision(self) -> int | str:
        manager = getattr(self.app_state, "manager", None)
        return manager.revision if manager is not None else 0

    def _gain_values(self) -> tuple[float, float]:
        g = view(self.app_state).cfg.gains
        return (g.consensus.slope_mps_per_m, g.k_e_per_s)

    def _follow_revision(self) -> None:
        """Fields that still show the revision they were filled from follow a new one (an
        edit made elsewhere); fields the operator has changed are left as they are: their
        apply is refused, being based on the older revision."""
        rev = self._revision()
        if rev == self._panel[0]:
            return
        if (float(self.slope.value), float(self.k_e.value)) == self._panel[1]:
            self.slope.value, self.k_e.value = self._gain_values()
            self._panel = (rev, self._gain_values())

    def _propose_gains(self) -> None:
        """Validate -> diff -> confirm, as the dashboard: the diff is shown as a proposal,
        applied only by "Apply proposal", and only onto the revision it was made on."""
        from gcs.core.formation_ops import diff

        try:
            cfg = self._gains_config()
        except ValueError as exc:
            self.result_md.content = f"**refused**: {exc}"
            return
        d = diff(view(self.app_state).cfg, cfg)
        if d.empty:
            self.result_md.content = "**nothing to apply**: these are the running gains"
            return
        lines = [f"- {k}: {old:g} → {new:g}" for k, (old, new) in d.gains.items()]
        self._set_proposal(cfg, f"Proposed on revision {self._panel[0]}:\n" + "\n".join(lines)
                           + "\n\nApply to send it to every drone.", base=self._panel[0])

    def _gains_config(self):
        from formation.config import parse_config

        data = view(self.app_state).cfg.model_dump()
        data["gains"]["consensus"]["slope_mps_per_m"] = float(self.slope.value)
        data["gains"]["k_e_per_s"] = float(self.k_e.value)
        return parse_config(data, "viser gains panel")

    def _set_proposal(self, cfg, text: str = "", base=None) -> None:
        """``base``: the revision the proposal edits (default: the running one)."""
        self.proposal = cfg
        self.proposal_rev = None if cfg is None else base if base is not None else \
            self._revision()
        self.proposal_md.content = text or "No proposal. Drag a path's gizmo to propose one."
        self.apply_btn.disabled = self.discard_btn.disabled = cfg is None

    def _submit(self, cfg) -> None:
        manager = self.app_state.manager
        if getattr(self.app_state, "player", None) is not None:
            self.result_md.content = "**refused**: a replay is shown; stop it to edit the " \
                "live formation"
            return

        async def go():
            try:
                base = self.proposal_rev if isinstance(self.proposal_rev, int) else None
                res = await manager.apply(cfg, "viser operator", base_revision=base)
                lines = [f"**{res['outcome']}**, revision {res['revision']}"] + [
                    f"- drone {k}: {v['state']} {v['reason']}" for k, v in res["drones"].items()]
                self.result_md.content = "\n".join(lines)
                if res["outcome"] == "applied":
                    self._set_proposal(None)
                    self.paths_drawn = None  # redraw paths and gizmos
            except ValueError as exc:
                self.result_md.content = f"**refused**: {exc}"
        asyncio.run_coroutine_threadsafe(go(), self.loop)

    def _on_gizmo(self, sysid: int, handle) -> None:
        from formation.config import parse_config

        data = view(self.app_state).cfg.model_dump()
        d = next(x for x in data["drones"] if x["id"] == sysid)
        w, _, _, z = handle.wxyz
        yaw = 2 * math.atan2(z, w)
        x, y = float(handle.position[0]), float(handle.position[1])
        p = d["path"]
        if p["type"] == "line":
            p["origin_m"], p["heading_rad"] = [x, y], yaw
        else:
            p["center_m"] = [x, y]
            if "rotation_rad" in p:
                p["rotation_rad"] = yaw
        try:
            cfg = parse_config(data, "viser gizmo")
        except ValueError as exc:
            self._set_proposal(None, f"**not valid**: {exc}")
            return
        self._set_proposal(cfg, f"Proposal: drone {sysid}'s path to ({x:.1f}, {y:.1f}) m, "
                           f"{math.degrees(yaw):.1f}°. Apply to send it to every drone.")

    # -- drawing -------------------------------------------------------------------------
    def _draw_paths(self, cfg) -> None:
        sc = self.server.scene
        for d in cfg.drones:
            spec = d.path.spec()
            sc.add_line_segments(f"/paths/{d.id}", segments(path_points(spec)),
                                 (60, 60, 60), thickness=2.0,
                                 thickness_units="screen")
            if isinstance(spec, LineSpec):
                pos, yaw = (spec.origin_x_m, spec.origin_y_m, 0.0), spec.heading_rad
            else:
                pos, yaw = (spec.center_x_m, spec.center_y_m, 0.0), spec.rotation_rad
            gizmo = sc.add_transform_controls(f"/gizmos/{d.id}", scale=15.0,
                                              active_axes=(True, True, False),
                                              disable_rotations=False, position=pos,
                                              wxyz=_yaw_wxyz(yaw))
            gizmo.on_update(lambda ev, i=d.id, h=gizmo: self._on_gizmo(i, h)
                            if getattr(ev, "phase", "end") == "end" else None)
        self.paths_drawn = cfg

    def update(self) -> None:
        """One frame from the station's state (called on the app loop, ~10 Hz)."""
        station = view(self.app_state)
        cfg, mon = station.cfg, station.monitor
        player = getattr(self.app_state, "player", None)
        shown = (id(station), player.epoch if player is not None else 0)
        self._follow_revision()
        with self.server.atomic():
            if shown != self._shown:  # live <-> replay, or a seek: the old trails are wrong
                self._reset_trails()
                self._shown = shown
            if self.paths_drawn is not cfg:
                self._draw_paths(cfg)
            tracks = [(i, t) for i, t in mon.tracks.items() if t.wall_s]
            if not tracks:
                return
            amp = {v.sysid: v.status.amplitude_m for v in station.vehicles.values()
                   if v.status is not None}
            specs = {d.id: d.path.spec() for d in cfg.drones}
            pos = np.array([[t.east_m, t.north_m, 0.0] for _, t in tracks], np.float32)
            wxyz = np.array([_yaw_wxyz(t.course_rad) for _, t in tracks], np.float32)
            self._ids = [i for i, _ in tracks]
            self._colours = np.array([drone_rgb(i) for i in self._ids], np.uint8)
            self._drones(pos, wxyz)
            for (i, t), p in zip(tracks, pos, strict=True):
                self._envelope(i, specs[i], float(amp.get(i, 0.0)))
                self._trail(i, t.t_s, p)
            where = {i: p for (i, _), p in zip(tracks, pos, strict=True)}
            self._graph(where, station.edges, mon.edge_error_m)
            self.frame += 1
            self._where = pos
            if self.frame % LABEL_EVERY_FRAMES == 0:
                self._labels(where)
                self.follow.update(pos)

    # Node handles are created once and then updated through their properties: creating a
    # node costs ~0.5 ms (viser builds its handle with type hints), an update a message.
    def _envelope(self, sysid: int, spec, a: float) -> None:
        old = self._env.get(sysid)
        if old is not None and old[1] == spec and abs(old[2] - a) < ENVELOPE_STEP_M:
            return
        env = np.concatenate([segments(path_points(spec, +a)), segments(path_points(spec, -a))])
        if old is not None and old[1] == spec:
            old[0].points = env.astype(np.float32)
            self._env[sysid] = (old[0], spec, a)
        else:
            h = self.server.scene.add_line_segments(f"/envelope/{sysid}", env, (120, 170, 255),
                                                    thickness=1.0, thickness_units="screen")
            self._env[sysid] = (h, spec, a)

    def _graph(self, where: dict, edges: list, errors: dict) -> None:
        edges = [(a, b) for a, b in edges if a in where and b in where]
        if not edges:
            return
        pts = np.array([[where[a], where[b]] for a, b in edges], np.float32)
        cols = np.array([[error_colour(errors.get((a, b)))] * 2 for a, b in edges], np.uint8)
        if self._graph_node is not None and len(self._graph_node.points) == len(edges):
            self._graph_node.points, self._graph_node.colors = pts, cols
        else:
            self._graph_node = self.server.scene.add_line_segments(
                "/graph", pts, cols, thickness=3.0, thickness_units="screen")

    def _drones(self, pos: np.ndarray, wxyz: np.ndarray) -> None:
        if self.drones_node is None or self.n_drones != len(pos) or self._order != self._ids:
            if self.drones_node is not None:
                self.drones_node.remove()
            self.drones_node = self.server.scene.add_batched_meshes_simple(
                "/drones", DART_V, DART_F, batched_wxyzs=wxyz, batched_positions=pos,
                batched_scales=np.full(len(pos), DART_SCALE, np.float32),
                batched_colors=self._colours, lod="off")
            self.n_drones, self._order = len(pos), list(self._ids)
        else:
            self.drones_node.batched_positions = pos
            self.drones_node.batched_wxyzs = wxyz

    def _reset_trails(self) -> None:
        for tr in self.trails.values():
            for h in tr["frozen"]:
                h.remove()
            if tr.get("open_node") is not None:
                tr["open_node"].remove()
        self.trails.clear()

    def _trail(self, sysid: int, t_s: float, p: np.ndarray) -> None:
        tr = self.trails.setdefault(sysid, {"open": [], "frozen": [], "last_t": -1e9, "k": 0})
        if t_s - tr["last_t"] < TRAIL_EVERY_S and t_s >= tr["last_t"]:
            return
        tr["last_t"] = t_s
        tr["open"].append(p.copy())
        sc = self.server.scene
        if len(tr["open"]) >= 2:
            tr["open_node"] = sc.add_line_segments(
                f"/trails/{sysid}/open", segments(np.array(tr["open"])), drone_rgb(sysid),
                thickness=1.5, thickness_units="screen")
        if len(tr["open"]) >= CHUNK_POINTS:  # freeze: a new node that is never re-sent
            tr["k"] += 1
            name = f"/trails/{sysid}/chunk{tr['k']}"
            tr["frozen"].append(sc.add_line_segments(name, segments(np.array(tr["open"])),
                                                     drone_rgb(sysid), thickness=1.5,
                                                     thickness_units="screen"))
            tr["open"] = [tr["open"][-1]]
            while len(tr["frozen"]) > MAX_CHUNKS:
                tr["frozen"].pop(0).remove()

    def _labels(self, where: dict) -> None:
        text = str(self.labels.value).strip().lower()
        wanted = set(where) if text == "all" else {
            int(x) for x in text.replace(",", " ").split() if x.isdigit()}
        sc = self.server.scene
        for i, p in where.items():
            above = tuple(float(v) for v in p + np.array([0.0, 0.0, 4.0]))
            if i in wanted and i in self._label_nodes:
                self._label_nodes[i].position = above
            elif i in wanted:
                self._label_nodes[i] = sc.add_label(f"/labels/{i}", f"drone {i}",
                                                    position=above)
            elif i in self._label_nodes:
                self._label_nodes.pop(i).remove()

    def stats(self) -> dict:
        return {"drones": self.n_drones, "clients": len(self.server.get_clients()),
                "trail_chunks": sum(len(t["frozen"]) for t in self.trails.values()),
                "following": bool(self.follow.on.value),
                "in_view": self.follow.in_view(self._where)}  # per viewer, drones it sees

    def stop(self) -> None:
        self.server.stop()


async def run_scene(scene: Scene, hz: float, stop: asyncio.Event) -> None:
    async for _ in ticks(hz, stop):
        scene.update()

