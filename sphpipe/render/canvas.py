"""The look of a frame: one off-screen PyVista plotter reused for every frame of a sequence.

- Physically based shading (VTK's PBR, metallic 0): image-based light from a procedural
  sky (``sky_image``: pale blue above, white at the horizon, grey ground) and three lights,
  a key light from above and to the left in the scene, a fill and a back light that move
  with the camera. Liquids are glossy (roughness 0.12), solids matte (0.55); a material's
  ``opacity`` below 1 makes its surface translucent (VTK's depth peeling sorts it).
- A matte floor under the action: the container's floor, widened. Shadows are the
  surfaces' vertices projected onto the floor along the key light (planar projected
  shadows, Blinn 1988, "Me and my (fake) shadow"), splatted onto the floor's grid (one
  particle spacing) and blurred a little: soft-edged, no shadow map and so no shadow acne
  on lit faces, and almost free to draw (a second, projected copy of a 100k-triangle mesh
  cost 0.08 s a frame on llvmpipe).
- Colour by temperature (a colormap over a fixed range and a colour bar), by material
  (the scene's ``[materials.NAME] color``, by phase where it has none), by phase or by
  object.
- A cut-away view (``clip``): the half of the scene nearest the camera is cut off at a
  vertical plane through the focal point, and the particles just behind the cut are drawn
  as spheres coloured like the surface, as in the paper's Fig. 11.
- See-through liquids (``see_through``): where a solid lies under a liquid's surface
  (``submerged``; over a sequence, in any of its frames sampled: settings.submerged),
  the liquid is drawn with opacity SEE_THROUGH unless its material sets one, so that the
  solid shows.
- FXAA anti-aliasing (VTK's, on the renderer).
"""

import numpy as np

from ..phases import Phase
from .camera import VIEW_ANGLE

# the look's version: part of every image's settings key, so that images drawn with an
# older look are drawn again
LOOK_VERSION = 3

PHASE_RGB = {Phase.LIQUID: (0.20, 0.50, 0.90),
             Phase.ELASTIC: (0.91, 0.62, 0.25),
             Phase.RIGID: (0.60, 0.60, 0.63),
             Phase.BOUNDARY: (0.20, 0.50, 0.90)}  # fluid fixed on the ground outside the tank
LIQUID_PHASES = (Phase.LIQUID, Phase.BOUNDARY)
FLOOR_RGB = (0.90, 0.90, 0.91)
SHADOW_DEPTH = 0.35  # the floor's darkening where the shadow is whole
LOOK = {True: dict(roughness=0.12), False: dict(roughness=0.55)}  # liquid: glossy
SEE_THROUGH = 0.3  # a liquid's opacity where a solid lies under its surface
SOLID_PHASES = (Phase.ELASTIC, Phase.RIGID)


def sky_image(height=64, width=128):
    """(H, W, 3) uint8 equirectangular environment: pale blue sky, white horizon, grey
    ground, and a soft bright patch where the key light stands."""
    v = np.linspace(0.0, 1.0, height)[:, None, None]      # 0 top .. 1 bottom
    u = np.linspace(0.0, 1.0, width)[None, :, None]
    sky, horizon, ground = (np.array(c) for c in ((0.72, 0.80, 0.93), (0.97, 0.97, 0.97),
                                                  (0.42, 0.42, 0.44)))
    img = np.where(v < 0.5, sky + (horizon - sky) * (v / 0.5) ** 2,
                   horizon + (ground - horizon) * np.sqrt(np.clip(v - 0.5, 0, None) / 0.5))
    img = img + 0.6 * np.exp(-(((u - 0.3) / 0.06) ** 2 + ((v - 0.22) / 0.07) ** 2))
    return (np.clip(img, 0.0, 1.0) * 255).astype(np.uint8)


