#!/usr/bin/env python3
"""Scenes rendered by code that shares nothing with plumb's simulator, as datasets (INTERFACES.md §3).

Why: plumb's extractor was built against its own renderer (libs/sim). This one is written from
the conventions of INTERFACES.md §1 alone and forms the image differently: rays through
supersampled pixels (3×3 per pixel, box-averaged), a cylinder lit by a sun (Lambert plus a
specular sheen), the sRGB transfer curve (not a power), Poisson–Gaussian sensor noise in
electrons before the curve, a Gaussian or a one-sided PSF by FFT-free separable passes, and JPEG
through Pillow (libjpeg, 4:2:0). The frames are stored as PNG, as the dataset format asks.

A case may move: a swell on roll and pitch (`motion`), each frame rendered at its own time and
the attitude written from the same motion; with `readout_ms`, a rolling shutter, each band of 4
rows cast at its own pose (the middle row's the frame's), stated in the rig as plumb takes it.

Usage: tools/independent-render.py OUT_DIR [--case NAME ...] [--frames N]
then:  target/release/plumb replay OUT_DIR/NAME --out OUT   (summary.json has the errors)

Needs numpy and Pillow (`pip install numpy pillow`); not used by the build or the tests.
"""

import argparse
import io
import json
import math
import os
import zlib

import numpy as np
from PIL import Image

