"""The 3D scene: coil, sphere at true scale, reference and equilibrium rings, floor, ruler and camera.

Per frame it moves the sphere and the reference ring (a pose each, only when it moved); the camera's pose
for a wide or a narrow screen is a pure function (:func:`camera_pose`).
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from app.live.geometry import layout_for, torus
from app.live.panels.context import ViewContext, finite
from app.live.viser_compat import set_position

STEEL = (170, 176, 186)
COPPER = (196, 112, 52)
CORE = (90, 94, 104)
RED = (220, 40, 40)
GREEN = (30, 160, 70)
# The plots go under the controls (one column) when, docked to the right, they leave the 3D view
# narrower than half its height: the worksheet's lab beside the text at 1366x768 (847 px wide) left
# it 121 px and the plots 389 px; a phone (its first canvas taller than wide) keeps viser's own sheet.
STACK_BELOW_ASPECT = 0.5


def camera_pose(span: float, mid: float, coil_radius: float, narrow: bool) -> tuple[tuple, tuple]:
    """(position, look_at) of the camera: from the side, the whole travel in view.

    On a screen taller than wide (a phone: viser's panel covers the right two thirds of its lower 60 %)
    the camera looks lower, so the coil and the first ~30 mm, where the sphere floats, sit in the upper
    part, and to the right of the scene (side), so the scale beside the path stays left of the panel down
    to the floor (it covered 30-80 mm on a phone before)."""
    down, dist, side = (0.2 * span, 1.4, 1.3 * coil_radius) if narrow else (0.0, 1.05, 0.0)
    return ((span * dist, span * 0.3 * dist / 1.05 + side, mid - down + span * 0.1), (0.0, side, mid - down))


class ScenePanel:
    def __init__(self, ctx: ViewContext):
        self.ctx = ctx
        self.narrow: bool | None = None  # the screen is taller than wide (a phone); None until its camera reports
        self.last_x = self.last_xr = math.nan

    def forget(self) -> None:
        self.last_x = self.last_xr = math.nan  # new scene: send the positions again

    def build(self, stack: Callable[[], bool], on_stack: Callable[[], None]) -> None:
        """``stack()``: is the plots panel already under the controls; ``on_stack`` puts it there."""
        ctx = self.ctx
        s = ctx.client.scene
        cfg = ctx.session.cfg
        lay = layout_for(cfg, ctx.session.design)
        self.layout = lay
        # coil: iron core and windings (stacked torus turns) above the face z = 0
        h, Rc, rc = lay.coil_height, lay.coil_radius, lay.core_radius
        s.add_cylinder("/coil/core", radius=rc, height=h * 1.1, color=CORE, position=(0, 0, h * 0.55))
        turns = 9
        tube = (Rc - rc) / 4.5
        vt, ft = torus((Rc + rc) / 2, tube, nu=40, nv=12)
        for k in range(turns):
            z = h * (k + 0.5) / turns
            s.add_mesh_simple(f"/coil/turn{k}", vt, ft, color=COPPER, position=(0, 0, z), flat_shading=False)
        s.add_label("/coil/label", ctx.L("coil"), position=(Rc * 1.2, 0, h * 0.8), font_screen_scale=0.9)
        # sphere at true scale
        x0 = finite(ctx.session.readout().get("x"), cfg.initial.x if hasattr(cfg, "initial") else lay.x_max / 2)
        self.sphere = s.add_icosphere("/sphere", radius=lay.radius, color=STEEL, subdivisions=3,
                                      position=(0, 0, -lay.depth(x0)))
        # reference and equilibrium markers: thin rings around the sphere's path
        vr, fr = torus(lay.radius * 2.2, lay.radius * 0.12, nu=40, nv=8)
        self.ref = s.add_mesh_simple("/markers/reference", vr, fr, color=RED,
                                     position=(0, 0, -lay.depth(finite(cfg.reference.mean, x0))))
        # shown once the design (computed off the frame loop) gives the equilibrium x_e
        ve, fe = torus(lay.radius * 2.6, lay.radius * 0.08, nu=40, nv=8)
        self.eq = s.add_mesh_simple("/markers/equilibrium", ve, fe, color=GREEN, visible=lay.x_e is not None,
                                    position=(0, 0, -lay.depth(lay.x_e if lay.x_e is not None else lay.face)))
        self.eq_label = s.add_label("/markers/equilibrium/label", ctx.L("eq_marker"),
                                    position=(lay.radius * 2.8, 0, 0), font_screen_scale=0.8,
                                    visible=lay.x_e is not None)
        s.add_label("/markers/reference/label", ctx.L("ref_marker"), position=(-lay.radius * 2.4, 0, 0),
                    anchor="top-right", font_screen_scale=0.8)
        # floor (end of travel)
        depth_max = lay.depth(lay.x_max) + lay.radius
        s.add_box("/floor", color=(205, 205, 205), dimensions=(Rc * 2.4, Rc * 2.4, 0.001),
                  position=(0, 0, -depth_max - 0.0005))
        # distance scale: a ruler beside the path, ticks every 5 mm, labels every 10 mm
        yoff = -Rc * 1.25
        top, bottom = 0.0, -depth_max
        pts = [[[0, yoff, top], [0, yoff, bottom]]]
        step = 0.005 if depth_max <= 0.1 else 0.01  # minor ticks; a label every other tick
        n = int(math.floor((depth_max + 1e-9) / step))
        for k in range(n + 1):
            z = -k * step
            w = 0.004 if k % 2 == 0 else 0.002
            pts.append([[0, yoff, z], [0, yoff + w, z]])
            if k % 2 == 0:
                s.add_label(f"/scale/l{k}", f"{round(k * step * 1e3)} mm", position=(0, yoff - 0.001, z),
                            anchor="center-right", font_screen_scale=0.7)
        s.add_line_segments("/scale/ruler", np.asarray(pts, dtype=np.float32), colors=(60, 60, 60),
                            thickness=1.5, thickness_units="screen")
        # camera: from the side, the whole travel in view
        mid = -depth_max / 2 + h / 4
        span = depth_max + h
        cam = ctx.client.camera
        cam.near = 0.001
        cam.far = 10.0
        cam.up_direction = (0.0, 0.0, 1.0)

        def frame(narrow: bool) -> None:
            # position first: viser moves look_at along with it; then the point to look at
            cam.position, look_at = camera_pose(span, mid, Rc, narrow)
            cam.look_at = look_at
        frame(False)

        @cam.on_update
        def _(c) -> None:  # the client's aspect arrives with its first camera message
            if self.narrow is None and c.aspect:
                self.narrow = c.aspect < 0.8
                if self.narrow:
                    ctx.later(lambda: frame(True))
            elif self.narrow is False and not stack() and c.aspect and c.aspect < STACK_BELOW_ASPECT:
                ctx.later(on_stack)

    def show_equilibrium(self, x_e: float) -> None:
        self.layout.x_e = x_e
        self.eq.position = (0.0, 0.0, -self.layout.depth(x_e))
        self.eq.visible = self.eq_label.visible = True

    def push(self, last: dict, current_ref: bool) -> None:
        """The sphere and the reference ring where this frame's last row puts them (sent only if moved)."""
        lay = self.layout
        x = last.get("x", math.nan)
        if math.isfinite(x) and x != self.last_x:
            self.last_x = x
            set_position(self.sphere, (0.0, 0.0, -lay.depth(x)))
        xr = last.get("x_ref", math.nan)
        if math.isfinite(xr) and xr != self.last_xr and not current_ref:
            self.last_xr = xr
            set_position(self.ref, (0.0, 0.0, -lay.depth(xr)))