def vertex_colors(point_data, n, settings):
    """(scalars, kwargs) for add_mesh: temperature through the colormap, or RGB by
    material, phase or object."""
    if settings.color_by == "temperature":
        t = np.asarray(point_data.get("temperature", np.full(n, np.nan)), dtype=float)
        return t, dict(cmap=settings.colormap, clim=settings.temperature_range)
    phase = np.clip(np.asarray(point_data.get("phase", np.zeros(n)), dtype=int), 0, 3)
    by_phase = np.array([PHASE_RGB[Phase(k)] for k in range(4)])[phase]
    if settings.color_by == "material":
        rgb = by_phase
        mats = material_of(point_data, n, settings)
        for m, (colour, _) in enumerate(settings.materials):
            if colour is not None:
                rgb = np.where((mats == m)[:, None], np.asarray(colour)[None, :], rgb)
    elif settings.color_by == "phase":
        rgb = by_phase
    else:
        import matplotlib

        ids = np.asarray(point_data.get("object_id", np.zeros(n)), dtype=int)
        rgb = np.asarray(matplotlib.colormaps["tab10"].colors)[np.mod(ids, 10)]
    return (rgb * 255).astype(np.uint8), dict(rgb=True)


def material_of(point_data, n, settings):
    """(n,) material index of each vertex from its object_id (-1: unknown)."""
    table = np.asarray(settings.object_material + (-1,), dtype=np.int64)
    ids = np.asarray(point_data.get("object_id", np.full(n, -1)), dtype=np.int64)
    return table[np.where((ids >= 0) & (ids < len(table) - 1), ids, -1)]


def clip_plane(camera):
    """(origin, normal) of the cut-away plane: vertical, through the focal point, facing
    the camera along the horizontal axis (x or y) the view is most along."""
    pos, focal = np.asarray(camera[0], dtype=float), np.asarray(camera[1], dtype=float)
    view = pos - focal
    axis = int(np.argmax(np.abs(view[:2])))
    normal = np.zeros(3)
    normal[axis] = np.sign(view[axis]) or 1.0
    return focal, normal


def key_light(camera):
    """Unit vector towards the key light: above the scene, from the camera's left and a
    little in front."""
    pos, focal, view_up = (np.asarray(c, dtype=float) for c in camera)
    back = (pos - focal) / np.linalg.norm(pos - focal)
    # above: z, unless the image's up is another axis (a scene with another up); a view
    # along z (the top preset) has z above too, its left from the image's up
    z = np.array([0.0, 0.0, 1.0])
    up = z if (abs(view_up[2]) >= max(abs(view_up[0]), abs(view_up[1]))
               or abs(back[2]) > 0.99) else view_up
    right = np.cross(back, up)
    if np.linalg.norm(right) < 1e-6:
        right = np.cross(back, view_up)
    right /= np.linalg.norm(right)
    d = 1.6 * up - 0.9 * right + 0.5 * back   # about 50 degrees above the floor
    return d / np.linalg.norm(d)


def floor_of(settings, extent):
    """(centre, size x, size y) of the floor plane: the container's floor (or the lowest z
    of ``extent``) spread a third wider than the container and ``extent`` (lo, hi)
    together: images.plan_meshes gives the bounds of everything drawn, so that drops
    fixed on the ground outside the tank lie on it."""
    lo, hi = (np.asarray(b, dtype=float) for b in extent)
    if settings.container is not None:
        clo, chi = (np.asarray(b, dtype=float) for b in settings.container[:2])
        lo, hi = np.minimum(lo, clo), np.maximum(hi, chi)
        z = float(clo[2])
    else:
        z = float(lo[2])
    span = max(float(np.max(hi[:2] - lo[:2])), 1e-6)
    size = hi[:2] - lo[:2] + 0.35 * span
    centre = (0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), z)
    return centre, float(size[0]), float(size[1])


