"""One pyvista plotter showing a dance, the camera that frames it, and stills.

- :data:`VIEWS` and :func:`frame_camera`: named view directions and the closest camera that
  fits a set of points; :func:`smooth_path` the root path a following camera travels along.
- :class:`DanceScene`: one ``Plotter(off_screen=True)`` with the dancer, a floor grid, a
  shadow and a root trail, updated *in place* per frame (the pyvista animation idiom:
  update points -> render -> read pixels), which is what makes video export fast.
- :func:`render_frame` (one pose) and :func:`render_still` (one frame of a dance).

A scene renders on the thread that made it: OpenGL contexts belong to one thread. For a
scene that must answer calls from any thread (a notebook widget), make and use it through
:func:`rdkit_dance.animate.render.gl_thread`, as :class:`rdkit_dance.animate.player.Player`
does. The meshes are in :mod:`.mesh`; GIF and MP4 in :mod:`.video`.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..motion import Dance
from .mesh import COLORS, body_template, floor_mesh
from .render import as_dance, as_frame, atomic_path, check_rendering, check_size

__all__ = ["VIEWS", "frame_camera", "smooth_path", "DanceScene", "render_frame",
           "render_still"]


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


def smooth_path(xz: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian-smoothed root path for a following camera (no jitter at every step).

    ``xz`` is the root's (T, 2) floor position in metres, ``sigma`` the Gaussian's width in
    frames; returns (T, 2).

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
        self.dance = as_dance(dance)
        self.size = check_size(size)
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

        body = body_template()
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
            self._path = smooth_path(root_xz, sigma=0.5 * self.dance.fps)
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
    joints = as_frame(joints_frame)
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
    d = as_dance(dance)
    with DanceScene(d, size=size, view=view, follow=follow, trail=trail,
                    shadow=shadow, anti_aliasing=anti_aliasing) as scene:
        img = scene.render(frame)
    if path is not None:
        import imageio.v3 as iio

        with atomic_path(path) as tmp:
            iio.imwrite(tmp, img)
    return img

