"""Vectorised renderers for Pendulum, CartPole and Acrobot frames, drawn the way gymnasium draws them.

Gymnasium draws each frame with pygame on a 500x500 (Pendulum, Acrobot) or 600x400 (CartPole) canvas and
would then have to resize it to 64x64, one frame at a time. Here the same shapes, in the same world
coordinates, colours and drawing order, are evaluated as signed distance fields directly on the
target pixel grid, for a whole batch of states at once. A pixel's coverage of a shape is
clip(1/2 - d, 0, 1) with d the signed distance (in pixels) of its centre to the shape's edge,
which is what area-averaging a much finer drawing gives for straight and gently curved edges;
boxes (cart, pole, track) use the exact overlap of the pixel footprint with the box along the
box's own axes, which stays right for bands thinner than a pixel.
tests/test_envs.py compares the result with gymnasium's own drawing downsampled to 64x64.

Thesis: Section 5.1 (frames without the Pendulum's action arrow, a wider CartPole pole); the Acrobot
is beyond the thesis.
"""
from __future__ import annotations

import numpy as np

WHITE = np.array([255.0, 255.0, 255.0])
PENDULUM_ROD = np.array([204.0, 77.0, 77.0])
PENDULUM_AXLE = np.array([0.0, 0.0, 0.0])
CART = np.array([0.0, 0.0, 0.0])
POLE = np.array([202.0, 152.0, 101.0])
POLE_AXLE = np.array([129.0, 132.0, 203.0])
TRACK = np.array([0.0, 0.0, 0.0])

# Pendulum (gymnasium pendulum.py): view +-2.2 units, rod 1 long and 0.2 wide with round caps,
# axle radius 0.05; the rod points along (-sin theta, cos theta), theta = 0 upright.
PENDULUM_VIEW = 2.2
ROD_LENGTH, ROD_HALF_WIDTH, PENDULUM_AXLE_RADIUS = 1.0, 0.1, 0.05

# CartPole (gymnasium cartpole.py at 125 px/m): cart 0.4 x 0.24 m centred on the track, axle
# 0.06 m above the track, pole 1 m long (2 x half-length 0.5) starting pole_width/2 below the
# axle, rotated by -theta, so it points along (sin theta, cos theta). Gymnasium's canvas is
# 4.8 m wide and 3.2 m high with the track 0.8 m above the bottom edge, which would cut off a
# hanging pole; here the canvas is square, 4.8 m x 4.8 m, with the track at mid height.
CARTPOLE_VIEW = 2.4
CART_HALF_WIDTH, CART_HALF_HEIGHT, AXLE_OFFSET = 0.2, 0.12, 0.06
POLE_LENGTH = 1.0
GYM_POLE_WIDTH = 0.08          # gymnasium's 10 px
TRACK_HALF_THICKNESS = 0.004   # gymnasium's 1 px line