class Canvas:
    """One off-screen plotter reused for every frame of a sequence (module docstring)."""

    def __init__(self, settings, camera, extent=None):
        import pyvista as pv

        self.pv = pv
        self.s = settings
        self.camera = camera
        w, h = settings.resolution
        self.p = pv.Plotter(off_screen=True, window_size=(w, h), lighting="none")
        self.p.set_background((0.985, 0.985, 0.99), top=(0.84, 0.88, 0.94))
        tex = pv.Texture(sky_image())
        tex.SetMipmap(True)
        tex.SetInterpolate(True)
        self.p.set_environment_texture(tex, is_srgb=True)
        # smaller pre-filtered maps than VTK's defaults: the first frame took 1.9 s on
        # llvmpipe with them, 0.7 s with these, and looks the same on a matte-to-glossy
        # range (the sky has no detail to lose)
        ren = self.p.renderer
        ren.UseSphericalHarmonicsOn()
        ren.GetEnvMapIrradiance().SetIrradianceSize(16)
        ren.GetEnvMapPrefiltered().SetPrefilterMaxSamples(64)
        ren.GetEnvMapPrefiltered().SetPrefilterLevels(4)
        ren.GetEnvMapLookupTable().SetLUTSize(64)
        ren.GetEnvMapLookupTable().SetLUTSamples(64)
        self.light = key_light(camera)
        focal = np.asarray(camera[1], dtype=float)
        far = float(np.linalg.norm(np.subtract(camera[0], camera[1]))) * 10.0
        self.p.add_light(pv.Light(position=tuple(focal + far * self.light),
                                  focal_point=tuple(focal), intensity=0.75,
                                  light_type="scene light"))
        self.p.add_light(pv.Light(position=(-1.5, 0.3, 0.6), light_type="camera light",
                                  intensity=0.25))
        self.p.add_light(pv.Light(position=(0.2, 1.0, -2.0), light_type="camera light",
                                  intensity=0.3))
        if extent is None:
            extent = settings.container[:2] if settings.container is not None else (
                focal - 1.0, focal + 1.0)
        self.floor = floor_of(settings, extent)
        centre, sx, sy = self.floor
        # the floor is a grid of about one particle spacing (240 cells a side at most)
        # whose vertex colours carry the shadow
        cell = max(settings.particle_spacing or 0.0, max(sx, sy) / 240.0)
        nx, ny = max(1, int(np.ceil(sx / cell))), max(1, int(np.ceil(sy / cell)))
        self.floor_mesh = pv.Plane(center=centre, i_size=sx, j_size=sy, i_resolution=nx,
                                   j_resolution=ny)
        xy = np.asarray(self.floor_mesh.points)[:, :2]
        self.cell = (sx / nx, sy / ny)
        self.floor_ij = np.rint((xy - [centre[0] - 0.5 * sx, centre[1] - 0.5 * sy])
                                / self.cell).astype(np.int64)
        self.grid_shape = (nx + 1, ny + 1)
        self.blur = 1.0  # the shadow's soft edge, in cells
        self.floor_mesh.point_data["floor"] = self._floor_colours(None)
        self.p.add_mesh(self.floor_mesh, scalars="floor", rgb=True, ambient=0.35,
                        diffuse=0.75, specular=0.0, reset_camera=False, show_scalar_bar=False)
        if settings.container is not None:
            lo, hi, _ = settings.container
            box = pv.Box(bounds=(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]))
            self.p.add_mesh(box.outline(), color=(0.55, 0.56, 0.6), line_width=1.2,
                            reset_camera=False)
        if settings.color_by == "temperature":
            # the colour bar hangs on a hidden one-point actor that lives as long as the
            # canvas: re-adding it with every frame's mesh costs a render each time
            _, kw = vertex_colors({}, 1, settings)
            dot = pv.PolyData(np.zeros((1, 3)))
            dot["T (K)"] = np.array([settings.temperature_range[0]])
            actor = self.p.add_mesh(dot, scalars="T (K)", reset_camera=False,
                                    show_scalar_bar=True, scalar_bar_args=dict(
                                        title="T (K)", n_labels=3, fmt="%.0f", vertical=True,
                                        position_x=0.85, position_y=0.3, height=0.4,
                                        width=0.03, color="black"), **kw)
            actor.SetVisibility(False)
        if settings.see_through or any(op is not None and op < 1.0
                                       for _, op in settings.materials):
            self.p.enable_depth_peeling(number_of_peels=4)
        # FXAA straight on the renderer: pyvista refuses it under EGL/OSMesa and takes
        # SSAA instead, which cost 0.4 s a 1280 x 720 frame here; FXAA costs 0.045 s and
        # smooths the silhouettes as well (measured on llvmpipe, EGL). On the renderer's
        # default pipeline FXAA drew every pixel black here; enabling and removing
        # pyvista's SSAA pass leaves VTK's render-pass pipeline in place, where it works
        # (tests/test_render.py's images would be black otherwise).
        self.p.enable_anti_aliasing("ssaa")
        self.p.disable_anti_aliasing()
        self.p.renderer.UseFXAAOn()
        self.p.camera_position = [camera[0], camera[1], camera[2]]
        self.p.camera.view_angle = VIEW_ANGLE
        self.plane = clip_plane(camera)
        self.names = []
        self.under = False  # this frame has a solid under a liquid's surface (submerged)

    # ------------------------------------------------------------------ per frame

    def draw(self, parts):
        """Replace the frame content by ``parts``: [(points, faces, point_data, kind)],
        kind 'mesh', or 'points' (point_data['size']: the sphere diameter in pixels)."""
        # render=False: pyvista otherwise redraws the old frame on every removal (measured:
        # 1.2 s instead of 0.4 s per frame of a 100k-triangle mesh)
        for n in self.names:
            self.p.remove_actor(n, render=False)
        self.names = []
        self.shadow_points = []
        self.under = self.s.see_through and (
            submerged(parts) if self.s.submerged is None else self.s.submerged)
        for pts, faces, data, kind in parts:
            if len(pts) == 0:
                continue
            if kind == "mesh":
                self._mesh(np.asarray(pts, dtype=float), np.asarray(faces), data)
            elif self.under or not data.get("buried"):
                self._points(np.asarray(pts, dtype=float), data)
        if self.s.shadows:
            pts = np.concatenate(self.shadow_points) if self.shadow_points else None
            self.floor_mesh.point_data["floor"] = self._floor_colours(pts)
        # near and far planes around what this frame shows: set from the floor and the
        # tank alone, a view from above cut off what stands on the floor
        self.p.renderer.ResetCameraClippingRange()

    def _add(self, obj, **kw):
        name = f"part{len(self.names)}"
        self.p.add_mesh(obj, name=name, reset_camera=False, render=False,
                        show_scalar_bar=False, **kw)
        self.names.append(name)

    def _mesh(self, pts, faces, data):
        pv, s = self.pv, self.s
        if len(faces) == 0:
            return
        scalars, colour = vertex_colors(data, len(pts), s)
        first = faces[:, 0]
        liquid = np.isin(np.asarray(data.get("phase", np.zeros(len(pts))))[first],
                         LIQUID_PHASES)
        mats = material_of(data, len(pts), s)[first]
        normals = data.get("normals")
        if normals is not None:
            normals = np.asarray(normals, dtype=np.float32)
        clipped = []
        for m in np.unique(mats):
            given = s.materials[m][1] if 0 <= m < len(s.materials) else None
            for liq in (True, False):
                sel = (mats == m) & (liquid == liq)
                if not sel.any():
                    continue
                opacity = given if given is not None else (
                    SEE_THROUGH if liq and self.under else 1.0)
                obj = _polydata(pv, pts, faces[sel])
                obj.point_data["colour"] = scalars
                if normals is not None:
                    obj.point_data["Normals"] = normals
                    obj.point_data.active_normals_name = "Normals"
                if s.clip:
                    obj = obj.clip(normal=tuple(self.plane[1]), origin=tuple(self.plane[0]))
                    if obj.n_cells == 0:
                        continue
                    clipped.append(np.asarray(obj.points, dtype=float))
                self._add(obj, scalars="colour", smooth_shading=True, pbr=True,
                          metallic=0.0, opacity=opacity, nan_color=(0.6, 0.6, 0.6),
                          **LOOK[liq], **colour)
        # what casts the shadow: the part's vertices, or what is left of them after the cut
        self.shadow_points.extend(clipped if s.clip else
                                  [surface_samples(pts, faces, 0.5 * min(self.cell))])

    def _floor_colours(self, points):
        """(V, 3) uint8 colours of the floor's vertices: FLOOR_RGB, darkened up to
        SHADOW_DEPTH under ``points`` (N, 3) projected along the key light (None: no
        shadow)."""
        shade = np.zeros(self.grid_shape)
        if points is not None and len(points):
            from scipy.ndimage import gaussian_filter

            (cx, cy, z0), sx, sy = self.floor
            t = np.clip(points[:, 2] - z0, 0.0, None) / self.light[2]
            flat = points[:, :2] - t[:, None] * self.light[:2]
            # bilinear splat: the shadow moves smoothly with the vertices (a nearest-cell
            # one flipped cells on rounding, so that one mesh gave other shadow speckles
            # on another CPU)
            uv = (flat - [cx - 0.5 * sx, cy - 0.5 * sy]) / self.cell
            base = np.floor(uv).astype(np.int64)
            frac = uv - base
            for di in (0, 1):
                for dj in (0, 1):
                    ij = base + [di, dj]
                    w = (frac[:, 0] if di else 1.0 - frac[:, 0]) * (
                        frac[:, 1] if dj else 1.0 - frac[:, 1])
                    ok = np.all((ij >= 0) & (ij < self.grid_shape), axis=1)
                    shade += np.bincount(ij[ok, 0] * self.grid_shape[1] + ij[ok, 1],
                                         weights=w[ok], minlength=shade.size
                                         ).reshape(self.grid_shape)
            shade = np.clip(2.0 * gaussian_filter(np.minimum(shade, 1.0), self.blur), 0.0, 1.0)
        v = shade[self.floor_ij[:, 0], self.floor_ij[:, 1]]
        rgb = np.asarray(FLOOR_RGB)[None, :] * (1.0 - SHADOW_DEPTH * v[:, None])
        return (rgb * 255).astype(np.uint8)

    def _points(self, pts, data):
        scalars, colour = vertex_colors(data, len(pts), self.s)
        if self.s.clip:
            keep = (pts - self.plane[0]) @ self.plane[1] <= 0.0
            pts, scalars = pts[keep], scalars[keep]
            lo = data.get("slab")
            if lo is not None:  # only the particles just behind the cut
                near = (pts - self.plane[0]) @ self.plane[1] >= -lo
                pts, scalars = pts[near], scalars[near]
        if len(pts) == 0:
            return
        obj = self.pv.PolyData(pts)
        obj.point_data["colour"] = scalars
        self._add(obj, scalars="colour", render_points_as_spheres=True,
                  point_size=float(data["size"]), nan_color=(0.6, 0.6, 0.6), **colour)

    def image(self):
        self.p.render()
        return self.p.screenshot(return_img=True)

    def close(self):
        self.p.close()