# Each case: what the crew might point the cameras at. Lengths in mm, angles in degrees.
CASES = {
    # A plain grey pile, sRGB, no compression: the baseline of this renderer.
    "clean": dict(size=(1536, 2048), f=3600.0, pile_d=5500.0, top=24000.0, incl=0.6, azim=40.0,
                  S=30000.0, theta=90.0, cam_h=12000.0, aim_h=11000.0, paint=(0.45, 0.45, 0.47),
                  sun_az=210.0, sun_el=35.0, ambient=0.35, blur=0.9, jpeg=None),
    # A yellow pile through JPEG q70 4:2:0 over a busy sea.
    "yellow_jpeg70": dict(size=(1536, 2048), f=3400.0, pile_d=6000.0, top=22000.0, incl=1.1, azim=130.0,
                          S=28000.0, theta=80.0, cam_h=10000.0, aim_h=10000.0, paint=(0.75, 0.6, 0.08),
                          sun_az=300.0, sun_el=40.0, ambient=0.3, blur=1.0, jpeg=70, sea_texture=0.06),
    # A hammer's sleeve over the top, far towers beside the pile, a crane wire near a limb.
    "sleeve_towers_wire": dict(size=(1536, 2048), f=3500.0, pile_d=5000.0, top=23000.0, incl=0.4, azim=250.0,
                               S=30000.0, theta=90.0, cam_h=12000.0, aim_h=12000.0, paint=(0.8, 0.35, 0.05),
                               sun_az=180.0, sun_el=30.0, ambient=0.35, blur=0.9, jpeg=85,
                               sleeve=dict(d=7500.0, height=4000.0, paint=(0.12, 0.12, 0.13)),
                               towers_view=[("left", 500000.0, -60000.0, 4500.0, 110000.0),
                                            ("right", 600000.0, 45000.0, 4500.0, 110000.0)],
                               wire=dict(offset=(4200.0, 2500.0), d=60.0)),
    # Sun from the side: one limb in shade, nearly the sea's level; JPEG q80.
    "shaded_limb": dict(size=(1536, 2048), f=3600.0, pile_d=5500.0, top=24000.0, incl=0.8, azim=300.0,
                        S=30000.0, theta=90.0, cam_h=12000.0, aim_h=11000.0, paint=(0.5, 0.5, 0.52),
                        sun_az=0.0, sun_el=25.0, ambient=0.22, blur=1.0, jpeg=80, sea=(0.07, 0.11, 0.12)),
    # A heeled, trimmed, turned vessel, a steeper pile, and a one-sided blur (a smeared lens).
    "heeled_vessel_coma": dict(size=(1536, 2048), f=3500.0, pile_d=6000.0, top=22000.0, incl=1.6, azim=75.0,
                               S=30000.0, theta=90.0, cam_h=12000.0, aim_h=11000.0, paint=(0.7, 0.7, 0.72),
                               sun_az=160.0, sun_el=45.0, ambient=0.35, blur=0.7, tail=(0.8, 20.0), jpeg=None,
                               vessel=(1.5, -0.8, 40.0)),
    # The issue's cluttered scene: a sleeve wider than the pile over its top, turbine towers far
    # behind beside the pile, a yellow pile whose shaded limb is near the sea's level, mild
    # distortion, 1024×1536 with the pile half the frame wide.
    "issue_cluttered": dict(size=(1024, 1536), f=2600.0, pile_d=6000.0, top=21000.0, incl=0.7, azim=100.0,
                            S=21000.0, theta=90.0, cam_h=11000.0, aim_h=10000.0, paint=(0.75, 0.6, 0.08),
                            sun_az=20.0, sun_el=30.0, ambient=0.2, blur=1.0, jpeg=80,
                            sleeve=dict(d=8000.0, height=3500.0, paint=(0.2, 0.2, 0.21)),
                            towers_view=[("left", 700000.0, -120000.0, 6000.0, 120000.0),
                                         ("left", 900000.0, 95000.0, 6000.0, 120000.0),
                                         ("right", 800000.0, 100000.0, 6000.0, 120000.0)]),
    # A crane wire hanging at a slant 3 m behind the pile, ~20 px outside the right limb (in the
    # right view) at the water line, closing on it until it touches at ~14 m and goes behind it.
    "slanted_wire_near_limb": dict(size=(1536, 2048), f=3600.0, pile_d=5500.0, top=24000.0, incl=0.5, azim=20.0,
                                   S=30000.0, theta=90.0, cam_h=12000.0, aim_h=11000.0, paint=(0.8, 0.35, 0.05),
                                   sun_az=200.0, sun_el=35.0, ambient=0.35, blur=0.9, jpeg=85,
                                   wire=dict(offset=(0.0, 4243.0), d=50.0,
                                             tilt=(1.0, 225.0))),
    # Another rig: different lenses, heights and rolls left and right, a vessel turned 120°
    # with a list, a steep pile.
    "uneven_rig": dict(size=(2048, 1536), f=3000.0, f_right=3900.0, pile_d=7000.0, top=26000.0, incl=2.4,
                       azim=160.0, S=34000.0, theta=100.0, cam_h=(9000.0, 15000.0), aim_h=12000.0,
                       cam_roll=(-1.5, 2.0), paint=(0.3, 0.42, 0.3), sun_az=90.0, sun_el=50.0, ambient=0.35,
                       blur=1.1, jpeg=90, vessel=(-0.9, 0.6, 120.0)),
    # A small far pile on a 2 Mpx camera, JPEG q75.
    "small_far": dict(size=(1080, 1920), f=2600.0, pile_d=5000.0, top=24000.0, incl=0.9, azim=200.0,
                      S=60000.0, theta=70.0, cam_h=14000.0, aim_h=10000.0, paint=(0.55, 0.55, 0.58),
                      sun_az=170.0, sun_el=35.0, ambient=0.35, blur=0.9, jpeg=75),
}


# A vessel rolling ±2° (6 s) and pitching ±0.8° (8 s), seen by cameras 14 m up looking down,
# through rolling shutters (30 ms, first row to last; the rig says so) and, as the control, the
# same swell through global shutters.
CASES["rolling_shutter_swell"] = dict(size=(1536, 2048), f=3600.0, pile_d=5500.0, top=24000.0, incl=0.7,
                                      azim=150.0, S=28000.0, theta=90.0, cam_h=14000.0, aim_h=8000.0,
                                      paint=(0.5, 0.5, 0.52), sun_az=230.0, sun_el=35.0, ambient=0.35,
                                      blur=0.9, jpeg=85, motion=dict(roll=(2.0, 6.0), pitch=(0.8, 8.0)),
                                      readout_ms=30.0)
