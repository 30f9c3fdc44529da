"""3-D dancers with pyvista: stills, GIF and MP4 export (music muxed in), and a notebook player.

Everything here renders off-screen, so it works on a headless server, in CI and under nbval:

- :func:`check_rendering` finds out once, in a subprocess, whether off-screen OpenGL works
  (EGL or OSMesa). Without it vtk *segfaults* the whole kernel; we raise a ``RuntimeError``
  that says which system packages to install instead.
- :func:`dancer_mesh` turns one frame of SMPL-24 joints into capsules (bones) and spheres
  (joints) as one ``pyvista.PolyData``; :class:`DanceScene` keeps one ``Plotter`` with a
  floor grid, a shadow and a root trail and updates the dancer's points *in place* per frame
  (the pyvista animation idiom: ``Plotter(off_screen=True)`` -> update points -> render ->
  read pixels), which is what makes video export fast.
- :func:`render_frame`, :func:`render_still`, :func:`write_gif`, :func:`write_mp4` (frames
  piped to the ffmpeg that ships with ``imageio-ffmpeg``, music muxed in with the same
  binary; SPEC section 2 "GIF/MP4 (MP4 with the music muxed in)"). Outputs are written to a
  temporary file and renamed, so an error never leaves a half-written file.
- :class:`Player`: an ipywidgets app (play/pause, frame slider, a timeline with music beats
  and key motions, the music alongside) around a static image that re-renders when the
  slider moves; ``backend='trame'`` gives an interactive 3-D view in a live JupyterLab when
  trame is installed.

Coordinates are SPEC section 2's: metres, y-up; the SMPL body faces +z and its left is +x.
pyvista, vtk and ipywidgets are imported inside functions so ``import rdkit_dance`` stays light.
"""
from __future__ import annotations

import contextlib
import ctypes.util
import io
import os
import subprocess
import sys
import uuid
from collections import OrderedDict
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from .errors import RenderingUnavailable
from .motion import Dance, MotionError, validate_joints
from .skeleton import JOINT_NAMES, LEFT_RIGHT_PAIRS, NUM_JOINTS, PARENTS

__all__ = ["check_rendering", "rendering_available", "dancer_mesh", "floor_mesh",
           "frame_camera", "DanceScene", "render_frame", "render_still", "write_gif",
           "write_mp4", "Player", "RenderingUnavailable", "VIEWS"]


# ---------------------------------------------------------------------------------------------
# Headless rendering: probe once in a subprocess, because a missing EGL/OSMesa segfaults vtk.
# ---------------------------------------------------------------------------------------------


_INSTALL_HINT = ("install the system packages for headless OpenGL: on Debian/Ubuntu "
                 "`apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri` (EGL), or OSMesa "
                 "(`libosmesa6`), or run under an X display")

# Renders a lit sphere in a fresh interpreter; prints the render-window class on success.
_PROBE = r"""
import sys
import pyvista as pv
p = pv.Plotter(off_screen=True, window_size=(32, 32))
p.add_mesh(pv.Sphere(), color="white")
img = p.screenshot(return_img=True)
name = p.render_window.GetClassName()
p.close()
if img is None or img.std() == 0:
    sys.exit("rendered image is blank")
print(name)
"""

_probe_cache: dict[tuple, str | None] = {}


def _choose_gl_window() -> None:
    """Pick vtk's headless window class when there is no X display and the user did not.

    vtk >= 9.4 wheels choose X, EGL or OSMesa at run time and try X first; without a display
    that prints a warning on every plotter. Naming EGL (or OSMesa if only that exists)
    through ``VTK_DEFAULT_OPENGL_WINDOW`` skips the failed attempt.
    """
    if os.environ.get("VTK_DEFAULT_OPENGL_WINDOW") or os.environ.get("DISPLAY"):
        return
    if ctypes.util.find_library("EGL"):
        os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkEGLRenderWindow"
    elif ctypes.util.find_library("OSMesa"):
        os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkOSOpenGLRenderWindow"


def check_rendering(refresh: bool = False, timeout: float = 120.0) -> None:
    """Raise unless off-screen rendering with pyvista works here.

    The first call renders a sphere in a subprocess (about 2-3 s) and caches the answer for
    this process (per ``DISPLAY`` / ``VTK_DEFAULT_OPENGL_WINDOW`` setting), so a machine
    without EGL or OSMesa gets this error instead of a segmentation fault of the caller.

    Parameters
    ----------
    refresh : bool
        Probe again even if an answer is cached.
    timeout : float
        Seconds to wait for the probe.

    Raises
    ------
    RenderingUnavailable
        (a ``RuntimeError``) saying what failed and which packages to install.
    """
    _choose_gl_window()
    key = (os.environ.get("DISPLAY"), os.environ.get("VTK_DEFAULT_OPENGL_WINDOW"))
    if refresh or key not in _probe_cache:
        _probe_cache[key] = _probe(timeout)
    error = _probe_cache[key]
    if error is not None:
        raise RenderingUnavailable(error)


def rendering_available() -> bool:
    """``True`` if :func:`check_rendering` passes (never raises)."""
    try:
        check_rendering()
    except RenderingUnavailable:
        return False
    return True


def _probe(timeout: float) -> str | None:
    """Run the probe; ``None`` on success, else the error message."""
    env = dict(os.environ)
    env.setdefault("OMP_NUM_THREADS", "1")
    try:
        res = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True,
                             timeout=timeout, env=env)
    except subprocess.TimeoutExpired:
        return f"off-screen rendering probe hung (> {timeout:.0f} s); {_INSTALL_HINT}"
    if res.returncode == 0:
        return None
    if res.returncode < 0:
        how = f"crashed with signal {-res.returncode}"
        if -res.returncode == 11:
            how += " (segmentation fault: no usable EGL/OSMesa/X OpenGL)"
    else:
        how = f"failed (exit {res.returncode})"
    tail = " | ".join(line.strip() for line in (res.stderr or "").strip().splitlines()[-3:])
    return (f"off-screen rendering with pyvista/vtk is unavailable: a test render {how}"
            f"{': ' + tail if tail else ''}. To fix, {_INSTALL_HINT}.")


# ---------------------------------------------------------------------------------------------
# Input checks
# ---------------------------------------------------------------------------------------------