def surface_samples(pts, faces, step, most=32):
    """The vertices ``pts`` plus, on every triangle of ``faces`` with an edge longer than
    ``step``, a barycentric lattice of points no farther apart than ``step`` (at most
    ``most`` to an edge): what casts the floor's shadow. Splatting the vertices alone
    left a speckle of holes under a mesh coarser than the floor's cells (the goldens'
    blocks, drawn without a frame file, had it); a marching-cubes surface whose particle
    spacing is known (its edges under half a spacing, the cells one) gets its vertices
    only."""
    faces = np.asarray(faces)
    if len(faces) == 0:
        return pts
    p = np.asarray(pts, dtype=np.float32)
    a, b, c = p[faces[:, 0]], p[faces[:, 1]], p[faces[:, 2]]
    edge2 = np.maximum(np.maximum(((a - b) ** 2).sum(axis=1), ((b - c) ** 2).sum(axis=1)),
                       ((c - a) ** 2).sum(axis=1))
    long = np.flatnonzero(edge2 > step * step)
    if len(long) == 0:
        return pts
    tri = np.asarray(pts)[faces[long]]  # (F', 3, 3): only the triangles to sample
    level = np.minimum(np.ceil(np.sqrt(edge2[long]) / step), most).astype(np.int64)
    out = [pts]
    for n in np.unique(level[level > 1]):
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = (i + j <= n).ravel()
        a, b = i.ravel()[keep] / n, j.ravel()[keep] / n
        t = tri[level == n]
        out.append((a[None, :, None] * t[:, None, 0] + b[None, :, None] * t[:, None, 1]
                    + (1.0 - a - b)[None, :, None] * t[:, None, 2]).reshape(-1, 3))
    return np.concatenate(out)