CASES["global_shutter_swell"] = {k: v for k, v in CASES["rolling_shutter_swell"].items() if k != "readout_ms"}
# The same swell and shutter with the left camera's landscape sensor on its side: its rows, and
# so its readout, run along the pile.
CASES["rolling_shutter_on_its_side"] = dict(CASES["rolling_shutter_swell"], size=(2048, 1536), cam_roll=(90.0, 0.0))

# Cameras mounted as found on vessels: a landscape sensor on its side, to see the tall pile
# along its long side, and one hung upside down under a deck; then both on their sides, one a
# degree and a half off square.
CASES["side_and_hung"] = dict(size=(2048, 1536), f=3600.0, pile_d=5500.0, top=24000.0, incl=0.9, azim=60.0,
                              S=30000.0, theta=90.0, cam_h=12000.0, aim_h=11000.0, cam_roll=(90.0, 180.0),
                              paint=(0.5, 0.5, 0.52), sun_az=230.0, sun_el=35.0, ambient=0.35, blur=0.9,
                              jpeg=85)
CASES["both_on_their_sides"] = dict(CASES["side_and_hung"], cam_roll=(-90.0, 88.5), incl=1.3, azim=285.0,
                                    sleeve=dict(d=7500.0, height=4000.0, paint=(0.12, 0.12, 0.13)))


# The same wire with the pile leaning a quarter turn away, and the control: the same scene
# without the wire.
CASES["slanted_wire_near_limb_110"] = dict(CASES["slanted_wire_near_limb"], azim=110.0)
CASES["slanted_wire_control"] = {k: v for k, v in CASES["slanted_wire_near_limb"].items() if k != "wire"}


def rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def global_from_hull(roll, pitch, yaw):
    """R_sg = Rz(yaw)·Ry(pitch)·Rx(roll) (INTERFACES.md §1)."""
    return rot_z(math.radians(yaw)) @ rot_y(math.radians(pitch)) @ rot_x(math.radians(roll))


def look_at(eye, target, roll_deg=0.0):
    """Rows: the camera's x (right), y (down), z (forward) in hull coordinates; rolled about z."""
    z = target - eye
    z = z / np.linalg.norm(z)
    x = np.cross(z, np.array([0.0, 0.0, 1.0]))
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = math.cos(math.radians(roll_deg)), math.sin(math.radians(roll_deg))
    return np.stack([c * x + s * y, -s * x + c * y, z])


def undistort(xd, yd, k):
    """Normalised coordinates whose OpenCV distortion [k1, k2, p1, p2, k3] gives (xd, yd)."""
    k1, k2, p1, p2, k3 = k
    x, y = xd.copy(), yd.copy()
    for _ in range(12):
        r2 = x * x + y * y
        radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 ** 3
        dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        x = (xd - dx) / radial
        y = (yd - dy) / radial
    return x, y


def hit_cylinder(o, d, base, axis, radius, z_lo, z_hi):
    """Ray parameter of the first hit of an infinite cylinder (point base, unit axis), kept where
    the hit's height z lies in [z_lo, z_hi]; inf elsewhere. Also the hit's outward normal (NaN
    where there is no hit)."""
    with np.errstate(invalid="ignore"):
        return _hit_cylinder(o, d, base, axis, radius, z_lo, z_hi)