def _as_dance(dance: Any, fps: float | None = None, name: str = "dance") -> Dance:
    """A :class:`Dance` with validated SMPL-24 joints from a Dance or a (T, 24, 3) array."""
    if isinstance(dance, Dance):
        joints = validate_joints(dance.joints, NUM_JOINTS, name=dance.name or name)
        return dance if joints is dance.joints else dance.replace(joints=joints)
    joints = validate_joints(dance, NUM_JOINTS, name=name)
    return Dance(joints=joints, fps=fps or 60.0)


def _as_frame(joints_frame: Any, name: str = "joints_frame") -> np.ndarray:
    """One frame of SMPL-24 joints, float64 (24, 3)."""
    arr = np.asarray(joints_frame, dtype=np.float64)
    if arr.shape != (NUM_JOINTS, 3):
        raise MotionError(f"{name}: expected one frame of shape ({NUM_JOINTS}, 3), "
                          f"got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise MotionError(f"{name}: contains NaN/inf")
    return arr


def _check_size(size: Sequence[int], multiple: int = 1, name: str = "size") -> tuple[int, int]:
    """(width, height) in pixels, rounded to the nearest multiple of ``multiple``."""
    try:
        w, h = (int(round(float(v))) for v in size)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be (width, height) in pixels, got {size!r}") from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise ValueError(f"{name} must be between 16 and 8192 pixels per side, got {(w, h)}")
    if multiple > 1:
        w = max(multiple, int(round(w / multiple)) * multiple)
        h = max(multiple, int(round(h / multiple)) * multiple)
    return w, h


# ---------------------------------------------------------------------------------------------
# The dancer: capsules for bones and spheres for joints, one PolyData with fixed topology
# ---------------------------------------------------------------------------------------------

_LEFT = {left for left, _ in LEFT_RIGHT_PAIRS}
_RIGHT = {right for _, right in LEFT_RIGHT_PAIRS}

#: Soft colours (RGB 0-255): the dancer's left, right and centre, and the head.
COLORS = {"left": (95, 145, 220), "right": (232, 128, 102), "center": (205, 198, 188),
          "head": (226, 205, 180), "floor": (236, 235, 231), "grid": (196, 200, 206),
          "shadow": (206, 206, 206), "trail": (150, 120, 200),
          "background_top": (214, 226, 240), "background": (250, 250, 252)}

# Bone radius (metres) by the bone's child joint: thick torso, thinner limbs, so the capsule
# figure reads as a body at video sizes.
_BONE_RADIUS = {"hip": 0.055, "belly": 0.085, "spine": 0.09, "chest": 0.095, "knee": 0.062,
                "ankle": 0.048, "toes": 0.038, "neck": 0.048, "inshoulder": 0.058,
                "head": 0.045, "shoulder": 0.052, "elbow": 0.044, "wrist": 0.037,
                "hand": 0.032}
_HEAD_RADIUS = 0.1


def _side(k: int) -> str:
    return "left" if k in _LEFT else "right" if k in _RIGHT else "center"


def _bone_radius(k: int) -> float:
    name = JOINT_NAMES[k]
    return _BONE_RADIUS[name[1:] if k in _LEFT or k in _RIGHT else name]


class _Body:
    """Templates and per-frame vertex positions for the capsule dancer.

    Every bone is a unit open cylinder (``n_seg`` segments) scaled to (r, r, length) and
    rotated onto the bone; every joint a unit sphere scaled by the largest radius of its
    bones, which closes the cylinders into capsules. All in numpy, vectorised over bones, so a
    frame costs tens of microseconds and the vtk topology never changes.
    """

    def __init__(self, n_seg: int = 14, sphere_res: int = 12) -> None:
        import pyvista as pv

        self.bones = np.array([(PARENTS[k], k) for k in range(NUM_JOINTS) if PARENTS[k] >= 0])
        self.bone_r = np.array([_bone_radius(k) for _, k in self.bones])
        joint_r = np.zeros(NUM_JOINTS)
        for (a, b), r in zip(self.bones, self.bone_r):
            joint_r[a] = max(joint_r[a], r)
            joint_r[b] = max(joint_r[b], r)
        self.joint_r = joint_r
        self.head = JOINT_NAMES.index("head")
        self.neck = JOINT_NAMES.index("neck")

        # Cylinder template: two rings at z=0 and z=1 with radial normals.
        ang = np.linspace(0.0, 2 * np.pi, n_seg, endpoint=False)
        ring = np.stack([np.cos(ang), np.sin(ang), np.zeros(n_seg)], axis=1)
        self.cyl_pts = np.concatenate([ring, ring + [0.0, 0.0, 1.0]])          # (2n, 3)
        self.cyl_nrm = np.concatenate([ring, ring])
        i = np.arange(n_seg)
        j = (i + 1) % n_seg
        cyl_tris = np.concatenate([np.stack([i, j, j + n_seg], 1), np.stack([i, j + n_seg, i + n_seg], 1)])

        sphere = pv.Sphere(radius=1.0, theta_resolution=sphere_res, phi_resolution=sphere_res)
        sphere = sphere.triangulate().clean()
        self.sph_pts = np.asarray(sphere.points, dtype=np.float64)
        self.sph_nrm = self.sph_pts / np.linalg.norm(self.sph_pts, axis=1, keepdims=True)
        sph_tris = np.asarray(sphere.faces).reshape(-1, 4)[:, 1:]

        # One face array: bones first, then joint spheres, then the head.
        nb, nj = len(self.bones), NUM_JOINTS
        nc, ns = len(self.cyl_pts), len(self.sph_pts)
        tris = [cyl_tris + b * nc for b in range(nb)]
        tris += [sph_tris + nb * nc + s * ns for s in range(nj + 1)]
        tris = np.concatenate(tris)
        self.n_points = nb * nc + (nj + 1) * ns
        self.faces = np.hstack([np.full((len(tris), 1), 3), tris]).astype(np.int64).ravel()

        # Fixed per-vertex colours: left/right/centre by the bone's child joint, head skin tone.
        colors = [np.tile(COLORS[_side(k)], (nc, 1)) for _, k in self.bones]
        colors += [np.tile(COLORS[_side(k)], (ns, 1)) for k in range(nj)]
        colors.append(np.tile(COLORS["head"], (ns, 1)))
        self.colors = np.concatenate(colors).astype(np.uint8)

    def vertices(self, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vertex positions and normals, each (n_points, 3), for joints (24, 3)."""
        a = joints[self.bones[:, 0]]
        d = joints[self.bones[:, 1]] - a
        length = np.linalg.norm(d, axis=1)
        u = d / np.maximum(length, 1e-9)[:, None]
        u[length < 1e-9] = (0.0, 1.0, 0.0)
        # Orthonormal frame (e1, e2, u) per bone; the reference axis avoids being parallel to u.
        ref = np.where(np.abs(u[:, 1:2]) < 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
        e1 = np.cross(u, ref)
        e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
        e2 = np.cross(u, e1)
        R = np.stack([e1, e2, u], axis=2)                                        # (B, 3, 3)
        scale = np.stack([self.bone_r, self.bone_r, length], axis=1)             # (B, 3)
        cyl = a[:, None, :] + np.einsum("bij,bnj->bni", R, self.cyl_pts[None] * scale[:, None])
        cyl_n = np.einsum("bij,bnj->bni", R, np.broadcast_to(self.cyl_nrm, cyl.shape))

        head_dir = joints[self.head] - joints[self.neck]
        head_dir /= max(np.linalg.norm(head_dir), 1e-9)
        centres = np.concatenate([joints, (joints[self.head] + 0.07 * head_dir)[None]])
        radii = np.concatenate([self.joint_r, [_HEAD_RADIUS]])
        sph = centres[:, None, :] + radii[:, None, None] * self.sph_pts[None]
        sph_n = np.broadcast_to(self.sph_nrm, sph.shape)
        pts = np.concatenate([cyl.reshape(-1, 3), sph.reshape(-1, 3)])
        nrm = np.concatenate([cyl_n.reshape(-1, 3), sph_n.reshape(-1, 3)])
        return pts, nrm


_BODY: _Body | None = None


def _body() -> _Body:
    global _BODY
    if _BODY is None:
        _BODY = _Body()
    return _BODY


def dancer_mesh(joints_frame: np.ndarray):
    """The dancer of one frame as capsules (bones) and spheres (joints, a larger head).

    Parameters
    ----------
    joints_frame : np.ndarray [shape=(24, 3)]
        SMPL-24 joint positions, metres, y-up.

    Returns
    -------
    pyvista.PolyData
        Triangles with point arrays ``"Normals"`` (active normals) and ``"rgb"`` (uint8
        colours: the dancer's left blue, right coral, centre grey). The topology is the same
        for every frame, so a plotter can update ``points`` in place.
    """
    import pyvista as pv

    joints = _as_frame(joints_frame)
    body = _body()
    pts, nrm = body.vertices(joints)
    mesh = pv.PolyData(pts, body.faces)
    mesh.point_data["Normals"] = nrm
    mesh.point_data.active_normals_name = "Normals"
    mesh.point_data["rgb"] = body.colors
    return mesh


def floor_mesh(joints: np.ndarray, margin: float = 1.0, spacing: float = 0.5,
               height: float = 0.0):
    """A floor under a dance: a plane and grid lines covering its footprint.

    Parameters
    ----------
    joints : np.ndarray [shape=(T, 24, 3) or (24, 3)]
        The joints the floor must lie under (metres).
    margin : float
        Metres of floor around the footprint.
    spacing : float
        Grid spacing, metres; the extent is rounded out to whole cells.
    height : float
        y of the floor, metres.

    Returns
    -------
    plane, grid : pyvista.PolyData
        The plane (a quad) and the grid as line segments at ``height`` (+1 mm, so they draw
        on top).
    """
    import pyvista as pv

    j = np.asarray(joints, dtype=np.float64).reshape(-1, 3)
    lo = np.floor((j[:, [0, 2]].min(0) - margin) / spacing) * spacing
    hi = np.ceil((j[:, [0, 2]].max(0) + margin) / spacing) * spacing
    (x0, z0), (x1, z1) = lo, hi
    # One quad facing +y (built by hand: pv.Plane's i/j axes swap for this direction).
    quad = np.array([(x0, height, z0), (x0, height, z1), (x1, height, z1), (x1, height, z0)])
    plane = pv.PolyData(quad, faces=[4, 0, 1, 2, 3])
    plane.point_data["Normals"] = np.tile([0.0, 1.0, 0.0], (4, 1))
    xs = np.arange(x0, x1 + spacing / 2, spacing)
    zs = np.arange(z0, z1 + spacing / 2, spacing)
    y = height + 1e-3
    seg = [((x, y, z0), (x, y, z1)) for x in xs] + [((x0, y, z), (x1, y, z)) for z in zs]
    pts = np.array(seg, dtype=np.float64).reshape(-1, 3)
    n = len(seg)
    lines = np.hstack([np.full((n, 1), 2), np.arange(2 * n).reshape(n, 2)]).ravel()
    return plane, pv.PolyData(pts, lines=lines)


# ---------------------------------------------------------------------------------------------
# Camera
# ---------------------------------------------------------------------------------------------

#: Named views: (azimuth, elevation) in degrees. Azimuth 0 looks at the dancer's front (the
#: camera on +z); 90 is the dancer's left side (camera on +x).
VIEWS = {"front": (0.0, 8.0), "three_quarter": (35.0, 14.0), "side": (90.0, 8.0),
         "back": (180.0, 8.0), "top": (0.0, 80.0)}


def _view_vectors(view: str | tuple[float, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit vectors (to_camera, right, up) of a named or (azimuth, elevation) view."""
    if isinstance(view, str):
        if view not in VIEWS:
            raise ValueError(f"unknown view {view!r}; choose one of {', '.join(VIEWS)} or "
                             f"give (azimuth, elevation) in degrees")
        az, el = VIEWS[view]
    else:
        try:
            az, el = (float(v) for v in view)
        except (TypeError, ValueError):
            raise ValueError(f"view must be a name or (azimuth, elevation), got {view!r}") from None
    az, el = np.radians(az), np.radians(np.clip(el, -89.0, 89.0))
    back = np.array([np.sin(az) * np.cos(el), np.sin(el), np.cos(az) * np.cos(el)])
    right = np.cross([0.0, 1.0, 0.0], back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    return back, right, up


def frame_camera(points: np.ndarray, view: str | tuple[float, float] = "three_quarter",
                 size: tuple[int, int] = (640, 480), view_angle: float = 30.0,
                 margin: float = 1.08) -> list[tuple[float, float, float]]:
    """A camera that frames ``points`` tightly from a view direction.

    The focal point is the centre of the points' bounding box; the distance is the smallest
    at which every box corner lies inside the vertical field of view ``view_angle`` and the
    horizontal one it implies for the image aspect, times ``margin``.

    Parameters
    ----------
    points : np.ndarray [shape=(..., 3)]
        What must be visible (metres), e.g. a dance's joints with the floor under them.
    view : str or (azimuth, elevation)
        See :data:`VIEWS`.
    size : (width, height)
        Image size in pixels (only the aspect matters).
    view_angle : float
        Vertical field of view in degrees (vtk's default is 30).
    margin : float
        Extra room, a factor >= 1.

    Returns
    -------
    list of three (x, y, z)
        ``[position, focal_point, view_up]``, pyvista's ``camera_position``.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    lo, hi = pts.min(0), pts.max(0)
    centre = (lo + hi) / 2
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])]) - centre
    back, right, up = _view_vectors(view)
    tan_v = np.tan(np.radians(view_angle) / 2)
    tan_h = tan_v * size[0] / size[1]
    xr, yu, zf = corners @ right, corners @ up, corners @ back
    dist = max(np.max(zf + np.abs(xr) / tan_h), np.max(zf + np.abs(yu) / tan_v)) * margin
    dist = max(dist, 0.5)
    pos = centre + back * dist
    return [tuple(pos), tuple(centre), tuple(up)]


def _smooth_path(xz: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian-smoothed root path for a following camera (no jitter at every step).

    The ends are padded by point reflection (``2 x[0] - x[k]``), which keeps a steady walk
    steady up to the last frame; plain edge padding would make the camera lag behind a
    dancer who is still moving when the clip ends.
    """
    from scipy.ndimage import gaussian_filter1d

    n = len(xz)
    if n < 2:
        return xz.copy()
    pad = min(n - 1, int(4 * sigma) + 1)
    head = 2 * xz[0] - xz[pad:0:-1]
    tail = 2 * xz[-1] - xz[-2:-pad - 2:-1]
    ext = np.concatenate([head, xz, tail])
    return gaussian_filter1d(ext, sigma=sigma, axis=0, mode="nearest")[pad:pad + n]


# ---------------------------------------------------------------------------------------------
# The scene: one plotter, meshes updated in place
# ---------------------------------------------------------------------------------------------

class DanceScene:
    """One off-screen pyvista plotter showing a dance; :meth:`render` draws any frame.

    The dancer, its shadow and the root trail have fixed topology: moving to another frame
    only rewrites vertex positions (numpy, in place), so rendering a video costs one render
    and one pixel read per frame.

    Parameters
    ----------
    dance : Dance or np.ndarray [shape=(T, 24, 3)]
        The dance (arrays are taken as 60 fps).
    size : (width, height)
        Image size, pixels.
    view : str or (azimuth, elevation)
        Camera direction, see :data:`VIEWS`.
    follow : bool or None
        ``True``: the camera travels with the (smoothed) root and frames a 2 m box around
        the dancer. ``False``: one fixed camera frames the whole dance. ``None`` (default):
        follow only if the root travels more than 3 m across.
    floor, shadow, trail : bool
        Draw a floor grid; the dancer flattened onto the floor; the root's path so far.
    anti_aliasing : bool
        Multi-sample anti-aliasing. Smoother edges, but Mesa's software renderer (llvmpipe)
        takes 4-6x longer per frame with it, so video export and the player leave it off.
    plotter : pyvista.Plotter, optional
        Draw into this plotter (e.g. a trame notebook plotter) instead of a new off-screen one.

    Examples
    --------
    >>> with DanceScene(dance, size=(480, 360)) as scene:   # doctest: +SKIP
    ...     img = scene.render(120)                          # (360, 480, 3) uint8
    """

    def __init__(self, dance: Dance | np.ndarray, size: Sequence[int] = (640, 480),
                 view: str | tuple[float, float] = "three_quarter", follow: bool | None = None,
                 floor: bool = True, shadow: bool = True, trail: bool = False,
                 anti_aliasing: bool = False, plotter: Any = None) -> None:
        self.dance = _as_dance(dance)
        self.size = _check_size(size)
        self.view = view
        _view_vectors(view)  # validate early
        if plotter is None:
            check_rendering()
        import pyvista as pv

        joints = self.dance.joints.astype(np.float64)
        self._joints = joints
        span = float(np.max(np.ptp(joints[:, 0, [0, 2]], axis=0))) if len(joints) > 1 else 0.0
        self.follow = span > 3.0 if follow is None else bool(follow)
        self._floor_y = 0.0 if joints[..., 1].min() > -0.05 else float(joints[..., 1].min())

        self._own_plotter = plotter is None
        if plotter is None:
            plotter = pv.Plotter(off_screen=True, window_size=list(self.size))
        self.plotter = plotter
        self._closed = False
        try:
            self._build(joints, anti_aliasing, floor, shadow, trail)
        except BaseException:
            self.close()  # no plotter (and its GL context) left behind
            raise
        self.frame = -1
        self._rendered_once = False

    def _build(self, joints: np.ndarray, anti_aliasing: bool, floor: bool, shadow: bool,
               trail: bool) -> None:
        import pyvista as pv

        p = self.plotter
        T = len(joints)
        root_xz = joints[:, 0, [0, 2]]
        if anti_aliasing:
            p.enable_anti_aliasing("msaa")
        else:
            p.disable_anti_aliasing()
        p.set_background(np.array(COLORS["background"]) / 255,
                         top=np.array(COLORS["background_top"]) / 255)

        body = _body()
        self._body = body
        pts, nrm = body.vertices(joints[0])
        self.mesh = pv.PolyData(pts.copy(), body.faces)
        self.mesh.point_data["Normals"] = nrm
        self.mesh.point_data.active_normals_name = "Normals"
        self.mesh.point_data["rgb"] = body.colors
        actor = p.add_mesh(self.mesh, scalars="rgb", rgb=True, smooth_shading=False,
                           specular=0.25, specular_power=20, ambient=0.18, diffuse=0.85,
                           show_scalar_bar=False, name="dancer")
        actor.prop.interpolation = "gouraud"  # use our normals: smooth capsules

        if floor:
            if self.follow:  # floor all along the path, wide enough for the far side
                floor_pts = joints[:, 0:1]
                margin = 4.0
            else:
                floor_pts, margin = joints, 1.0
            plane, grid = floor_mesh(floor_pts, margin=margin, height=self._floor_y)
            # Unlit: a flat floor looks the same lit or not, and llvmpipe's lit shader on a
            # quad filling half the image costs ~20% of the frame.
            p.add_mesh(plane, color=np.array(COLORS["floor"]) / 255, lighting=False,
                       name="floor")
            p.add_mesh(grid, color=np.array(COLORS["grid"]) / 255, line_width=1,
                       lighting=False, name="grid")
        self.shadow = None
        if shadow:
            self.shadow = pv.PolyData(self._flatten(pts), body.faces)
            p.add_mesh(self.shadow, color=np.array(COLORS["shadow"]) / 255, lighting=False,
                       name="shadow")
        self.trail = None
        if trail and T > 1:
            tpts = np.repeat(self._trail_points()[:1], T, axis=0)
            self.trail = pv.lines_from_points(tpts)
            p.add_mesh(self.trail, color=np.array(COLORS["trail"]) / 255, line_width=3,
                       lighting=False, name="trail")

        if self.follow:
            self._path = _smooth_path(root_xz, sigma=0.5 * self.dance.fps)
            box = np.array([[-1.0, 0.0, -1.0], [1.0, 2.0, 1.0]])  # around the root, metres
            base = np.array([0.0, self._floor_y, 0.0]) + box
            self._follow_cam = frame_camera(base, self.view, self.size)
            self.camera_position = None  # moves every frame
        else:
            self._path = None
            # The fixed camera, pyvista's [position, focal_point, view_up].
            self.camera_position = frame_camera(
                np.concatenate([joints.reshape(-1, 3),
                                [[joints[..., 0].min(), self._floor_y, joints[..., 2].min()],
                                 [joints[..., 0].max(), self._floor_y, joints[..., 2].max()]]]),
                self.view, self.size)
            p.camera_position = self.camera_position

    # -- per frame ----------------------------------------------------------------------------
    def _flatten(self, pts: np.ndarray) -> np.ndarray:
        flat = pts.copy()
        flat[:, 1] = self._floor_y + 2e-3  # just above the grid
        return flat

    def _trail_points(self) -> np.ndarray:
        tp = self._joints[:, 0].copy()
        tp[:, 1] = self._floor_y + 3e-3
        return tp

    def update(self, frame: int) -> None:
        """Move the dancer (and shadow, trail, camera) to ``frame`` without rendering."""
        T = len(self._joints)
        if not -T <= frame < T:
            raise IndexError(f"frame {frame} out of range for a {T}-frame dance")
        frame = int(frame) % T
        pts, nrm = self._body.vertices(self._joints[frame])
        self.mesh.points[:] = pts
        self.mesh.point_data["Normals"][:] = nrm
        self.mesh.Modified()
        if self.shadow is not None:
            self.shadow.points[:] = self._flatten(pts)
            self.shadow.Modified()
        if self.trail is not None:
            tp = self._trail_points()
            tp[frame + 1:] = tp[frame]  # future points collapse onto the present one
            self.trail.points[:] = tp
            self.trail.Modified()
        if self._path is not None:
            pos, focal, up = (np.array(v) for v in self._follow_cam)
            shift = np.array([self._path[frame, 0], 0.0, self._path[frame, 1]])
            self.plotter.camera_position = [tuple(pos + shift), tuple(focal + shift), tuple(up)]
        self.frame = frame

    def render(self, frame: int) -> np.ndarray:
        """Image of ``frame``, shape (height, width, 3), uint8."""
        self.update(frame)
        return self.image()

    def image(self) -> np.ndarray:
        """Render and read the current picture, (height, width, 3) uint8."""
        from vtkmodules.util.numpy_support import vtk_to_numpy
        from vtkmodules.vtkCommonCore import vtkUnsignedCharArray

        if self._closed:
            raise RuntimeError("this DanceScene is closed")
        p = self.plotter
        if not self._rendered_once:
            # pyvista's first render sets up the window (lights, camera clipping); its
            # screenshot does that once for us.
            self._rendered_once = True
            return np.ascontiguousarray(p.screenshot(return_img=True)[..., :3])
        p.render()
        rw = p.render_window
        w, h = rw.GetSize()
        arr = vtkUnsignedCharArray()
        # Read the pixels just rendered (the front buffer after the swap) directly: pyvista's
        # screenshot goes through vtkWindowToImageFilter, which renders once more. Rows come
        # bottom-up, so flip.
        rw.GetPixelData(0, 0, w - 1, h - 1, 1, arr, 0)
        img = vtk_to_numpy(arr).reshape(h, w, 3)[::-1]
        return np.ascontiguousarray(img)

    def close(self) -> None:
        if not self._closed and self._own_plotter:
            self.plotter.close()
        self._closed = True

    def __enter__(self) -> "DanceScene":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


# ---------------------------------------------------------------------------------------------
# Stills
# ---------------------------------------------------------------------------------------------

def render_frame(joints_frame: np.ndarray, size: Sequence[int] = (640, 480),
                 camera: str | tuple[float, float] | list = "three_quarter",
                 floor: bool = True, shadow: bool = True,
                 anti_aliasing: bool = True) -> np.ndarray:
    """Render one pose off-screen.

    Parameters
    ----------
    joints_frame : np.ndarray [shape=(24, 3)]
        SMPL-24 joints, metres, y-up.
    size : (width, height)
        Pixels.
    camera : str, (azimuth, elevation) or pyvista camera position
        A view name from :data:`VIEWS`, angles in degrees, or ``[position, focal_point,
        view_up]``; views frame the pose tightly (:func:`frame_camera`).
    floor, shadow : bool
    anti_aliasing : bool
        Smooth edges (one frame, so on by default; see :class:`DanceScene`).

    Returns
    -------
    np.ndarray [shape=(height, width, 3)], uint8

    Raises
    ------
    MotionError
        Wrong shape or NaN joints.
    RenderingUnavailable
        No off-screen OpenGL (see :func:`check_rendering`).
    """
    joints = _as_frame(joints_frame)
    explicit = _is_camera_position(camera)
    with DanceScene(joints[None], size=size, view="front" if explicit else camera,
                    follow=False, floor=floor, shadow=shadow,
                    anti_aliasing=anti_aliasing) as scene:
        if explicit:
            scene.plotter.camera_position = [tuple(map(float, v)) for v in camera]
        return scene.render(0)


def _is_camera_position(camera: Any) -> bool:
    return (not isinstance(camera, str) and np.ndim(camera) == 2
            and np.shape(camera) == (3, 3))


def render_still(dance: Dance | np.ndarray, frame: int = 0, path: str | Path | None = None,
                 size: Sequence[int] = (640, 480), view: str | tuple[float, float] = "three_quarter",
                 follow: bool | None = None, trail: bool = True, shadow: bool = True,
                 anti_aliasing: bool = True) -> np.ndarray:
    """Render one frame of a dance with the dance's camera (framed for the whole dance).

    Parameters
    ----------
    dance : Dance or np.ndarray [shape=(T, 24, 3)]
    frame : int
        Frame index (negative counts from the end).
    path : str or Path, optional
        Also write the image here (PNG, JPEG ... by extension), atomically.
    size, view, follow, trail, shadow, anti_aliasing
        As in :class:`DanceScene` (anti-aliasing on by default for a still).

    Returns
    -------
    np.ndarray [shape=(height, width, 3)], uint8
    """
    d = _as_dance(dance)
    with DanceScene(d, size=size, view=view, follow=follow, trail=trail,
                    shadow=shadow, anti_aliasing=anti_aliasing) as scene:
        img = scene.render(frame)
    if path is not None:
        import imageio.v3 as iio

        with _atomic_path(path) as tmp:
            iio.imwrite(tmp, img)
    return img


# ---------------------------------------------------------------------------------------------
# GIF and MP4
# ---------------------------------------------------------------------------------------------

@contextlib.contextmanager
def _atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only on success."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path}: is a directory, expected an output file name")
    if not path.parent.exists():
        raise FileNotFoundError(f"{path}: folder {path.parent} does not exist")
    # A unique hidden name beside the target (same file system, so the rename is atomic);
    # the writer creates it with ordinary permissions.
    tmp = path.with_name(f".{path.stem}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _frame_indices(n_frames: int, fps_in: float, fps_out: float) -> np.ndarray:
    """Dance frame shown at each output frame k: the one nearest to time k / fps_out."""
    n_out = max(1, int(round(n_frames * fps_out / fps_in)))
    return np.clip(np.floor(np.arange(n_out) * fps_in / fps_out + 0.5).astype(int), 0,
                   n_frames - 1)


def _check_fps(fps: Any, name: str = "fps") -> float:
    try:
        fps = float(fps)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number of frames per second, got {fps!r}") from None
    if not (np.isfinite(fps) and 0 < fps <= 240):
        raise ValueError(f"{name} must be in (0, 240] frames per second, got {fps}")
    return fps


def _progress(it, total: int, enabled: bool, desc: str):
    if not enabled:
        return it
    from tqdm.auto import tqdm

    return tqdm(it, total=total, desc=desc, unit="frame", mininterval=1.0)


def write_gif(dance: Dance | np.ndarray, path: str | Path, size: Sequence[int] = (480, 360),
              fps: float = 15.0, every: int | None = None,
              view: str | tuple[float, float] = "three_quarter", follow: bool | None = None,
              trail: bool = True, shadow: bool = True, anti_aliasing: bool = False,
              progress: bool = False) -> Path:
    """Write the dance as a looping animated GIF.

    Parameters
    ----------
    dance : Dance or np.ndarray [shape=(T, 24, 3)]
    path : str or Path
        Output ``.gif``; written to a temporary file and renamed, so an error leaves nothing.
    size : (width, height)
        Pixels.
    fps : float
        GIF frame rate (browsers round frame delays to 10 ms).
    every : int, optional
        Show every ``every``-th dance frame; then the GIF plays at ``dance.fps / every``
        and ``fps`` is ignored. Default: derived from ``fps``.
    view, follow, trail, shadow, anti_aliasing
        As in :class:`DanceScene`.
    progress : bool
        Show a tqdm progress bar.

    Returns
    -------
    Path
        ``path``. The GIF has ``len(range(0, T, every))`` frames when ``every`` is given.
    """
    from PIL import Image

    d = _as_dance(dance)
    if every is not None:
        if int(every) != every or every < 1:
            raise ValueError(f"every must be a positive integer, got {every!r}")
        idx = np.arange(0, d.n_frames, int(every))
        fps = d.fps / int(every)
    else:
        fps = _check_fps(fps)
        idx = _frame_indices(d.n_frames, d.fps, fps)
    size = _check_size(size)
    path = Path(path)
    frames: list[Image.Image] = []
    palette = None
    with DanceScene(d, size=size, view=view, follow=follow, trail=trail,
                    shadow=shadow, anti_aliasing=anti_aliasing) as scene:
        for i in _progress(idx, len(idx), progress, "gif"):
            im = Image.fromarray(scene.render(int(i)))
            # One palette (from the first frame) for all frames: no colour flicker, and 1 byte
            # per pixel in memory. The scene's colours are fixed, so it covers later frames.
            if palette is None:
                palette = im.quantize(colors=255, method=Image.Quantize.MEDIANCUT)
            frames.append(im.quantize(palette=palette, dither=Image.Dither.NONE))
    with _atomic_path(path) as tmp:
        frames[0].save(tmp, format="GIF", save_all=True, append_images=frames[1:],
                       duration=max(10, int(round(1000.0 / fps))), loop=0, optimize=False)
    return path


def _ffmpeg() -> str:
    import imageio_ffmpeg

    return imageio_ffmpeg.get_ffmpeg_exe()


def probe_streams(path: str | Path) -> dict[str, list[str]]:
    """Streams of a media file as ffmpeg lists them: ``{"video": [...], "audio": [...]}``.

    Uses the ffmpeg bundled with imageio-ffmpeg (``ffmpeg -i FILE`` prints the streams).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    res = subprocess.run([_ffmpeg(), "-hide_banner", "-i", str(path)], capture_output=True,
                         text=True, errors="replace")
    out: dict[str, list[str]] = {"video": [], "audio": []}
    for line in res.stderr.splitlines():
        line = line.strip()
        if line.startswith("Stream #"):
            for kind in ("Video", "Audio"):
                if f": {kind}:" in line:
                    out[kind.lower()].append(line)
    return out


def _check_music(music: str | Path) -> Path:
    music = Path(music)
    if not music.is_file():
        raise FileNotFoundError(f"music {music}: no such file")
    if not probe_streams(music)["audio"]:
        raise ValueError(f"music {music}: ffmpeg finds no audio stream in it (corrupt or not "
                         f"an audio file?)")
    return music


def write_mp4(dance: Dance | np.ndarray, path: str | Path, music: str | Path | None = None,
              size: Sequence[int] = (640, 480), fps: float = 30.0,
              view: str | tuple[float, float] = "three_quarter", follow: bool | None = None,
              trail: bool = True, shadow: bool = True, anti_aliasing: bool = False,
              quality: float = 7.0, progress: bool = False) -> Path:
    """Write the dance as an H.264 MP4, with the music muxed in if given.

    Frames are rendered off-screen with one plotter and piped to the ffmpeg binary bundled
    with imageio-ffmpeg; the music is then muxed with the same binary: AAC, starting at the
    dance's frame 0 (offset 0) and cut at the dance's end. Output goes to a temporary file
    renamed on success, so an error leaves no half-written video.

    Parameters
    ----------
    dance : Dance or np.ndarray [shape=(T, 24, 3)]
    path : str or Path
        Output ``.mp4``.
    music : str or Path, optional
        Any audio file ffmpeg reads (wav, mp3, ogg, flac ...). Checked before rendering.
    size : (width, height)
        Pixels; rounded to the nearest multiples of 16 (H.264 macroblocks; players and
        ``yuv420p`` need even sizes), so (650, 490) gives (656, 496).
    fps : float
        Video frame rate; dance frames are picked nearest in time (60 fps -> 30 fps takes
        every second frame).
    view, follow, trail, shadow, anti_aliasing
        As in :class:`DanceScene`.
    quality : float
        1-10 (imageio-ffmpeg's scale; 7 = x264 CRF 15).
    progress : bool
        Show a tqdm progress bar.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    MotionError
        NaN/inf or wrong-shaped joints (not 24 joints).
    FileNotFoundError, ValueError
        Missing or unreadable music, bad size or fps, output folder missing.
    RenderingUnavailable
        No off-screen OpenGL.
    """
    import imageio_ffmpeg

    d = _as_dance(dance)
    fps = _check_fps(fps)
    size = _check_size(size, multiple=16)
    music_path = _check_music(music) if music is not None else None
    if not 1 <= float(quality) <= 10:
        raise ValueError(f"quality must be between 1 and 10, got {quality}")
    path = Path(path)
    idx = _frame_indices(d.n_frames, d.fps, fps)
    duration = len(idx) / fps
    with _atomic_path(path) as tmp, DanceScene(d, size=size, view=view, follow=follow,
                                                trail=trail, shadow=shadow,
                                                anti_aliasing=anti_aliasing) as scene:
        video = tmp if music_path is None else tmp.with_name(tmp.stem + ".video.mp4")
        try:
            writer = imageio_ffmpeg.write_frames(
                str(video), size, fps=fps, quality=float(quality), macro_block_size=16,
                codec="libx264", pix_fmt_in="rgb24", pix_fmt_out="yuv420p",
                ffmpeg_log_level="error",
                output_params=["-preset", "veryfast", "-movflags", "+faststart", "-f", "mp4"])
            writer.send(None)
            try:
                for i in _progress(idx, len(idx), progress, "mp4"):
                    writer.send(scene.render(int(i)))
            finally:
                writer.close()
            if music_path is not None:
                _mux(video, music_path, tmp, duration)
        finally:
            if video != tmp and video.exists():
                video.unlink()
    return path


def _mux(video: Path, music: Path, out: Path, duration: float) -> None:
    """Copy the video stream and add the music as AAC, cut to ``duration`` seconds."""
    cmd = [_ffmpeg(), "-y", "-v", "error", "-i", str(video), "-i", str(music),
           "-map", "0:v:0", "-map", "1:a:0", "-c:v", "copy", "-c:a", "aac", "-b:a", "160k",
           "-t", f"{duration:.6f}", "-movflags", "+faststart", "-f", "mp4", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, errors="replace")
    if res.returncode != 0:
        tail = " | ".join(res.stderr.strip().splitlines()[-3:])
        raise ValueError(f"muxing music {music} into the video failed: {tail}")


# ---------------------------------------------------------------------------------------------
# The notebook player
# ---------------------------------------------------------------------------------------------

def _timeline_svg(n_frames: int, fps: float, frame: int, beat_frames: np.ndarray | None,
                  key_frames: np.ndarray | None, width: int, height: int = 46) -> str:
    """An SVG strip: music beats as ticks, key motions as diamonds, the playhead as a line."""
    pad = 8
    span = max(n_frames - 1, 1)

    def x(f: float) -> float:
        return pad + (width - 2 * pad) * f / span

    mid = height / 2
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
             f'style="font:10px sans-serif">',
             f'<rect x="{pad}" y="{mid - 3}" width="{width - 2 * pad}" height="6" rx="3" '
             f'fill="#e4e7ec"/>',
             f'<rect x="{pad}" y="{mid - 3}" width="{x(frame) - pad:.1f}" height="6" rx="3" '
             f'fill="#b9c7dd"/>']
    if beat_frames is not None:
        for b in beat_frames:
            parts.append(f'<line x1="{x(b):.1f}" x2="{x(b):.1f}" y1="{mid - 10}" '
                         f'y2="{mid + 10}" stroke="#7a8699" stroke-width="1"/>')
    if key_frames is not None:
        for k in key_frames:
            cx = x(k)
            parts.append(f'<path d="M{cx:.1f} {mid - 7} l5 7 l-5 7 l-5 -7 z" fill="#e8806f" '
                         f'stroke="white" stroke-width="0.8"/>')
    cx = x(frame)
    parts.append(f'<line x1="{cx:.1f}" x2="{cx:.1f}" y1="2" y2="{height - 12}" '
                 f'stroke="#3a4a66" stroke-width="2"/>')
    legend = f"{frame / fps:6.2f} s / {(n_frames - 1) / fps:.2f} s"
    parts.append(f'<text x="{pad}" y="{height - 1}" fill="#55606e">{legend}</text>')
    parts.append(f'<text x="{width - pad}" y="{height - 1}" text-anchor="end" '
                 f'fill="#55606e">| beat &#9670; key motion</text>')
    parts.append("</svg>")
    return "".join(parts)


def _trame_available() -> bool:
    """Whether pyvista can show an interactive trame view here."""
    import importlib.util

    import pyvista as pv

    if importlib.util.find_spec("trame") is None:
        return False
    registered = getattr(pv, "registered_jupyter_backends", None)
    if registered is None:  # pyvista < 0.48 ships its trame backend itself
        return True
    # pyvista >= 0.48: the backend comes from a plugin (trame-pyvista) via entry points.
    return any(r.name == "trame" for r in registered())


def _theme_backend() -> str | None:
    """pyvista's jupyter backend setting (``pv.set_jupyter_backend``); None = auto."""
    import pyvista as pv

    return getattr(pv.global_theme, "jupyter_backend", None)


def _png_bytes(img: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="PNG", compress_level=1)  # fast over small
    return buf.getvalue()


_PLAYER_CACHE_FRAMES = 600


class Player:
    """A notebook player for a dance: 3-D view, play/pause, slider, timeline, music.

    Parameters
    ----------
    dance : Dance or np.ndarray [shape=(T, 24, 3)]
        Its ``beat_frames`` and ``key_frames`` are marked on the timeline.
    music : str or Path, optional
        Audio file shown as an audio widget (play it alongside; browsers give no way to lock
        it to the slider).
    size : (width, height)
        Pixels of the 3-D view.
    view, follow, trail, shadow
        As in :class:`DanceScene`.
    playback_fps : float
        Frames per second the play button advances at (the slider steps by
        ``round(dance.fps / playback_fps)`` dance frames, so playback runs in real time).
    backend : {'static', 'trame'} or None
        ``'static'``: an image re-rendered off-screen whenever the frame changes (works under
        nbval, headless and in every front end). ``'trame'``: pyvista's interactive trame
        view (a live JupyterLab with trame installed). ``None``: trame if pyvista's jupyter
        backend is set to it and trame is importable, else static.
    cache : bool
        Keep the last 600 rendered frames (PNG bytes, ~20-40 kB each at 480x360) so
        scrubbing back is instant.

    Attributes
    ----------
    widget : ipywidgets.VBox
        The whole app; a ``Player`` also displays itself when it ends a cell.
    play, slider, image, timeline, audio
        Its parts (``audio`` is None without music).

    Examples
    --------
    >>> player = Player(dance, music="track.wav")   # doctest: +SKIP
    >>> player.show_frame(120)                       # doctest: +SKIP
    >>> player                                       # doctest: +SKIP
    """

    def __init__(self, dance: Dance | np.ndarray, music: str | Path | None = None,
                 size: Sequence[int] = (480, 360), view: str | tuple[float, float] = "three_quarter",
                 follow: bool | None = None, trail: bool = True, shadow: bool = True,
                 playback_fps: float = 15.0, backend: str | None = None,
                 cache: bool = True) -> None:
        import ipywidgets as widgets

        self.dance = _as_dance(dance)
        self.size = _check_size(size)
        self.music = _check_music(music) if music is not None else None
        playback_fps = _check_fps(playback_fps, "playback_fps")
        self.backend = self._pick_backend(backend)
        step = max(1, int(round(self.dance.fps / playback_fps)))
        T = self.dance.n_frames

        if self.backend == "trame":
            import pyvista as pv

            _choose_gl_window()
            plotter = pv.Plotter(notebook=True, window_size=list(self.size))
            self.scene = DanceScene(self.dance, size=self.size, view=view, follow=follow,
                                    trail=trail, shadow=shadow, plotter=plotter)
            self.view = plotter.show(jupyter_backend="trame", return_viewer=True)
            if not isinstance(self.view, widgets.Widget):
                # pyvista fell back to a still (e.g. pv.OFF_SCREEN = True): say so, not crash.
                self.scene.close()
                plotter.close()
                raise RuntimeError("pyvista returned a still image, not a trame view (is "
                                   "pv.OFF_SCREEN set?); use backend='static' here")
            self.image = None
        else:
            self.scene = DanceScene(self.dance, size=self.size, view=view, follow=follow,
                                    trail=trail, shadow=shadow)
            self.image = widgets.Image(format="png", width=self.size[0], height=self.size[1])
            self.view = self.image
        self._cache: OrderedDict[int, bytes] | None = OrderedDict() if cache else None

        self.play = widgets.Play(value=0, min=0, max=T - 1, step=step,
                                 interval=int(round(1000 * step / self.dance.fps)),
                                 description="play", show_repeat=True)
        self.slider = widgets.IntSlider(value=0, min=0, max=T - 1, step=1, description="frame",
                                        continuous_update=True,
                                        layout=widgets.Layout(width=f"{self.size[0]}px"))
        # The browser drives both; jslink keeps them together without a kernel round trip,
        # and the kernel renders on the slider's changes only (one render per frame).
        widgets.jslink((self.play, "value"), (self.slider, "value"))
        self.timeline = widgets.HTML()
        self.audio = (widgets.Audio.from_file(str(self.music), autoplay=False, loop=False)
                      if self.music is not None else None)
        self.slider.observe(self._on_slider, names="value")
        parts = [self.view, widgets.HBox([self.play, self.slider]), self.timeline]
        if self.audio is not None:
            parts.append(self.audio)
        self.widget = widgets.VBox(parts)
        self.frame = -1
        self.show_frame(0)

    @staticmethod
    def _pick_backend(backend: str | None) -> str:
        if backend not in (None, "static", "trame"):
            raise ValueError(f"backend must be 'static', 'trame' or None, got {backend!r}")
        if backend == "static":
            return backend
        available = _trame_available()
        if backend == "trame":
            if not available:
                raise ImportError("backend='trame' needs pyvista's trame plugin: pip install "
                                  "'pyvista[jupyter]' (or use backend='static')")
            return backend
        # None follows pyvista's own setting: lessons call pv.set_jupyter_backend('static');
        # unset (pyvista's auto) or 'trame' means interactive when the plugin is there.
        return "trame" if available and _theme_backend() in (None, "trame") else "static"

    def _on_slider(self, change: dict) -> None:
        if int(change["new"]) != self.frame:  # show_frame's own slider update: done already
            self.show_frame(int(change["new"]))

    def show_frame(self, i: int) -> None:
        """Show frame ``i``: update the 3-D view, the timeline and the slider."""
        T = self.dance.n_frames
        if not -T <= int(i) < T:
            raise IndexError(f"frame {i} out of range for a {T}-frame dance")
        i = int(i) % T
        if self.backend == "trame":
            self.scene.update(i)
            self.scene.plotter.render()
            if hasattr(self.view, "update"):
                self.view.update()
        else:
            png = self._cache.get(i) if self._cache is not None else None
            if png is None:
                png = _png_bytes(self.scene.render(i))
                if self._cache is not None:
                    self._cache[i] = png
                    if len(self._cache) > _PLAYER_CACHE_FRAMES:  # least recently shown goes
                        self._cache.popitem(last=False)
            elif self._cache is not None:
                self._cache.move_to_end(i)
            self.image.value = png
        self.timeline.value = _timeline_svg(T, self.dance.fps, i, self.dance.beat_frames,
                                            self.dance.key_frames, width=self.size[0])
        self.frame = i
        if self.slider.value != i:
            self.slider.value = i  # re-enters via the observer, which finds frame == i

    def _repr_mimebundle_(self, **kwargs: Any):  # a Player ending a cell shows its widget
        return self.widget._repr_mimebundle_(**kwargs)

    def close(self) -> None:
        """Free the plotter and the widgets."""
        self.scene.close()
        self.widget.close()
