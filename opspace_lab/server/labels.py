"""The arms' labels in the scene: each a picture of its text, the controller's number and short name ("5 simplified
accel", one numbering: the arm itself is told by its colour), in its controller's colour (record.palette) on a
light card, standing centred over its arm and facing the camera at load (layout.camera). viser's own labels are
black on white at one screen size whatever the view; a picture takes the arm's colour and scales with the scene,
so that it is as wide as its arm at most and never reaches over a neighbour (layout.SPACING). An arm pulled far
(drags.far_text) says so on a second line. Pure pictures (numpy, Pillow) and one scene node per arm."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import matplotlib
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from ..control.external import display
from .layout import LABEL_X, LABEL_Z, MID_Y, SPACING

HEIGHT = 0.15  # [m] a one-line label's card (about 30 px on a 1366x768 window with eight arms: layout.camera)
MAX_WIDTH = SPACING - 0.15  # [m] the widest card: a gap to the neighbour's
PX = 56  # [px] the text's size in the picture
FONT = Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans-Bold.ttf"
# The card faces the camera: viser draws an image in its local x-y plane, rows along +y and seen from -z; here
# local x -> world -x (the camera's right), y -> -z (down), z -> -y (away from the camera): 180 deg about (0, 1, -1)
FACING = (0.0, 0.0, 2 ** -0.5, -(2 ** -0.5))  # w x y z


def label_text(controller) -> str:
    """One numbering: the controller's number and short name, words apart ("5 simplified accel")."""
    return display(controller).replace("_", " ")


@lru_cache(maxsize=2)
def _font(size: int) -> ImageFont.FreeTypeFont:
    return ImageFont.truetype(str(FONT), size)


@lru_cache(maxsize=64)
def card(lines: tuple[str, ...], color: tuple[int, int, int]) -> np.ndarray:
    """(H, W, 4) uint8: the lines in `color` on a white card with a border of that colour (the second line
    smaller)."""
    fonts = [_font(PX)] + [_font(int(PX * 0.7))] * (len(lines) - 1)
    boxes = [f.getbbox(text) for f, text in zip(fonts, lines)]
    pad, gap, border = PX // 4, PX // 6, max(3, PX // 14)
    width = int(max(b[2] - b[0] for b in boxes)) + 2 * pad
    height = int(sum(b[3] - b[1] for b in boxes)) + gap * (len(lines) - 1) + 2 * pad
    img = Image.new("RGBA", (width, height), (255, 255, 255, 0))
    draw = ImageDraw.Draw(img)
    draw.rounded_rectangle((0, 0, width - 1, height - 1), radius=PX // 4, fill=(255, 255, 255, 235),
                           outline=(*color, 255), width=border)
    y = float(pad)
    for f, text, b in zip(fonts, lines, boxes):
        draw.text(((width - (b[2] - b[0])) / 2 - b[0], y - b[1]), text, font=f, fill=(*color, 255))
        y += b[3] - b[1] + gap
    return np.asarray(img)


class ArmLabel:
    """One arm's label: a picture node under its arm's frame (`prefix`), its foot at LABEL_Z over the arm."""

    def __init__(self, scene, prefix: str, color: tuple[int, int, int], height: float = HEIGHT):
        self.scene, self.prefix, self.color, self.height = scene, prefix, tuple(int(c) for c in color), height
        self.lines: tuple[str, ...] = ()
        self.handle = None
        self.size = (0.0, 0.0)  # [m] the card's width and height as drawn

    def show(self, lines: tuple[str, ...]) -> None:
        """Draw the lines (a new picture only where they changed)."""
        if lines == self.lines:
            return
        self.lines = lines
        img = card(lines, self.color)
        h = self.height * img.shape[0] / card(lines[:1], self.color).shape[0]
        w = h * img.shape[1] / img.shape[0]
        if w > MAX_WIDTH:  # a long name: the card narrower, never over the neighbour's
            w, h = MAX_WIDTH, MAX_WIDTH * img.shape[0] / img.shape[1]
        self.size = (w, h)
        if self.handle is None:
            self.handle = self.scene.add_image(f"{self.prefix}/label", img, render_width=w, render_height=h,
                                               format="png", wxyz=FACING, position=(LABEL_X, MID_Y, LABEL_Z + h / 2))
            return
        h0 = self.handle  # the same node, its picture, size and place anew (call inside server.atomic())
        h0.image, h0.render_width, h0.render_height, h0.position = img, w, h, (LABEL_X, MID_Y, LABEL_Z + h / 2)

    def recolor(self, color: tuple[int, int, int]) -> None:
        """Another colour (the arm's controller switched): the next `show` draws the picture anew in it."""
        r, g, b = (int(c) for c in color)
        if (r, g, b) != self.color:
            self.color, self.lines = (r, g, b), ()

    @property
    def text(self) -> str:
        """The first line: the controller's number and short name."""
        return self.lines[0] if self.lines else ""

    @property
    def visible(self) -> bool:
        return self.handle is not None and self.handle.visible

    @visible.setter
    def visible(self, on: bool) -> None:
        if self.handle is not None:
            self.handle.visible = on