def _hit_cylinder(o, d, base, axis, radius, z_lo, z_hi):
    w = o - base
    dp = d - np.outer(d @ axis, axis)
    wp = w - np.outer(w @ axis, axis)
    a = np.einsum("ij,ij->i", dp, dp)
    b = 2 * np.einsum("ij,ij->i", dp, wp)
    c = np.einsum("ij,ij->i", wp, wp) - radius * radius
    disc = b * b - 4 * a * c
    t = np.full(len(d), np.inf)
    ok = (disc >= 0) & (a > 0)
    sq = np.sqrt(np.where(ok, disc, 0))
    t1 = np.where(ok, (-b - sq) / (2 * np.where(a > 0, a, 1)), np.inf)
    p = o + d * t1[:, None]
    inside = ok & (t1 > 0) & (p[:, 2] >= z_lo) & (p[:, 2] <= z_hi)
    t[inside] = t1[inside]
    pn = p - base
    n = pn - np.outer(pn @ axis, axis)
    n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    return t, n


def render_linear(case, cam):
    """Linear radiance (0..~1, RGB) of one camera's view, 3×3 supersampled."""
    w, h = case["size"]
    fx = fy = cam["f"]
    cx, cy = (w - 1) / 2 + cam["dc"][0], (h - 1) / 2 + cam["dc"][1]
    k = cam["dist"]
    r_sg = cam["r_sg"]
    origin_g = r_sg @ cam["eye"]
    rows_to_g = r_sg @ cam["R"].T  # camera → hull → global
    # A moving vessel seen through a rolling shutter: each band of rows at its own time.
    pose_at_row = cam.get("pose_at_row")
    incl, azim = math.radians(case["incl"]), math.radians(case["azim"])
    axis = np.array([math.sin(incl) * math.cos(azim), math.sin(incl) * math.sin(azim), math.cos(incl)])
    base = np.array([0.0, case["S"], 0.0])  # the axis crosses the water line here (global)
    radius = case["pile_d"] / 2
    sun_az, sun_el = math.radians(case["sun_az"]), math.radians(case["sun_el"])
    sun = np.array([math.cos(sun_el) * math.cos(sun_az), math.cos(sun_el) * math.sin(sun_az), math.sin(sun_el)])
    paint = np.array(case["paint"])
    sea = np.array(case.get("sea", (0.08, 0.14, 0.16)))
    sea_tex = case.get("sea_texture", 0.03)
    out = np.zeros((h, w, 3))
    sub = (np.arange(3) - 1) / 3.0
    su, sv = np.meshgrid(sub, sub)
    su, sv = su.ravel(), sv.ravel()
    chunk = 4 if pose_at_row else 32
    for v0 in range(0, h, chunk):
        v1 = min(h, v0 + chunk)
        if pose_at_row:
            r_sg = pose_at_row(0.5 * (v0 + v1 - 1))
            origin_g = r_sg @ cam["eye"]
            rows_to_g = r_sg @ cam["R"].T
        vv, uu = np.mgrid[v0:v1, 0:w]
        u = (uu[..., None] + su).ravel()
        v = (vv[..., None] + sv).ravel()
        x, y = undistort((u - cx) / fx, (v - cy) / fy, k)
        d_cam = np.stack([x, y, np.ones_like(x)], axis=1)
        d = d_cam @ rows_to_g.T
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        o = np.broadcast_to(origin_g, d.shape)
        n_rays = len(d)
        best = np.full(n_rays, np.inf)
        colour = np.zeros((n_rays, 3))
        # Sky: brighter towards the horizon, bluish.
        el = np.arcsin(np.clip(d[:, 2], -1, 1))
        sky = np.array([0.62, 0.72, 0.85])[None, :] * (0.75 + 0.25 * np.exp(-np.maximum(el, 0) / 0.25))[:, None]
        colour[:] = sky
        # Sea: the plane z = 0, with waves.
        t_sea = np.where(d[:, 2] < -1e-9, -o[:, 2] / np.where(d[:, 2] < -1e-9, d[:, 2], -1), np.inf)
        hit = t_sea < best
        p = o + d * np.where(np.isfinite(t_sea), t_sea, 0)[:, None]
        waves = (np.sin(p[:, 0] / 1300.0 + 0.3 * np.sin(p[:, 1] / 2100.0)) * np.sin(p[:, 1] / 900.0)
                 + 0.5 * np.sin((p[:, 0] + p[:, 1]) / 470.0))
        sea_c = sea[None, :] * (1 + sea_tex / max(sea.mean(), 1e-3) * waves[:, None] * 0.5)
        colour[hit] = sea_c[hit]
        best = np.where(hit, t_sea, best)
        # Far towers (vertical, global), white-grey.
        for (tx, ty, td, th) in case.get("towers", []) + cam.get("towers", []):
            t, n = hit_cylinder(o, d, np.array([tx, ty, 0.0]), np.array([0.0, 0.0, 1.0]), td / 2, 0.0, th)
            hit = t < best
            shade = 0.55 + 0.35 * np.clip(n @ sun, 0, 1)
            colour[hit] = (np.array([0.8, 0.8, 0.82])[None, :] * shade[:, None])[hit]
            best = np.where(hit, t, best)
        # A wire: a thin vertical line behind the pile, beside a limb.
        if "wire" in case:
            wx, wy = case["wire"]["offset"]
            tilt, tilt_az = (math.radians(a) for a in case["wire"].get("tilt", (0.0, 0.0)))
            wire_axis = np.array([math.sin(tilt) * math.cos(tilt_az), math.sin(tilt) * math.sin(tilt_az), math.cos(tilt)])
            t, _ = hit_cylinder(o, d, base + np.array([wx, wy, 0.0]), wire_axis,
                                case["wire"]["d"] / 2, 0.0, case["top"] + 15000.0)
            hit = t < best
            colour[hit] = 0.05
            best = np.where(hit, t, best)
        # The pile, and a sleeve over its top (coaxial, wider).
        parts = [(radius, -1e9, case["top"], paint)]
        if "sleeve" in case:
            sl = case["sleeve"]
            parts.append((sl["d"] / 2, case["top"] - sl["height"], case["top"] + 800.0, np.array(sl["paint"])))
        for (rad, z_lo, z_hi, pc) in parts:
            t, n = hit_cylinder(o, d, base, axis, rad, z_lo, z_hi)
            hit = t < best
            lam = np.clip(n @ sun, 0, 1)
            view = -d
            half = sun[None, :] + view
            half = half / np.linalg.norm(half, axis=1, keepdims=True)
            spec = 0.08 * np.clip(np.einsum("ij,ij->i", n, half), 0, 1) ** 40
            ambient = case["ambient"]
            c = pc[None, :] * (ambient + (1 - ambient) * lam)[:, None] + spec[:, None]
            colour[hit] = c[hit]
            best = np.where(hit, t, best)
        out[v0:v1] = colour.reshape(v1 - v0, w, 9, 3).mean(axis=2)
    return out


