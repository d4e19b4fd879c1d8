"""pygame (pygame-ce) drawing of scenarios, cars, planned paths and travelled traces.

Frames are drawn on an off-screen :class:`pygame.Surface`, so ``rgb_array`` rendering
needs no display and works whether ``SDL_VIDEODRIVER`` is unset or ``"offscreen"`` (do
not use ``"dummy"`` for windows: it shows black frames). Only :class:`HumanWindow`
opens a display.

Drawn: the workspace bounds as the lot surface, obstacles, the goal footprint (green
outline), the travelled trace (light blue), an optional path overlay (orange), and the
car footprint (blue, yellow front band, dark dot at the rear-axle reference point).
World x points right and y up; 1 px = 1 / ``scale`` m.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from park_env.kinematics import footprint_corners
from park_env.scenario import Scenario

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")  # no banner on stdout
import pygame  # noqa: E402

Colour = tuple[int, int, int]


@dataclass(frozen=True)
class RenderStyle:
    """Colours (RGB) and line widths (px) of a drawing."""

    background: Colour = (60, 63, 70)
    lot: Colour = (214, 216, 220)
    bounds_edge: Colour = (30, 30, 34)
    obstacle: Colour = (105, 108, 120)
    obstacle_edge: Colour = (40, 42, 48)
    goal_fill: Colour = (186, 230, 190)
    goal_edge: Colour = (30, 150, 60)
    car: Colour = (45, 105, 215)
    car_edge: Colour = (15, 35, 90)
    car_front: Colour = (250, 205, 40)
    ghost_edge: Colour = (90, 130, 210)
    reference: Colour = (20, 20, 20)
    path: Colour = (240, 115, 20)
    trace: Colour = (70, 170, 240)
    path_width: int = 3
    trace_width: int = 2


class ScenarioRenderer:
    """Draws one scenario; the static layer (lot, obstacles, goal) is drawn once.

    Args:
        scenario: what to draw.
        size: frame (width, height) in pixels.
        style: colours and widths.
        margin: empty border around the drawn extent, as a fraction of its size.
    """

    def __init__(
        self,
        scenario: Scenario,
        size: tuple[int, int] = (640, 480),
        style: RenderStyle | None = None,
        margin: float = 0.04,
    ) -> None:
        width, height = int(size[0]), int(size[1])
        if width < 16 or height < 16:
            raise ValueError(f"render size must be at least 16 x 16 px, got {size}")
        self.scenario = scenario
        self.size = (width, height)
        self.style = style or RenderStyle()
        xmin, ymin, xmax, ymax = _extent(scenario)
        pad_x, pad_y = margin * (xmax - xmin), margin * (ymax - ymin)
        xmin, xmax, ymin, ymax = xmin - pad_x, xmax + pad_x, ymin - pad_y, ymax + pad_y
        self.scale = min(width / (xmax - xmin), height / (ymax - ymin))  # px per m
        # Centre the extent in the frame.
        self._x0 = (xmin + xmax) / 2 - width / (2 * self.scale)
        self._y1 = (ymin + ymax) / 2 + height / (2 * self.scale)
        self._static = self._draw_static()

    # ------------------------------------------------------------------ transforms
    def to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """World points (..., 2) in m to pixel coordinates (..., 2) (float)."""
        xy = np.asarray(xy, dtype=float)
        return np.stack(
            [(xy[..., 0] - self._x0) * self.scale, (self._y1 - xy[..., 1]) * self.scale], axis=-1
        )

    def _points(self, xy: np.ndarray) -> list[tuple[float, float]]:
        return [tuple(p) for p in self.to_pixels(xy).tolist()]

    # ------------------------------------------------------------------ layers
    def _draw_static(self) -> pygame.Surface:
        st, sc = self.style, self.scenario
        surface = pygame.Surface(self.size)
        if sc.bounds is not None:
            surface.fill(st.background)
            x0, y0, x1, y1 = sc.bounds
            box = self._points(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]))
            pygame.draw.polygon(surface, st.lot, box)
            pygame.draw.polygon(surface, st.bounds_edge, box, width=2)
        else:
            surface.fill(st.lot)
        for poly in sc.obstacles:
            points = self._points(np.asarray(poly))
            pygame.draw.polygon(surface, st.obstacle, points)
            pygame.draw.polygon(surface, st.obstacle_edge, points, width=1)
        goal = np.asarray(sc.goal, dtype=float)
        corners = self._points(footprint_corners(sc.vehicle, goal))
        pygame.draw.polygon(surface, st.goal_fill, corners)
        pygame.draw.polygon(surface, st.goal_edge, corners, width=2)
        pygame.draw.line(surface, st.goal_edge, corners[1], corners[2], width=4)  # goal front
        self._draw_reference(surface, goal, st.goal_edge)
        return surface

    def _draw_reference(self, surface: pygame.Surface, pose: np.ndarray, colour: Colour) -> None:
        centre = self._points(pose[None, :2])[0]
        radius = max(2, round(0.12 * self.scale * self.scenario.vehicle.width))
        pygame.draw.circle(surface, colour, centre, radius)

    def draw_car(self, surface: pygame.Surface, pose: np.ndarray, ghost: bool = False) -> None:
        """Draw the footprint at ``pose`` (x, y, heading); ``ghost``: outline only."""
        st, vehicle = self.style, self.scenario.vehicle
        pose = np.asarray(pose, dtype=float)
        corners = footprint_corners(vehicle, pose)  # rear-right, front-right, front-left, rear-left
        points = self._points(corners)
        if ghost:
            pygame.draw.polygon(surface, st.ghost_edge, points, width=1)
            return
        pygame.draw.polygon(surface, st.car, points)
        # Front band: the last 18 % of the body length, in the front colour.
        back = corners[[1, 2]] + 0.18 * (corners[[0, 3]] - corners[[1, 2]])
        band = self._points(np.array([corners[1], corners[2], back[1], back[0]]))
        pygame.draw.polygon(surface, st.car_front, band)
        pygame.draw.polygon(surface, st.car_edge, points, width=2)
        self._draw_reference(surface, pose, st.reference)

    def _draw_line(
        self, surface: pygame.Surface, xy: np.ndarray, colour: Colour, width: int
    ) -> None:
        xy = np.asarray(xy, dtype=float)
        if xy.ndim != 2 or len(xy) < 2:
            return
        pygame.draw.lines(surface, colour, False, self._points(xy[:, :2]), width=width)

    def draw(
        self,
        poses: np.ndarray | None = None,
        path: np.ndarray | None = None,
        trace: np.ndarray | None = None,
    ) -> pygame.Surface:
        """A new frame: static layer, trace, path, then the car at every pose.

        Args:
            poses: (3,) or (N, 3) rear-axle poses (m, m, rad); with several, all but the
                last are drawn as outlines. ``None``: the scenario's start.
            path: (N, >=2) planned path (x, y in m) drawn as a line.
            trace: (N, 2) travelled positions (m) drawn as a line.
        """
        surface = self._static.copy()
        if trace is not None:
            self._draw_line(surface, trace, self.style.trace, self.style.trace_width)
        if path is not None:
            self._draw_line(surface, path, self.style.path, self.style.path_width)
        poses = np.asarray(self.scenario.start if poses is None else poses, dtype=float)
        poses = poses.reshape(-1, 3)
        for pose in poses[:-1]:
            self.draw_car(surface, pose, ghost=True)
        if len(poses):
            self.draw_car(surface, poses[-1])
        return surface

    @staticmethod
    def to_array(surface: pygame.Surface) -> np.ndarray:
        """An (H, W, 3) uint8 copy of a surface."""
        width, height = surface.get_size()
        data = pygame.image.tobytes(surface, "RGB")
        return np.frombuffer(data, dtype=np.uint8).reshape(height, width, 3).copy()


class HumanWindow:
    """A pygame window that shows frames at a given rate (opens a display)."""

    def __init__(self, size: tuple[int, int], title: str = "park_env") -> None:
        pygame.display.init()
        self._screen = pygame.display.set_mode(size)
        pygame.display.set_caption(title)
        self._clock = pygame.time.Clock()

    def show(self, surface: pygame.Surface, fps: float | None = None) -> None:
        """Blit a frame, process window events, and wait to keep ``fps`` (frames/s)."""
        pygame.event.pump()
        self._screen.blit(surface, (0, 0))
        pygame.display.flip()
        if fps:
            self._clock.tick(fps)

    def close(self) -> None:
        pygame.display.quit()


def _extent(scenario: Scenario) -> tuple[float, float, float, float]:
    """World box (xmin, ymin, xmax, ymax) to draw: the bounds, obstacles, start and goal."""
    pieces = [footprint_corners(scenario.vehicle, np.array([scenario.start, scenario.goal]))
              .reshape(-1, 2)]
    pieces += [np.asarray(p, dtype=float) for p in scenario.obstacles]
    if scenario.bounds is not None:
        pieces.append(np.reshape(scenario.bounds, (2, 2)))
    points = np.vstack(pieces)
    (xmin, ymin), (xmax, ymax) = points.min(axis=0), points.max(axis=0)
    side = max(xmax - xmin, ymax - ymin, 1.0)
    grow_x, grow_y = max(0.0, 0.1 * side - (xmax - xmin)), max(0.0, 0.1 * side - (ymax - ymin))
    return xmin - grow_x / 2, ymin - grow_y / 2, xmax + grow_x / 2, ymax + grow_y / 2


def render_scenario(
    scenario: Scenario,
    poses: np.ndarray | Sequence[float] | None = None,
    path: np.ndarray | None = None,
    trace: np.ndarray | None = None,
    size: tuple[int, int] = (640, 480),
    style: RenderStyle | None = None,
) -> np.ndarray:
    """A picture of a scenario without an env: an (H, W, 3) uint8 array.

    Args:
        scenario: the layout, start and goal.
        poses: car pose(s) (3,) or (N, 3) (m, m, rad); several poses draw the last one solid
            and the others as outlines (e.g. a trajectory's footprints). ``None``: the start.
        path: (N, >=2) path to draw (x, y in m).
        trace: (N, 2) travelled positions (m).
        size: (width, height) in pixels.
        style: colours and widths.
    """
    renderer = ScenarioRenderer(scenario, size=size, style=style)
    return renderer.to_array(renderer.draw(poses=poses, path=path, trace=trace))


def save_png(frame: np.ndarray, path: str | Path) -> Path:
    """Write an (H, W, 3) uint8 frame as a PNG (via pygame); returns the path."""
    frame = np.ascontiguousarray(frame, dtype=np.uint8)
    if frame.ndim != 3 or frame.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) frame, got shape {frame.shape}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    height, width, _ = frame.shape
    surface = pygame.image.frombytes(frame.tobytes(), (width, height), "RGB")
    pygame.image.save(surface, str(path))
    return path
