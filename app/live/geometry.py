"""Meshes and true-scale positions of the 3D view (metres; +z up, the coil face at z = 0)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def torus(R: float, r: float, nu: int = 48, nv: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and triangle faces of a torus around the z axis (major radius R, tube radius r)."""
    u = np.linspace(0, 2 * np.pi, nu, endpoint=False)
    v = np.linspace(0, 2 * np.pi, nv, endpoint=False)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    x = (R + r * np.cos(vv)) * np.cos(uu)
    y = (R + r * np.cos(vv)) * np.sin(uu)
    z = r * np.sin(vv)
    verts = np.stack([x, y, z], axis=-1).reshape(-1, 3).astype(np.float32)
    faces = []
    for i in range(nu):
        for j in range(nv):
            a = i * nv + j
            b = ((i + 1) % nu) * nv + j
            c = ((i + 1) % nu) * nv + (j + 1) % nv
            d = i * nv + (j + 1) % nv
            faces += [(a, b, c), (a, c, d)]
    return verts, np.asarray(faces, dtype=np.uint32)


@dataclass
class Layout:
    """Where things are drawn for one plant: positions are the simulation's, in metres."""

    radius: float  #: sphere radius [m]
    face: float  #: simulation coordinate of the coil face
    center_offset: float  #: sphere centre below the face = (x - face) + center_offset
    x_max: float  #: end of travel (simulation coordinate)
    x_e: float | None  #: design equilibrium (simulation coordinate)
    coil_radius: float
    coil_height: float
    core_radius: float
    unit_scale: float = 1000.0  #: metres -> mm for readouts and plots
    position_unit: str = "mm"

    def depth(self, x: float) -> float:
        """Depth of the sphere centre below the coil face [m] for simulation position x."""
        return (x - self.face) + self.center_offset


def layout_for(cfg, design: dict | None = None) -> Layout:
    plant = cfg.plant
    x_e = None
    if design:
        x_e = ((design.get("gains") or {}).get("inner_spec") or {}).get("x_e")
    if plant.model == "pabst":
        # x is the distance of the sphere centre from the coil face (contact at x = D/2)
        r = plant.D / 2
        return Layout(radius=r, face=0.0, center_offset=0.0, x_max=plant.x_max, x_e=x_e or None,
                      coil_radius=0.018, coil_height=0.045, core_radius=0.007)
    if plant.model == "specht":
        r = 0.0127
        return Layout(radius=r, face=plant.x_min, center_offset=r, x_max=plant.x_max, x_e=x_e,
                      coil_radius=0.035, coil_height=0.08, core_radius=0.012)
    r = 0.0127
    y_e = getattr(plant, "y0", None)
    return Layout(radius=r, face=plant.y_min, center_offset=r, x_max=plant.y_max, x_e=x_e or y_e,
                  coil_radius=0.035, coil_height=0.08, core_radius=0.012)