def blur(img, sigma, tail=None):
    """A Gaussian PSF of `sigma` px, then (optionally) a one-sided exponential tail (length px,
    direction °)."""
    def conv1d(a, kernel, axis):
        r = len(kernel) // 2
        pad = [(0, 0)] * a.ndim
        pad[axis] = (r, r)
        ap = np.pad(a, pad, mode="edge")
        outp = np.zeros_like(a)
        for i, kv in enumerate(kernel):
            sl = [slice(None)] * a.ndim
            sl[axis] = slice(i, i + a.shape[axis])
            outp += kv * ap[tuple(sl)]
        return outp

    if sigma > 0:
        r = int(math.ceil(4 * sigma))
        x = np.arange(-r, r + 1)
        g = np.exp(-0.5 * (x / sigma) ** 2)
        g /= g.sum()
        img = conv1d(conv1d(img, g, 0), g, 1)
    if tail:
        length, ang = tail
        ca, sa = math.cos(math.radians(ang)), math.sin(math.radians(ang))
        acc = np.zeros_like(img)
        total = 0.0
        steps = int(math.ceil(4 * length * 4))
        for i in range(steps + 1):
            t = 4 * length * i / steps
            wgt = math.exp(-t / length)
            du, dv = t * ca, t * sa
            iu, iv = int(math.floor(du)), int(math.floor(dv))
            fu, fv = du - iu, dv - iv
            for (ou, ov, ww) in [(iu, iv, (1 - fu) * (1 - fv)), (iu + 1, iv, fu * (1 - fv)),
                                 (iu, iv + 1, (1 - fu) * fv), (iu + 1, iv + 1, fu * fv)]:
                acc += wgt * ww * np.roll(np.roll(img, ov, axis=0), ou, axis=1)
            total += wgt
        img = acc / total
    return img