def _grid(size: int, view: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Pixel-centre world coordinates (size, size) each, of the square [-view, view]^2, y up."""
    step = 2.0 * view / size
    centres = -view + (np.arange(size) + 0.5) * step
    return centres[None, :], centres[::-1, None], step                      # x (1, W), y (H, 1)


def _coverage(distance: np.ndarray, pixel: float) -> np.ndarray:
    return np.clip(0.5 - distance / pixel, 0.0, 1.0)


def _paint(image: np.ndarray, coverage: np.ndarray, colour: np.ndarray) -> np.ndarray:
    """Composite ``colour`` over image (B, H, W, 3) with coverage (B, H, W)."""
    c = coverage[..., None]
    return image * (1.0 - c) + colour * c


def _capsule_distance(x, y, ax, ay, bx, by, radius):
    """Signed distance of points (x, y) to the capsule of the segment a-b; a, b are (B, 1, 1)."""
    dx, dy = bx - ax, by - ay
    px, py = x - ax, y - ay
    t = np.clip((px * dx + py * dy) / np.maximum(dx * dx + dy * dy, 1e-12), 0.0, 1.0)
    return np.hypot(px - t * dx, py - t * dy) - radius


def _interval_coverage(t, lo, hi, pixel):
    """Fraction of the pixel footprint [t - p/2, t + p/2] inside [lo, hi] (exact for thin bands)."""
    return np.clip(np.minimum(t + 0.5 * pixel, hi) - np.maximum(t - 0.5 * pixel, lo), 0.0, None) / pixel


def _box_coverage(u, v, u0, u1, half_v, pixel):
    """Coverage of the box u0 <= u <= u1, |v| <= half_v, in the box's own axes (footprint aligned)."""
    return _interval_coverage(u, u0, u1, pixel) * _interval_coverage(v, -half_v, half_v, pixel)


def render_pendulum(thetas: np.ndarray, size: int = 64, chunk: int = 256) -> np.ndarray:
    """Frames of Pendulum states without the action arrow: thetas (B,) -> (B, size, size, 3) uint8."""
    thetas = np.asarray(thetas, dtype=np.float64).reshape(-1)
    x, y, pixel = _grid(size, PENDULUM_VIEW)
    out = np.empty((len(thetas), size, size, 3), dtype=np.uint8)
    for start in range(0, len(thetas), chunk):
        th = thetas[start:start + chunk, None, None]                        # (B, 1, 1)
        tip_x, tip_y = -ROD_LENGTH * np.sin(th), ROD_LENGTH * np.cos(th)
        image = np.broadcast_to(WHITE, (len(th), size, size, 3)).copy()
        rod = _capsule_distance(x, y, 0.0, 0.0, tip_x, tip_y, ROD_HALF_WIDTH)
        image = _paint(image, _coverage(rod, pixel), PENDULUM_ROD)
        axle = np.broadcast_to(np.hypot(x, y) - PENDULUM_AXLE_RADIUS, rod.shape)
        image = _paint(image, _coverage(axle, pixel), PENDULUM_AXLE)
        out[start:start + chunk] = np.rint(image).astype(np.uint8)
    return out


def render_cartpole(xs: np.ndarray, thetas: np.ndarray, size: int = 64, pole_width: float = 0.2,
                    chunk: int = 256) -> np.ndarray:
    """Frames of CartPole states: cart positions xs (B,), pole angles (B,) -> (B, size, size, 3) uint8.

    ``pole_width`` in metres (gymnasium: 0.08, i.e. about 1 px at 64x64; default 0.2, Section 5.1).
    """
    xs = np.asarray(xs, dtype=np.float64).reshape(-1)
    thetas = np.asarray(thetas, dtype=np.float64).reshape(-1)
    if xs.shape != thetas.shape:
        raise ValueError(f"xs and thetas must have the same length, got {xs.shape} and {thetas.shape}")
    x, y, pixel = _grid(size, CARTPOLE_VIEW)
    half_w = 0.5 * pole_width
    out = np.empty((len(xs), size, size, 3), dtype=np.uint8)
    for start in range(0, len(xs), chunk):
        cx = xs[start:start + chunk, None, None]                            # (B, 1, 1)
        th = thetas[start:start + chunk, None, None]
        image = np.broadcast_to(WHITE, (len(cx), size, size, 3)).copy()
        cart = _box_coverage(x - cx, np.broadcast_to(y, (1, size, 1)), -CART_HALF_WIDTH,
                             CART_HALF_WIDTH, CART_HALF_HEIGHT, pixel)             # (B, H, W)
        image = _paint(image, cart, CART)
        # the pole's own axes: u along (sin theta, cos theta) from the axle, v across it
        px, py = x - cx, y - AXLE_OFFSET
        u = px * np.sin(th) + py * np.cos(th)
        v = px * np.cos(th) - py * np.sin(th)
        pole = _box_coverage(u, v, -half_w, POLE_LENGTH - half_w, half_w, pixel)
        image = _paint(image, pole, POLE)
        image = _paint(image, _coverage(np.hypot(px, py) - half_w, pixel), POLE_AXLE)
        track = _interval_coverage(y, -TRACK_HALF_THICKNESS, TRACK_HALF_THICKNESS, pixel)
        image = _paint(image, np.broadcast_to(track, cart.shape), TRACK)
        out[start:start + chunk] = np.rint(image).astype(np.uint8)
    return out


# Acrobot (gymnasium acrobot.py): view +-(l1 + l2 + 0.2) = +-2.2 m, links 0.2 m wide from joint to
# joint, joints circles of radius 0.1 drawn over the link that starts there, a 1 px black line at
# height 1 (Acrobot-v1's goal height of the tip); link 1 points along (sin theta1, -cos theta1).
ACROBOT_LINK = np.array([0.0, 204.0, 204.0])
ACROBOT_JOINT = np.array([204.0, 204.0, 0.0])
ACROBOT_LINK_HALF_WIDTH, ACROBOT_JOINT_RADIUS, ACROBOT_LINE_HEIGHT = 0.1, 0.1, 1.0


def render_acrobot(theta1: np.ndarray, theta2: np.ndarray, size: int = 64, l1: float = 1.0,
                   l2: float = 1.0, chunk: int = 256) -> np.ndarray:
    """Frames of Acrobot states: angles theta1 (B,), theta2 (B,) -> (B, size, size, 3) uint8."""
    theta1 = np.asarray(theta1, dtype=np.float64).reshape(-1)
    theta2 = np.asarray(theta2, dtype=np.float64).reshape(-1)
    if theta1.shape != theta2.shape:
        raise ValueError(f"theta1 and theta2 must have the same length, got {theta1.shape} and {theta2.shape}")
    x, y, pixel = _grid(size, l1 + l2 + 0.2)
    out = np.empty((len(theta1), size, size, 3), dtype=np.uint8)
    for start in range(0, len(theta1), chunk):
        a1 = theta1[start:start + chunk, None, None]                        # (B, 1, 1)
        a12 = a1 + theta2[start:start + chunk, None, None]
        image = np.broadcast_to(WHITE, (len(a1), size, size, 3)).copy()
        line = _interval_coverage(y, ACROBOT_LINE_HEIGHT - TRACK_HALF_THICKNESS,
                                  ACROBOT_LINE_HEIGHT + TRACK_HALF_THICKNESS, pixel)
        image = _paint(image, np.broadcast_to(line * (np.abs(x) <= l1 + l2 + 0.2), image.shape[:3]), TRACK)
        joints = [(np.zeros_like(a1), np.zeros_like(a1), a1, l1)]
        joints.append((l1 * np.sin(a1), -l1 * np.cos(a1), a12, l2))
        for jx, jy, angle, length in joints:
            px, py = x - jx, y - jy
            u = px * np.sin(angle) - py * np.cos(angle)                     # along the link
            v = px * np.cos(angle) + py * np.sin(angle)                     # across it
            link = _box_coverage(u, v, 0.0, length, ACROBOT_LINK_HALF_WIDTH, pixel)
            image = _paint(image, link, ACROBOT_LINK)
            image = _paint(image, _coverage(np.hypot(px, py) - ACROBOT_JOINT_RADIUS, pixel), ACROBOT_JOINT)
        out[start:start + chunk] = np.rint(image).astype(np.uint8)
    return out