def submerged(parts, sample=64, share=0.1):
    """Whether a solid lies under a liquid's surface in Canvas.draw's ``parts``: of the
    solid points (the solid-phase vertices of the meshes, and the particles of a 'points'
    part marked ``buried``: solid particles inside a surface, images.mesh_loader), up to
    ``sample`` evenly chosen, at least ``share`` are enclosed by the liquid faces (those
    whose first vertex has a liquid phase): rays from the point along +-x and +-y all
    meet them (liquid around it, so that from every side it is behind liquid; a body
    floating with its top in the air counts by its part under the waterline). A solid
    beside a pool, or lying on its surface, is not."""
    liquid, solid = [], []
    for pts, faces, data, kind in parts:
        pts = np.asarray(pts, dtype=float)
        if len(pts) == 0:
            continue
        phase = np.asarray(data.get("phase", np.zeros(len(pts))))
        if kind == "mesh":
            faces = np.asarray(faces)
            if len(faces):
                liquid.append((pts, faces[np.isin(phase[faces[:, 0]], LIQUID_PHASES)]))
            solid.append(pts[np.isin(phase, SOLID_PHASES)])
        elif data.get("buried"):
            solid.append(pts)
    solid = np.concatenate(solid) if solid else np.zeros((0, 3))
    if not len(solid) or not any(len(f) for _, f in liquid):
        return False
    import pyvista as pv
    from vtkmodules.vtkCommonCore import vtkPoints
    from vtkmodules.vtkFiltersGeneral import vtkOBBTree

    pts = np.concatenate([p for p, _ in liquid])
    offsets = np.cumsum([0] + [len(p) for p, _ in liquid[:-1]])
    faces = np.concatenate([f + o for (_, f), o in zip(liquid, offsets)])
    tree = vtkOBBTree()
    tree.SetDataSet(_polydata(pv, pts, faces))
    tree.BuildLocator()
    reach = 2.0 * float(np.linalg.norm(np.ptp(np.concatenate([pts, solid]), axis=0))) + 1.0
    rays = np.array([(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0)]) * reach
    chosen = solid[np.unique(np.linspace(0, len(solid) - 1, min(sample, len(solid))).astype(int))]
    hits = vtkPoints()
    enclosed = 0
    for p in chosen:
        if all(tree.IntersectWithLine(tuple(p), tuple(p + r), hits, None) for r in rays):
            enclosed += 1
    return enclosed >= max(1, share * len(chosen))


def _polydata(pv, pts, faces):
    cells = np.hstack([np.full((len(faces), 1), 3), faces]).astype(np.int64).ravel()
    return pv.PolyData(pts, cells)