def srgb(lin):
    lin = np.clip(lin, 0, 1)
    return np.where(lin <= 0.0031308, 12.92 * lin, 1.055 * np.power(lin, 1 / 2.4) - 0.055)


def expose(lin, rng, full_well=12000.0, read_e=6.0):
    """Poisson–Gaussian noise in electrons, then the sRGB curve, 8 bits."""
    e = rng.poisson(np.clip(lin, 0, 1) * full_well).astype(np.float64) + rng.normal(0, read_e, lin.shape)
    return np.clip(np.round(srgb(e / full_well) * 255), 0, 255).astype(np.uint8)


def write_dataset(root, name, case, frames):
    w, h = case["size"]
    ds = os.path.join(root, name)
    os.makedirs(os.path.join(ds, "frames"), exist_ok=True)
    theta = math.radians(case["theta"])
    half_base = case["S"] * math.tan(theta / 2)
    aim = np.array([0.0, case["S"], case["aim_h"]])
    roll, pitch, yaw = case.get("vessel", (0.0, 0.0, 0.0))
    r_sg = global_from_hull(roll, pitch, yaw)
    cams = {}
    heights = case["cam_h"] if isinstance(case["cam_h"], tuple) else (case["cam_h"], case["cam_h"])
    rolls = case.get("cam_roll", (0.0, 0.0))
    focal = (case["f"], case.get("f_right", case["f"]))
    for i, (name_c, sx, dc, dist) in enumerate([("left", -1, (6.3, -4.1), [-0.04, 0.01, 0.0004, -0.0002, 0.0]),
                                                ("right", 1, (-3.7, 5.2), [0.02, -0.005, -0.0003, 0.0003, 0.0])]):
        eye = np.array([sx * half_base, 0.0, heights[i]])
        # The hull frame: the pile is ahead (+Y) while level; R and t as the rig file wants them.
        # The cameras were aimed at the pile with the vessel as it is.
        aim_hull = r_sg.T @ aim
        R = look_at(eye, aim_hull, rolls[i])
        # Towers placed along this camera's view: (distance ahead, offset to the right), global.
        towers = []
        for (c, ahead, lateral, td, th) in case.get("towers_view", []):
            if c != name_c:
                continue
            e_g = r_sg @ eye
            fwd = r_sg @ R[2]
            fwd = np.array([fwd[0], fwd[1], 0.0]) / np.hypot(fwd[0], fwd[1])
            right = np.array([fwd[1], -fwd[0], 0.0])
            p = e_g + ahead * fwd + lateral * right
            towers.append((p[0], p[1], td, th))
        cams[name_c] = dict(eye=eye, R=R, dc=dc, dist=dist, r_sg=r_sg, f=focal[i], towers=towers)
    with open(os.path.join(ds, "rig.toml"), "w") as f:
        f.write(f"# Rendered by tools/independent-render.py, case {name}.\n")
        for n, c in cams.items():
            cx, cy = (w - 1) / 2 + c["dc"][0], (h - 1) / 2 + c["dc"][1]
            t = -c["R"] @ c["eye"]
            f.write(f"\n[cameras.{n}]\nwidth = {w}\nheight = {h}\nfx = {c['f']}\nfy = {c['f']}\n")
            f.write(f"cx = {cx}\ncy = {cy}\ndist = [{', '.join(repr(x) for x in c['dist'])}]\n")
            f.write("R_hull_cam = [" + ", ".join(repr(float(x)) for x in c["R"].ravel()) + "]\n")
            f.write("t_hull_cam_mm = [" + ", ".join(repr(float(x)) for x in t) + "]\n")
    t0 = 1_800_000_000_000_000_000
    period = 100_000_000
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    motion = case.get("motion")
    readout_s = case.get("readout_ms", 0.0) / 1e3

    def vessel_at(t_s):
        """The vessel's attitude at t_s: its list and heading, and a swell on roll and pitch."""
        r, p = roll, pitch
        if motion:
            r += motion["roll"][0] * math.sin(2 * math.pi * t_s / motion["roll"][1])
            p += motion["pitch"][0] * math.sin(2 * math.pi * t_s / motion["pitch"][1] + 0.7)
        return r, p, yaw

    if readout_s > 0:
        # A rolling shutter, stated as plumb's rig takes it: row 0 exposed this long before the last.
        text = open(os.path.join(ds, "rig.toml")).read()
        text = text.replace("\nt_hull_cam_mm", f"\nreadout_ms = {1e3 * readout_s}\nt_hull_cam_mm")
        open(os.path.join(ds, "rig.toml"), "w").write(text)

    def linear_at(c, t_s):
        if not motion:
            return blur(render_linear(case, c), case["blur"], case.get("tail"))
        pose = lambda v: global_from_hull(*vessel_at(t_s + (v / (h - 1) - 0.5) * readout_s))
        return blur(render_linear(case, dict(c, pose_at_row=pose)), case["blur"], case.get("tail"))

    lin = {n: linear_at(c, 0.0) for n, c in cams.items()}
    rows = ["t_ns,camera,file"]
    for i in range(frames):
        if motion and i > 0:
            lin = {n: linear_at(c, i * period / 1e9) for n, c in cams.items()}
        for n in cams:
            img = expose(lin[n], rng)
            path = os.path.join("frames", f"{n}_{i:04d}.png")
            pil = Image.fromarray(img, "RGB")
            if case.get("jpeg"):
                buf = io.BytesIO()
                pil.save(buf, "JPEG", quality=case["jpeg"])  # Pillow's default: 4:2:0
                pil = Image.open(io.BytesIO(buf.getvalue())).convert("RGB")
            pil.save(os.path.join(ds, path))
            rows.append(f"{t0 + i * period},{n},{path}")
    with open(os.path.join(ds, "frames.csv"), "w") as f:
        f.write("\n".join(rows) + "\n")
    with open(os.path.join(ds, "attitude.csv"), "w") as f:
        f.write("t_ns,roll_deg,pitch_deg,yaw_deg\n")
        for j in range(-5, frames * 5 + 10):
            r, p, y = vessel_at(j * 0.02)
            f.write(f"{t0 + j * 20_000_000},{r},{p},{y % 360}\n")
    incl, azim = math.radians(case["incl"]), math.radians(case["azim"])
    x, y, z = math.sin(incl) * math.cos(azim), math.sin(incl) * math.sin(azim), math.cos(incl)
    truth = {
        "axis_global": [x, y, z],
        "verticality_deg": math.degrees(math.atan2(z, math.hypot(x, y))),
        "roll_deg": math.degrees(math.atan(z / x)) if x != 0 else 90.0,
        "pitch_deg": math.degrees(math.atan(z / y)) if y != 0 else 90.0,
        "inclination_deg": case["incl"],
        "azimuth_deg": case["azim"] % 360,
    }
    with open(os.path.join(ds, "truth.json"), "w") as f:
        json.dump(truth, f)
    return ds


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("out")
    ap.add_argument("--case", action="append", choices=sorted(CASES))
    ap.add_argument("--frames", type=int, default=6)
    a = ap.parse_args()
    for name in a.case or sorted(CASES):
        print(write_dataset(a.out, name, CASES[name], a.frames), flush=True)


if __name__ == "__main__":
    main()
