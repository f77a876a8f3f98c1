"""What the command line accepts: a range for every number, and a cap on the work asked.

Each number option gets a range with the reason for it (:func:`ranged`). Work that would
take more than a day or more memory than the machine has is refused up front, with the
estimate, before anything is built (:func:`check_sweep`, :func:`check_animation`); why:
docs/notes/bagtools.md. The estimates are rough on purpose: they only have to tell absurd
work from real work, orders of magnitude apart. Their constants were measured on the
development machine (two cores, 24 GiB; see each).
"""

from __future__ import annotations

import argparse
import math
import os

#: refused above this much estimated work [s]
DAY_S = 86400.0
#: CPU seconds per simulated sample of one case in the batch engine: 768 cases x 2000
#: samples took 12.6 s of CPU, start-up included (``sweep --random 0 --duration 2``)
CASE_SAMPLE_S = 8e-6
#: memory of one plant of a study before it runs: its Rig, its label and its result
#: rows under each of the 12 controller set-ups (a generous round figure)
PLANT_BYTES = 16_384
#: CPU seconds per animation frame (matplotlib drawing plus Pillow's GIF encoding of a
#: 320 x 320 frame: about 40 ms)
FRAME_S = 0.04


class TooMuchWork(ValueError):
    """Work refused up front; the message gives the estimate and the limit."""


def ranged(convert, lo: float, hi: float, why: str, *, lo_open: bool = False):
    """Make an argparse ``type`` that accepts finite values within ``lo``..``hi``.

    Parameters
    ----------
    convert : callable
        ``int`` or ``float``: text to value.
    lo, hi : float
        The range; ``hi`` is included.
    why : str
        The reason for the range, said when a value is refused.
    lo_open : bool, optional
        Exclude ``lo`` itself.

    Returns
    -------
    callable
        ``parse(text)``, raising ``argparse.ArgumentTypeError`` for text that is not a
        number, or a value outside the range or not finite.
    """
    low = f'> {lo:g}' if lo_open else f'>= {lo:g}'
    what = f'{"an integer" if convert is int else "a number"} {low} and <= {hi:g}'

    def parse(text: str):
        try:
            value = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{text}: not {what}') from None
        inside = value > lo if lo_open else value >= lo
        if not (math.isfinite(value) and inside and value <= hi):
            raise argparse.ArgumentTypeError(f'{text}: must be {what} ({why})')
        return value

    parse.__name__ = what
    return parse


def machine_memory() -> int:
    """Bytes of physical memory of this machine."""
    return os.sysconf('SC_PAGE_SIZE') * os.sysconf('SC_PHYS_PAGES')


def _human(seconds: float) -> str:
    for unit, size in (('days', 86400), ('h', 3600), ('min', 60)):
        if seconds >= size:
            return f'{seconds / size:.3g} {unit}'
    return f'{seconds:.3g} s'


def _gib(n: float) -> str:
    return f'{n / 2**30:.3g} GiB'


def refuse_beyond(what: str, seconds: float, memory: float) -> None:
    """Refuse work of ``seconds`` over a day or ``memory`` over the machine's.

    Raises
    ------
    TooMuchWork
        Naming ``what``, the estimate and the limit.
    """
    have = machine_memory()
    if seconds > DAY_S or memory > have:
        raise TooMuchWork(
            f'{what}: about {_human(seconds)} and {_gib(memory)} of memory: refused (over '
            f'a day, or over the {_gib(have)} this machine has): ask for less'
        )


def check_sweep(
    n_plants: int, duration: float, dt: float, chunk: int, workers: int, setups: int = 12
) -> None:
    """Refuse a sweep study that would take over a day or the machine's memory.

    The study is ``n_plants`` x ``setups`` cases of ``duration`` s at ``dt``, ``chunk``
    cases per batch, ``workers`` at a time; each batch holds every sample of its cases.

    Raises
    ------
    TooMuchWork
        With the estimate and the limit.
    """
    samples = duration / dt + 1
    seconds = n_plants * setups * samples * CASE_SAMPLE_S / max(workers, 1)
    batch = min(chunk, max(n_plants, 1)) * samples * 8.0
    memory = n_plants * PLANT_BYTES + max(workers, 1) * batch
    refuse_beyond(f'{n_plants} plants x {setups} set-ups of {duration:g} s each', seconds, memory)


def check_animation(seconds_of_bag: float, fps: float, frame_bytes: int) -> None:
    """Refuse an animation of ``seconds_of_bag`` at ``fps`` too long or too big to make.

    Pillow keeps every frame (``frame_bytes`` each) in memory until it writes the GIF.

    Raises
    ------
    TooMuchWork
        With the estimate and the limit.
    """
    n = math.floor(seconds_of_bag * fps) + 1
    refuse_beyond(
        f'{n} frames ({fps:g} fps over {seconds_of_bag:g} s)', n * FRAME_S, n * frame_bytes
    )
