"""The rig moving, from a bag, as a GIF: for people without Foxglove, and the README.

``aeropend animate`` runs :func:`animate`. Each frame is the ``viz`` node's drawing
(``aeropend_plant.drawing.RigDrawing``) at the newest encoder sample of its instant, seen
along the pivot axis (the x-z plane): the rod, the rig's propellers and counterweight, the
thrust arrows from the recorded motor voltages of that sample (or its applied torque, on
a rig without a voltage model; at the viz node's default scales; the viz node, live,
shows the voltages of the sample before), the ghost rod at the reference. The rig is the
bag's (its ``custom_data`` says which); the frames are evenly spaced in sim time, ``fps``
per second of it.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from aeropend_msgs_util.bag import BagError, BagReader
from aeropend_plant.drawing import (
    ARROW,
    ARROW_PER_NEWTON_METRE,
    ARROW_PER_VOLT,
    BOX,
    CYLINDER,
    SPHERE,
    TEXT,
    RigDrawing,
    axis_endpoints,
)
from aeropend_plant.rig import load_rig

from ..limits import check_animation
from .analysis import load_series, on_encoder_grid


def _outline(part) -> np.ndarray | None:
    """Return a box's or cylinder's outline seen along y (4 corners in x-z), or None.

    None when its axis is along y: then it shows as a circle.
    """
    a, b = axis_endpoints(part)
    axis = np.array([b[0] - a[0], b[2] - a[2]])
    length = float(np.hypot(*axis))
    if length < 1e-9:
        return None
    u = axis / length
    n = np.array([-u[1], u[0]]) * 0.5 * part.scale[0]
    c = np.array([part.position[0], part.position[2]])
    h = u * 0.5 * length
    return np.array([c - h - n, c + h - n, c + h + n, c - h + n])


def frames(bag, fps: float = 20.0, frame_bytes: int = 4 * 320 * 320):
    """Compute what each frame of the bag's animation shows.

    Parameters
    ----------
    bag : path or BagReader
        A bag whose ``custom_data`` names its rig.
    fps : float, optional
        Frames per second of sim time.
    frame_bytes : int, optional
        Memory of one frame, for :func:`~aeropend_bringup.limits.check_animation`.

    Returns
    -------
    tuple
        ``(drawing, [(t, theta, r, thrusts), ...])``: the ``RigDrawing`` of the bag's
        rig, and per frame the encoder sample's stamp and angle, the reference (None if
        absent) and the thrust arrows' lengths.

    Raises
    ------
    BagError
        When the bag does not name its rig or has no encoder samples.
    TooMuchWork
        When the animation would take over a day or the machine's memory.
    """
    reader = bag if isinstance(bag, BagReader) else BagReader(bag)
    rig_name = reader.custom_data().get('rig')
    if not rig_name:
        raise BagError(f'{reader.path}: the bag does not say its rig (custom_data rig=...)')
    drawing = RigDrawing(load_rig(rig_name))
    series = load_series(reader)
    encoder = series['encoder']
    if len(encoder.t) == 0:
        raise BagError(f'{reader.path}: no encoder samples to animate')
    r = on_encoder_grid(series, 'reference')
    voltages = series.get('motor_voltages')
    applied = series.get('applied_torque')
    t0, t1 = float(encoder.t[0]), float(encoder.t[-1])
    check_animation(t1 - t0, fps, frame_bytes)  # (before building what it asks for)
    count = int(math.floor((t1 - t0) * fps)) + 1
    out = []
    for k in range(count):
        t = t0 + k / fps
        i = int(np.searchsorted(encoder.t, t + 1e-12, side='right')) - 1
        thrusts: tuple[float, ...] = ()
        if drawing.rig.has_voltage_model and voltages is not None and len(voltages.t):
            j = max(int(np.searchsorted(voltages.t, encoder.t[i], side='right')) - 1, 0)
            thrusts = tuple(float(v) * ARROW_PER_VOLT for v in voltages.v[j])
        elif applied is not None and len(applied.t):
            j = max(int(np.searchsorted(applied.t, encoder.t[i], side='right')) - 1, 0)
            thrusts = (float(applied.v[j]) * ARROW_PER_NEWTON_METRE,)
        ref = None if r is None or not math.isfinite(r[i]) else float(r[i])
        out.append((float(encoder.t[i]), float(encoder.v[i]), ref, thrusts))
    return drawing, out


def animate(
    bag, gif: str | Path, fps: float = 20.0, size_in: float = 4.0, dpi: int = 80, title: str = ''
) -> Path:
    """Write the bag's animation to ``gif``; return the file written.

    Raises
    ------
    ValueError
        When ``fps`` is not a number > 0 or ``gif`` does not end in ``.gif``.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.patches import Circle, FancyArrowPatch, Polygon

    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f'fps must be a number > 0, got {fps!r}')
    gif = Path(gif)
    if gif.suffix.lower() != '.gif':
        raise ValueError(f'{gif}: the animation is a GIF: give a file name ending in .gif')
    gif.parent.mkdir(parents=True, exist_ok=True)
    drawing, shown = frames(bag, fps, frame_bytes=4 * round(size_in * dpi) ** 2)

    fig, ax = plt.subplots(figsize=(size_in, size_in), dpi=dpi)
    reach = drawing.reach + 0.1
    ax.set_xlim(-reach, reach)
    ax.set_ylim(-reach, reach)
    ax.set_aspect('equal')
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_facecolor((0.12, 0.12, 0.14))
    label = ax.set_title(title, fontsize=9)
    artists = []
    for part in drawing.parts(0.0, 0.0, (0.0,) * len(drawing.propellers)):
        if part.shape == ARROW:
            artist = FancyArrowPatch(
                (0, 0), (0, 0), arrowstyle='-|>', mutation_scale=14, linewidth=3
            )
        elif part.shape in (BOX, CYLINDER) and _outline(part) is not None:
            artist = Polygon(_outline(part), closed=True)
        elif part.shape in (SPHERE, CYLINDER, BOX):
            artist = Circle((0, 0), 0.5 * part.scale[0])
        else:  # the label: the title shows it
            artists.append(None)
            continue
        ax.add_patch(artist)
        artists.append(artist)

    def update(k):
        t, theta, r, thrusts = shown[k]
        text = f't = {t:.2f} s   θ = {theta:.3f} rad' + (
            f'   r = {r:.3f}' if r is not None else ''
        )
        label.set_text(f'{title}\n{text}' if title else text)
        # (one artist per part: parts() returns the same list for every angle)
        for artist, part in zip(artists, drawing.parts(theta, r, thrusts), strict=True):
            if artist is None or part.shape == TEXT:
                continue
            artist.set_color(part.color[:3])
            artist.set_alpha(part.color[3])
            if part.shape == ARROW:
                (x0, _, z0), (x1, _, z1) = part.points
                artist.set_positions((x0, z0), (x1, z1))
            elif isinstance(artist, Polygon):
                artist.set_xy(_outline(part))
            else:
                artist.center = (part.position[0], part.position[2])
        return [a for a in artists if a is not None]

    FuncAnimation(fig, update, frames=len(shown), blit=False).save(
        gif, writer=PillowWriter(fps=fps)
    )
    plt.close(fig)
    return gif
